"""What one planning run carries: its settings, budget, counters, caches and states.

:class:`PlanState` is a search node: a configuration plus the released faces that
still touch (exempt from collision tests until they part). :class:`StepDraft` is a
primitive's motion before the plan gives it absolute times.
"""

from __future__ import annotations

import math
from collections.abc import Callable, Iterator
from contextlib import contextmanager
from dataclasses import dataclass, field
from functools import cached_property
from typing import Any, Literal

import numpy as np

from kinematics._types import FloatArray, Poses
from kinematics.constants import TABLE_I
from kinematics.motion import DEFAULT_MOTION, MotionModel
from planner.assembly import AssemblyModel
from planner.budget import Budget, RunStats
from planner.ik import IkOptions
from planner.workspace import WorkspaceTable, workspace_table
from topology.configuration import Configuration, Topology
from topology.parts import Connection

__all__ = ["PlanContext", "PlanSettings", "PlanState", "StepDraft"]


@dataclass(frozen=True, kw_only=True)
class PlanSettings:
    """Tunable defaults of the primitives (lengths in mm, angles in rad, times in s).

    Attributes:
        ompl_planner: the OMPL planner of every motion.
        fallback_planner: the planner tried, with as much work again, on a motion
            ``ompl_planner`` did not solve (None: none). BKPIECE1 with a short range
            (``fallback_range_rad``) solves the motions into an alignment that sits
            against the module constraints, where RRTConnect's long extensions fail.
        motion_checks: OMPL's work for one motion, in states checked (solving; a
            quarter more for simplifying). Work, not time, ends a motion's search, so
            that the same seed gives the same plan however busy the machine is.
        motion_time_s: a wall-clock cap on one motion, a safety net behind
            ``motion_checks`` (seen here: 10 000-30 000 states checked per second).
        resolution_rad: OMPL's motion-checking step in pose-parameter space.
        ik: effort of inverse kinematics.
        motion: the motion model (SLG rate, connector times, waypoint step).
        approach_mm: the approach gap before locking (l_dk).
        position_tol_mm, angle_tol_rad: how exactly inverse kinematics must align
            the faces (far inside the simulator's 3 mm and 2 deg).
        approach_tol_mm: how exactly the approach state keeps the gap.
        approach_angle_rad: the largest axis and deflection errors at the approach.
        reg_mm_per_rad: pull of the inverse-kinematics solution towards the start.
    """

    ompl_planner: str = "RRTConnect"
    fallback_planner: str | None = "BKPIECE1"
    fallback_range_rad: float = 0.5
    motion_checks: int = 80_000
    motion_time_s: float = 45.0
    resolution_rad: float = math.radians(1.0)
    ik: IkOptions = field(default_factory=IkOptions)
    motion: MotionModel = DEFAULT_MOTION
    approach_mm: float = TABLE_I.l_dk_mm
    position_tol_mm: float = 0.2
    angle_tol_rad: float = math.radians(0.1)
    approach_tol_mm: float = 0.5
    approach_angle_rad: float = math.radians(10.0)
    reg_mm_per_rad: float = 0.5


@dataclass(frozen=True, eq=False)
class PlanState:
    """A configuration, and the released connections whose faces still touch.

    ``touching`` holds those connections (``locked=False``); they are not part of the
    topology (nor of its canonical key) but exempt their faces from collision tests.
    """

    configuration: Configuration
    touching: frozenset[Connection] = frozenset()

    @property
    def topology(self) -> Topology:
        return self.configuration.topology

    @cached_property
    def model(self) -> AssemblyModel:
        return AssemblyModel.of(self.topology)

    @cached_property
    def poses(self) -> Poses:
        return self.model.poses_of(self.configuration)[0]


@dataclass(frozen=True)
class StepDraft:
    """A primitive's motion, with times relative to its first waypoint.

    Attributes:
        kind: "rotation" or "transition".
        module_ids: the modules that move (the waypoints list exactly these).
        connectors: (module id, connector) pairs taking part.
        times_s: (n,) from 0.
        slg_rad: (n, M, 6) SLG angles of ``module_ids`` at each waypoint.
        connect, release: the connections made and released (transitions only).
        note: a short description.
    """

    kind: Literal["rotation", "transition"]
    module_ids: tuple[str, ...]
    connectors: tuple[tuple[str, str], ...]
    times_s: FloatArray
    slg_rad: FloatArray
    connect: Connection | None = None
    release: Connection | None = None
    note: str = ""

    @property
    def duration_s(self) -> float:
        return float(self.times_s[-1])


class PlanContext:
    """Settings, budget, counters and random streams of one run.

    Every random stream derives from ``seed`` and a call counter, so the same seed
    and the same sequence of calls give the same numbers.
    """

    def __init__(
        self,
        *,
        settings: PlanSettings,
        budget: Budget,
        seed: int,
        stats: RunStats | None = None,
    ) -> None:
        self.settings = settings
        self.budget = budget
        self.seed = int(seed)
        self.stats = stats if stats is not None else RunStats()
        self._calls = 0
        #: local key of two faces (planner.move_cache) -> their position-and-axis
        #: alignment, or None when it cannot be reached
        self.axis_cache: dict[Any, FloatArray | None] = {}

    @contextmanager
    def within(self, max_time_s: float, should_stop: Callable[[], bool] | None) -> Iterator[Budget]:
        """A budget of its own for part of the run (shortening, the plan back's join):
        ``self.budget`` while the block runs, the run's own again after it."""
        main = self.budget
        self.budget = Budget(max_time_s=max_time_s, should_stop=should_stop)
        try:
            yield self.budget
        finally:
            self.budget = main

    @cached_property
    def table(self) -> WorkspaceTable:
        return workspace_table()

    def rng(self) -> np.random.Generator:
        """A fresh generator for one IK call."""
        self._calls += 1
        return np.random.default_rng([self.seed, self._calls])

    def ompl_seed(self) -> int:
        """A fresh OMPL seed (> 0) for one motion."""
        self._calls += 1
        return int(np.random.default_rng([self.seed, self._calls]).integers(1, 2**31 - 1))
