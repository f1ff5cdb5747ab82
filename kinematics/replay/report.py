"""What the replay simulator reports: tolerances, violations, per-step results.

Internally radians, millimetres and seconds; :meth:`ReplayReport.to_json` is the edge
that writes degrees (the JSON shape ``modur replay --json`` prints)::

    {"ok": false,
     "start": {"ok": true},
     "steps": [{"index": 0, "kind": "transition", "t_start_s": 0.0, "t_end_s": 21.3,
                "samples": 412, "ok": false,
                "violation": {"t_s": 20.1, "constraint": "collision", "module": "M_C",
                              "connector": "C", "slg": null, "other": "M_R",
                              "measured": 4.2, "limit": 9.0, "unit": "mm",
                              "detail": "..."}}],
     "goal": {"ok": true}}
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from typing import Any, Final

import numpy as np

from kinematics._types import FloatArray
from kinematics.replay.margins import StepMargins
from topology.configuration import Topology
from topology.units import rad_to_deg

__all__ = [
    "DEFAULT_TOLERANCES",
    "CheckResult",
    "ReplayReport",
    "ReplayTolerances",
    "StepReport",
    "TraceSegment",
    "Violation",
]


@dataclass(frozen=True, kw_only=True)
class ReplayTolerances:
    """How exact a plan must be. Lengths in mm, angles in rad, rates relative."""

    rate_slack: float = 0.05
    """An SLG may move up to ``(1 + rate_slack)`` times the motion model's rate."""
    consistency_rad: float = math.radians(0.5)
    """Largest RMS misfit of a waypoint's six SLG angles to a valid shape."""
    closure_mm: float = 3.0
    """A locked connection off the tree stays within this of its partner face..."""
    closure_rad: float = math.radians(2.0)
    """...and its axes within this of opposed."""
    align_position_mm: float = 3.0
    """Before a connection is made: face centres at most this far apart,"""
    align_axis_rad: float = math.radians(2.0)
    """axes at most this far from opposed,"""
    align_deflection_rad: float = math.radians(5.0)
    """and the rotation about the axis at most this far from the claimed deflection."""
    goal_rad: float = math.radians(0.5)
    """Largest difference of an SLG angle between the final state and the goal."""
    time_s: float = 1e-6
    """Slack on times (the wait for connect and release)."""

    def __post_init__(self) -> None:
        for name, value in vars(self).items():
            if not (math.isfinite(value) and value >= 0):
                raise ValueError(f"ReplayTolerances.{name} must be finite and >= 0, got {value}")


DEFAULT_TOLERANCES: Final = ReplayTolerances()

# Units of measured values and the unit they are written in.
_TO_JSON_UNIT: Final = {"rad": "deg", "rad/s": "deg/s", "mm": "mm", "s": "s", "": ""}


@dataclass(frozen=True, kw_only=True)
class Violation:
    """The first thing found wrong in a step (or at the start or the goal)."""

    t_s: float
    constraint: str
    module: str | None = None
    connector: str | None = None
    slg: str | None = None
    other: str | None = None
    """The other party: a module, a dock, ``"base"``, or a port ``"M_R.B"``."""
    measured: float | None = None
    limit: float | None = None
    unit: str = ""
    """Unit of ``measured`` and ``limit``: ``rad``, ``rad/s``, ``mm``, ``s`` or ``""``."""
    detail: str = ""

    def to_json(self) -> dict[str, Any]:
        """Degrees instead of radians; NaN and infinity become null."""
        angular = self.unit in ("rad", "rad/s")

        def number(x: float | None) -> float | None:
            if x is None or not math.isfinite(x):
                return None
            return round(rad_to_deg(x) if angular else x, 6)

        return {
            "t_s": round(self.t_s, 6),
            "constraint": self.constraint,
            "module": self.module,
            "connector": self.connector,
            "slg": self.slg,
            "other": self.other,
            "measured": number(self.measured),
            "limit": number(self.limit),
            "unit": _TO_JSON_UNIT[self.unit],
            "detail": self.detail,
        }

    def summary(self) -> str:
        """One line for people: where, what, how much."""
        where = ".".join(x for x in (self.module, self.connector or self.slg) if x)
        text = f"t={self.t_s:.3f}s {self.constraint}"
        if where:
            text += f" at {where}"
        if self.other:
            text += f" with {self.other}"
        j = self.to_json()
        if j["measured"] is not None:
            limit = "" if j["limit"] is None else f" (limit {j['limit']:g})"
            text += f": {j['measured']:g} {j['unit']}{limit}".rstrip()
        if self.detail:
            text += f" - {self.detail}"
        return text


