"""A plan played backwards: the plan from the goal to the start, turned round.

Every primitive can be undone by the same motion retraced. A transition (a motion,
then connection C made, then connection R released) is undone by locking R again
and releasing C where the motion ended, then retracing the motion: R's faces still
sit mated there, because R was only released. Turned round, the motion that precedes
the re-lock in the reversed plan is the retrace of the motion that followed the
release, which brings R's faces back together: it becomes the new transition's
approach, so the faces meet as any transition's do.

The search from the goal back to the start can be much easier than the forward one:
inverse kinematics is a local solve, and which moves it can realise depends on the
joint states earlier motions left behind. :func:`planner.plan` tries it when its
forward plan may not be the shortest; the turned plan is used only when the kinematic
simulator replays it without a violation and it has fewer transitions.
"""

from __future__ import annotations

from collections.abc import Mapping
from dataclasses import dataclass

import numpy as np

from planner.context import StepDraft
from topology.configuration import Topology
from topology.parts import Connection, Port
from topology.plan import ConnectionChange, PlanDocument, PlanStep
from topology.units import deg_to_rad

__all__ = ["final_topology", "reversed_drafts"]


def _connection(change: ConnectionChange, rename: Mapping[str, str]) -> Connection:
    (a, b), (ca, cb) = change.modules, change.connectors
    return Connection(
        Port(rename.get(a, a), ca),
        Port(rename.get(b, b), cb),
        deflection_quarters=change.deflection_deg // 90,
    )


def final_topology(start: Topology, plan: PlanDocument) -> Topology:
    """``start`` (locked connections only) after every connection change of ``plan``."""
    topology = start.locked_only()
    for step in plan.steps:
        if step.connect is None or step.release is None:
            continue
        made = _connection(step.connect, {})
        topology = topology.connect(made.a, made.b, deflection_quarters=made.deflection_quarters)
        gone = _connection(step.release, {})
        topology = topology.disconnect(gone.a)
    return topology


@dataclass(frozen=True)
class _Motion:
    module_ids: tuple[str, ...]
    times_s: np.ndarray
    slg_rad: np.ndarray  # (n, M, 6)
    note: str

    @classmethod
    def retraced(cls, step: PlanStep, rename: Mapping[str, str]) -> _Motion:
        """``step``'s waypoints in reverse order, times from 0."""
        waypoints = step.waypoints[::-1]
        end_s = waypoints[0].t_s
        modules = tuple(step.modules)
        slg = np.array(
            [
                [deg_to_rad(np.asarray(w.slg_deg[m], dtype=float)) for m in modules]
                for w in waypoints
            ]
        ).reshape(len(waypoints), len(modules), 6)
        times = np.array([end_s - w.t_s for w in waypoints], dtype=float)
        return cls(tuple(rename.get(m, m) for m in modules), times, slg, step.note)

    @classmethod
    def still(cls) -> _Motion:
        return cls((), np.zeros(1), np.zeros((1, 0, 6)), "")

    def rotation(self) -> StepDraft:
        note = f"retraces: {self.note}" if self.note else "retraced"
        return StepDraft("rotation", self.module_ids, (), self.times_s, self.slg_rad, note=note)


def _undo_connectors(step: PlanStep, rename: Mapping[str, str]) -> tuple[tuple[str, str], ...]:
    """A transition's connectors (mover's, target's, parent's, mover's input) for the
    transition that undoes it: the mover's input mates the parent's again, the target
    is the one let go."""
    refs = [(rename.get(c.module, c.module), str(c.connector)) for c in step.connectors]
    if len(refs) == 4:
        mover, target, parent, mover_input = refs
        return (mover_input, parent, target, mover)
    return tuple(refs[::-1])


def reversed_drafts(plan: PlanDocument, rename: Mapping[str, str]) -> list[StepDraft]:
    """The drafts that undo ``plan`` step by step, its module ids renamed by ``rename``.

    Played from where ``plan`` ends, they end where it began: each transition becomes
    one that re-locks the connection it released and releases the one it made, with
    the retrace of the motion after it as its approach (none for the last), and each
    remaining motion becomes a rotation retracing it.
    """
    drafts: list[StepDraft] = []
    pending: _Motion | None = None  # the last retraced motion, not yet placed

    def flush() -> None:
        nonlocal pending
        if pending is not None and pending.module_ids:
            drafts.append(pending.rotation())
        pending = None

    for step in reversed(plan.steps):
        if step.kind == "transition" and step.connect is not None and step.release is not None:
            approach = pending if pending is not None else _Motion.still()
            pending = None
            relock, let_go = _connection(step.release, rename), _connection(step.connect, rename)
            a, b = relock.a, relock.b
            drafts.append(
                StepDraft(
                    "transition",
                    approach.module_ids,
                    _undo_connectors(step, rename),
                    approach.times_s,
                    approach.slg_rad,
                    connect=relock,
                    release=let_go,
                    note=f"undoes: {step.note}"
                    if step.note
                    else f"{a.node}.{a.connector} to {b.node}.{b.connector} again",
                )
            )
        else:
            flush()
        pending = _Motion.retraced(step, rename)
    flush()
    return drafts
