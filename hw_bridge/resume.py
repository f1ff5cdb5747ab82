"""Resuming an interrupted execution from its journal.

A journal (JSON lines, or the entries the service stored) records only what the
devices confirmed. :func:`resume_point` folds the entries of every run of one plan
into the last confirmed state: the first step not confirmed ``step_succeeded`` and,
within it, which phases were confirmed (``motion_done``, ``locked``, ``released``).
A connector confirmed ``locked`` is not locked again; a phase that began and was not
confirmed (``lock_started`` without ``locked``) is done again.

:func:`expected_state` says where the robot must be at that point according to the
plan: joint states (fixed, or anywhere on the step's path when its motion was not
confirmed) and which connectors are locked. The executor compares the measured state
with it before anything moves.
"""

from __future__ import annotations

import json
from collections.abc import Iterable, Mapping, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np
import numpy.typing as npt

from kinematics.constants import SLG_NAMES
from topology.errors import ConfigurationFormatError, ExecutionError
from topology.units import deg_to_rad

from .client import Reading
from .codes import ConnectorPhase
from .plan_input import ExecutablePlan

__all__ = [
    "ExpectedState",
    "ResumePoint",
    "expected_state",
    "last_measured",
    "load_journal",
    "nearest_waypoint",
    "path_distance_rad",
    "resume_point",
    "resume_problems",
]

FloatArray = npt.NDArray[np.float64]
Port = tuple[str, str]


@dataclass(frozen=True)
class ResumePoint:
    """Where a resumed execution goes on: ``step`` and its confirmed phases."""

    step: int
    motion_done: bool = False
    locked: bool = False
    released: bool = False
    source: str | None = None
    """What was resumed (a journal file, an execution id), for the journal."""

    def to_json(self) -> dict[str, Any]:
        return {
            "from": self.source,
            "from_step": self.step,
            "motion_done": self.motion_done,
            "locked": self.locked,
            "released": self.released,
        }


def load_journal(path: Path | str) -> list[dict[str, Any]]:
    """The entries of a journal file (one JSON object per line)."""
    file = Path(path)
    try:
        lines = file.read_text(encoding="utf-8").splitlines()
    except OSError as exc:
        raise ConfigurationFormatError(f"{file}: cannot read the journal: {exc}") from exc
    entries = []
    for n, line in enumerate(lines, start=1):
        if not line.strip():
            continue
        try:
            entry = json.loads(line)
        except json.JSONDecodeError as exc:
            raise ConfigurationFormatError(f"{file}: line {n}: not JSON ({exc.msg})") from exc
        if not isinstance(entry, dict) or not isinstance(entry.get("event"), str):
            raise ConfigurationFormatError(f"{file}: line {n}: not a journal entry")
        entries.append(entry)
    return entries


def resume_point(
    plan: ExecutablePlan, entries: Sequence[Mapping[str, Any]], *, source: str | None = None
) -> ResumePoint:
    """The last confirmed state of ``plan`` in ``entries`` (every run, in order; a run
    that resumed another starts with a ``resumed`` entry carrying what that one had
    confirmed, so the journal of the latest run is enough).

    Raises:
        ExecutionError: the journal is of another plan, is empty, or its plan has
            already succeeded (nothing to resume).
    """
    starts = [e for e in entries if e.get("event") == "started"]
    if not starts:
        raise ExecutionError(f"{source or 'journal'}: no execution started in it")
    for e in starts:
        modules, steps = e.get("modules"), e.get("steps")
        if sorted(modules or []) != sorted(plan.module_ids) or steps != len(plan.steps):
            raise ExecutionError(
                f"{source or 'journal'}: entry {e.get('index')} started a plan of modules "
                f"{modules} with {steps} steps, not this plan ({list(plan.module_ids)}, "
                f"{len(plan.steps)} steps)"
            )
    done: set[int] = set()
    phases: dict[int, set[str]] = {}
    for e in entries:
        if e.get("event") == "resumed" and isinstance(e.get("from_step"), int):
            # a run that resumed another: what that one confirmed holds here too
            first = int(e["from_step"])
            done.update(range(first))
            confirmed = {p for p in ("motion_done", "locked", "released") if e.get(p)}
            phases.setdefault(first, set()).update(confirmed)
        step = e.get("step")
        if not isinstance(step, int):
            continue
        if e.get("event") == "step_succeeded":
            done.add(step)
        elif e.get("event") in ("motion_done", "locked", "released"):
            phases.setdefault(step, set()).add(str(e["event"]))
    k = 0
    while k in done:
        k += 1
    if k >= len(plan.steps):
        raise ExecutionError(
            f"{source or 'journal'}: every step of the plan was confirmed: nothing to resume"
        )
    got = phases.get(k, set())
    step = plan.steps[k]
    locked = "locked" in got and step.connect is not None
    released = "released" in got and step.release is not None
    # a confirmed lock or release comes after the motion
    motion = "motion_done" in got or locked or released
    return ResumePoint(k, motion, locked, released, source)


def last_measured(entries: Iterable[Mapping[str, Any]]) -> dict[str, list[float]]:
    """The last angles (deg) the journal measured for every module."""
    out: dict[str, list[float]] = {}
    for e in entries:
        measured = e.get("slg_deg")
        if isinstance(measured, dict):
            for mid, angles in measured.items():
                if isinstance(angles, list) and all(a is not None for a in angles):
                    out[mid] = [float(a) for a in angles]
    return out