@dataclass(frozen=True)
class CheckResult:
    """The start or goal check: ok, or the first violation (and the start's margins)."""

    violation: Violation | None = None
    margins: StepMargins | None = None

    @property
    def ok(self) -> bool:
        return self.violation is None

    def to_json(self) -> dict[str, Any]:
        out: dict[str, Any] = {"ok": self.ok}
        if self.violation is not None:
            out["violation"] = self.violation.to_json()
        if self.margins is not None:
            out["margins"] = self.margins.to_json()
        return out


@dataclass(frozen=True)
class StepReport:
    """One plan step: ok, or its first violation (in time)."""

    index: int
    kind: str
    t_start_s: float
    t_end_s: float
    samples: int
    violation: Violation | None = None
    margins: StepMargins | None = None
    """How far the step's samples stay from failing (:mod:`kinematics.replay.margins`)."""

    @property
    def ok(self) -> bool:
        return self.violation is None

    def to_json(self) -> dict[str, Any]:
        out: dict[str, Any] = {
            "index": self.index,
            "kind": self.kind,
            "t_start_s": round(self.t_start_s, 6),
            "t_end_s": round(self.t_end_s, 6),
            "samples": self.samples,
            "ok": self.ok,
        }
        if self.violation is not None:
            out["violation"] = self.violation.to_json()
        if self.margins is not None:
            out["margins"] = self.margins.to_json()
        return out


@dataclass(frozen=True)
class TraceSegment:
    """States the simulator went through (for previews): S samples of N modules."""

    step: int
    """Index of the plan step, or -1 for the start state."""
    topology: Topology
    times_s: FloatArray
    """(S,) sample times."""
    poses: FloatArray
    """(S, N, 5) pose parameters relative to each module's input on ``topology``."""
    phase: str = "motion"
    """``"start"``, ``"motion"``, ``"connect"`` (hooks thrust and lock) or ``"release"``."""


@dataclass(frozen=True)
class ReplayReport:
    """The result of replaying a plan."""

    start: CheckResult
    steps: tuple[StepReport, ...]
    goal: CheckResult
    module_ids: tuple[str, ...]
    trace: tuple[TraceSegment, ...] = field(default=(), repr=False)
    #: what the final state was held to: "renaming" or "exact", and the goal modules
    #: whose joint states had to match (``("*",)`` all, ``()`` the topology alone)
    goal_match: str = "renaming"
    goal_joint_states: tuple[str, ...] = ("*",)

    @property
    def ok(self) -> bool:
        return self.start.ok and self.goal.ok and all(s.ok for s in self.steps)

    @property
    def first_violation(self) -> Violation | None:
        found = [self.start.violation, *(s.violation for s in self.steps), self.goal.violation]
        return next((v for v in found if v is not None), None)

    @property
    def duration_s(self) -> float:
        """Time of the last sample."""
        return max((float(np.max(s.times_s)) for s in self.trace if s.times_s.size), default=0.0)

    def to_json(self) -> dict[str, Any]:
        """The report as JSON-ready data (degrees), the shape of ``modur replay --json``."""
        return {
            "ok": self.ok,
            "start": self.start.to_json(),
            "steps": [s.to_json() for s in self.steps],
            "goal": self.goal.to_json(),
            "goal_checked": {
                "match": self.goal_match,
                "joint_states": list(self.goal_joint_states),
            },
            "duration_s": round(self.duration_s, 6),
        }
