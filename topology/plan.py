"""The plan document: the versioned JSON a planner writes and a simulator, a preview
or the robot reads (the shape is a contract; extend it, never rename it).

::

    {"version": 1,
     "start": <configuration>, "goal": <configuration>,
     "steps": [
       {"kind": "rotation" | "transition",
        "modules": [ids that move or take part],
        "connectors": [{"module": id, "connector": "A".."D"}, ...],
        "control": "global" | "local",
        "waypoints": [{"t_s": 0.0, "slg_deg": {id: [AB, AC, AD, BC, BD, CD]}}, ...],
        "connect": {"modules": [id1, id2], "connectors": [c1, c2],
                    "deflection_deg": 0 | 90 | 180 | 270},      # transitions only
        "release": {"modules": [id1, id2], "connectors": [c1, c2],
                    "deflection_deg": ...}}, ...],                # transitions only
     "stats": {...}, "seed": 0,
     "goal_match": {"match": "renaming" | "exact", "joint_states": [ids] | ["*"]}}

``goal_match`` (optional) says what the plan claims to reach: the goal's topology up to
renaming modules or by module id, and the joint states of the goal modules listed
(``["*"]`` all, ``[]`` none: the topology alone). A simulator verifies that claim by
default; a plan without it is held to the whole goal (every joint state).

Times ``t_s`` count from the start of the plan and never decrease. Every waypoint
lists the SLG angles (degrees, physical order AB..CD) of every module that moves in
that step; modules not listed hold still. A transition's connection is made after its
last waypoint and the old one released after that; the next step starts no earlier
than ``connect_s + release_s`` of the motion model later.
"""

from __future__ import annotations

import math
from itertools import pairwise
from typing import Annotated, Any, Literal

from pydantic import BaseModel, ConfigDict, Field, field_validator, model_validator

__all__ = [
    "PLAN_VERSION",
    "ConnectionChange",
    "ConnectorRef",
    "GoalMatch",
    "PlanDocument",
    "PlanStep",
    "Waypoint",
]

PLAN_VERSION: Literal[1] = 1
ConnectorName = Literal["A", "B", "C", "D"]
SixAngles = Annotated[list[float], Field(min_length=6, max_length=6)]


class _Strict(BaseModel):
    model_config = ConfigDict(extra="forbid", frozen=True)


class ConnectorRef(_Strict):
    module: str = Field(min_length=1)
    connector: ConnectorName


class ConnectionChange(_Strict):
    """A connection made or released by a transition."""

    modules: Annotated[list[str], Field(min_length=2, max_length=2)]
    connectors: Annotated[list[ConnectorName], Field(min_length=2, max_length=2)]
    deflection_deg: Literal[0, 90, 180, 270]


class Waypoint(_Strict):
    t_s: float = Field(ge=0.0)
    slg_deg: dict[str, SixAngles]

    @field_validator("slg_deg")
    @classmethod
    def _finite(cls, value: dict[str, list[float]]) -> dict[str, list[float]]:
        for module, angles in value.items():
            for k, x in enumerate(angles):
                if not math.isfinite(x):
                    raise ValueError(f"slg_deg.{module}[{k}] is not a finite number")
        return value


class PlanStep(_Strict):
    kind: Literal["rotation", "transition"]
    modules: list[str]
    connectors: list[ConnectorRef] = Field(default_factory=list)
    control: Literal["global", "local"] = "global"
    waypoints: Annotated[list[Waypoint], Field(min_length=1)]
    connect: ConnectionChange | None = None
    release: ConnectionChange | None = None
    note: str = ""

    @model_validator(mode="after")
    def _transition_changes(self) -> PlanStep:
        if self.kind == "transition" and (self.connect is None or self.release is None):
            raise ValueError("a transition step needs both 'connect' and 'release'")
        if self.kind == "rotation" and (self.connect is not None or self.release is not None):
            raise ValueError("a rotation step changes no connection")
        times = [w.t_s for w in self.waypoints]
        if any(b < a for a, b in pairwise(times)):
            raise ValueError("waypoint times t_s must not decrease")
        return self


class GoalMatch(_Strict):
    """What a plan claims to reach of its goal."""

    match: Literal["renaming", "exact"] = "renaming"
    joint_states: list[str] = Field(default_factory=lambda: ["*"])

    @field_validator("joint_states")
    @classmethod
    def _ids(cls, value: list[str]) -> list[str]:
        if "*" in value and value != ["*"]:
            raise ValueError('joint_states is ["*"] (all) or a list of module ids, not both')
        if any(not m for m in value):
            raise ValueError("joint_states: a module id is empty")
        return value


class PlanDocument(_Strict):
    version: Literal[1] = PLAN_VERSION
    start: dict[str, Any]
    goal: dict[str, Any]
    steps: list[PlanStep]
    stats: dict[str, Any] = Field(default_factory=dict)
    seed: int | None = None
    goal_match: GoalMatch | None = None

    @model_validator(mode="after")
    def _times_increase(self) -> PlanDocument:
        last = 0.0
        for i, step in enumerate(self.steps):
            if step.waypoints[0].t_s < last:
                raise ValueError(
                    f"steps[{i}] starts at t_s={step.waypoints[0].t_s} before "
                    f"the previous step ended at {last}"
                )
            last = step.waypoints[-1].t_s
        return self