@dataclass(frozen=True)
class ExpectedState:
    """The plan's state at a resume point.

    ``paths_rad``: per module, the joint states it may be at (one for a module that
    stands still, the step's waypoints for one whose motion was not confirmed).
    ``locked``: (module, connector) pairs locked at that point, ``unlocked`` the ones a
    confirmed release left open.
    """

    paths_rad: dict[str, list[FloatArray]]
    locked: frozenset[Port]
    unlocked: frozenset[Port]


def _module_ports(conn: Mapping[str, Any]) -> list[Port]:
    out = []
    for end in (conn.get("a", {}), conn.get("b", {})):
        if isinstance(end, Mapping) and "module" in end and "connector" in end:
            out.append((str(end["module"]), str(end["connector"])))
    return out


def expected_state(plan: ExecutablePlan, point: ResumePoint) -> ExpectedState:
    """Joint states and locks the plan has at ``point``."""
    state = plan.start_slg_rad()
    locked: set[Port] = set()
    for conn in plan.document.start.get("connections", []):
        if conn.get("locked", True):
            locked.update(_module_ports(conn))
    unlocked: set[Port] = set()
    for i, step in enumerate(plan.steps[: point.step + 1]):
        current = i == point.step
        if current and not point.motion_done:
            paths = {mid: [a.copy()] for mid, a in state.items()}
            for w in step.waypoints:
                for mid, angles in w.slg_deg.items():
                    paths[mid].append(deg_to_rad(np.array(angles, dtype=float)))
            return ExpectedState(paths, frozenset(locked), frozenset(unlocked))
        for w in step.waypoints:
            for mid, angles in w.slg_deg.items():
                state[mid] = deg_to_rad(np.array(angles, dtype=float))
        if step.connect is not None and (not current or point.locked):
            pairs = set(zip(step.connect.modules, step.connect.connectors, strict=True))
            locked |= pairs
            unlocked -= pairs
        if step.release is not None and (not current or point.released):
            pairs = set(zip(step.release.modules, step.release.connectors, strict=True))
            locked -= pairs
            unlocked |= pairs
    return ExpectedState(
        {mid: [a] for mid, a in state.items()}, frozenset(locked), frozenset(unlocked)
    )


def path_distance_rad(measured: FloatArray, path: Sequence[FloatArray]) -> FloatArray:
    """Per SLG, how far ``measured`` is from the nearest stretch of ``path``.

    Between two waypoints the module moves in HAPID stages (a few SLGs at a time, each
    towards its target: :func:`hw_bridge.hapid.plan_stages`), not along the straight
    line: every angle stays between its values at the two waypoints. A stretch is
    therefore the box those two waypoints span, and the distance to it is, per SLG,
    how far the angle is outside its interval (0 inside)."""
    best: FloatArray | None = None
    for a, b in zip(path, [*path[1:], path[-1]], strict=True):
        lo, hi = np.minimum(a, b), np.maximum(a, b)
        diff = np.maximum(0.0, np.maximum(lo - measured, measured - hi))
        if best is None or float(diff.max()) < float(best.max()):
            best = diff
    assert best is not None
    return best


def nearest_waypoint(
    measured: Mapping[str, FloatArray], goals: Mapping[str, Sequence[FloatArray]]
) -> int:
    """Index of the waypoint nearest (largest SLG difference over the modules) to the
    measured state: a resumed motion goes on from there."""
    counts = {len(g) for g in goals.values()}
    if not counts:
        return 0
    n = min(counts)
    worst = [
        max(float(np.abs(measured[mid] - g[w]).max()) for mid, g in goals.items()) for w in range(n)
    ]
    return int(np.argmin(worst))


def resume_problems(
    plan: ExecutablePlan,
    point: ResumePoint,
    readings: Mapping[str, Reading],
    tolerance_rad: float,
) -> list[str]:
    """How the measured state differs from the plan's at ``point``: every SLG farther
    than ``tolerance_rad`` (from the step's path when its motion was not confirmed),
    every connector the devices report locked where the plan has it open, or the
    reverse (a device that has run no sequence since it started says nothing)."""
    want = expected_state(plan, point)
    where = f"step {point.step}" + ("" if point.motion_done else "'s path")
    problems = []
    for mid, path in want.paths_rad.items():
        measured = readings[mid].slg_rad
        diff = path_distance_rad(measured, path)
        for j in np.flatnonzero(diff > tolerance_rad):
            problems.append(
                f"{mid}: SLG_{SLG_NAMES[j]} measures {np.degrees(measured[j]):.2f} deg, "
                f"{np.degrees(diff[j]):.2f} deg from the plan at {where} "
                f"(tolerance {np.degrees(tolerance_rad):.2f} deg)"
            )
    for mid, reading in sorted(readings.items()):
        for c, phase in zip("ABCD", reading.phases, strict=False):
            if phase == ConnectorPhase.LOCKED and (mid, c) in want.unlocked:
                problems.append(f"{mid}.{c}: the device reports it locked, the plan has it open")
            if phase == ConnectorPhase.RELEASED and (mid, c) in want.locked:
                problems.append(
                    f"{mid}.{c}: the device reports it released, the plan has it locked"
                )
    return problems
