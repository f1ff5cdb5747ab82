"""HAPID: hierarchical approximation PID control of one module (paper Sec. V-A).

High level: the motion from the measured start to the goal is cut into stages so
that no SLG changes by more than ``delta_e`` in a stage (eq. 8, ``ceil``, at least
one stage); the stage targets are interpolated in **pose space** from the start
state and each stage's six SLG targets are derived from its pose (docs/model.md).
Low level: per SLG a relay decision (off, extend, contract) with a deadband and a
minimum on-time, the run time of each command bounded by the motion model's rate;
a loose threshold on every stage but the last, a goal tolerance on the last, a time
limit on the whole.

Global control drives all fitted SLGs; local control moves one connector with the
three SLGs that reach it while the other three connectors stay still.

This module computes; it does no I/O. :class:`HapidRun` is ticked by a control loop
(:mod:`hw_bridge.control`) with readings and returns relay commands.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass, field
from typing import Literal

import numpy as np
import numpy.typing as npt

from kinematics.constants import CONNECTORS, SLG_NAMES, SLG_PAIRS, TABLE_I
from kinematics.module import interpolate_poses, pose_to_slg, slg_to_pose
from kinematics.motion import DEFAULT_MOTION, MotionModel
from topology.errors import ExecutionError, MotorStalled

from .client import DriveEntry, Reading
from .codes import Direction

__all__ = [
    "DEFAULT_HAPID",
    "HapidRun",
    "HapidSettings",
    "StagePlan",
    "local_input_for",
    "plan_stages",
    "slgs_of_connector",
    "stage_count",
]

FloatArray = npt.NDArray[np.float64]
_OFF: DriveEntry = (Direction.OFF, 0)
# The input connector whose Inner partner is X: X then has role C, and only the pose
# parameters of C change when X moves alone (A, B and D keep theirs).
_LOCAL_INPUT = {"C": "D", "D": "C", "A": "B", "B": "A"}


@dataclass(frozen=True, kw_only=True)
class HapidSettings:
    """Tunable defaults of HAPID. Angles in rad, times in s."""

    delta_e_rad: float = TABLE_I.delta_e_max_rad
    loose_tol_rad: float = math.radians(1.5)
    goal_tol_rad: float = math.radians(0.4)
    deadband_rad: float = math.radians(0.2)
    min_on_s: float = 0.040
    max_on_s: float = 0.500
    tick_s: float = 0.020
    time_limit_s: float | None = None
    """None: three times the motion model's time for the move plus 3 s."""
    stall_window_s: float = 0.6
    stall_min_rad: float = math.radians(0.5)


DEFAULT_HAPID = HapidSettings()


def stage_count(
    slg_start_rad: npt.ArrayLike, slg_goal_rad: npt.ArrayLike, delta_e_rad: float
) -> int:
    """Eq. (8) with ``ceil``: the fewest stages so no SLG changes by more than delta_e."""
    change = np.abs(np.asarray(slg_goal_rad, float) - np.asarray(slg_start_rad, float))
    return max(1, math.ceil(float(change.max(initial=0.0)) / delta_e_rad - 1e-9))


@dataclass(frozen=True)
class StagePlan:
    """Stage poses (k, 5) for ``input_connector`` and their SLG targets (k, 6)."""

    poses: FloatArray
    slg_rad: FloatArray
    input_connector: str

    @property
    def count(self) -> int:
        return int(self.slg_rad.shape[0])


def plan_stages(
    slg_start_rad: npt.ArrayLike,
    slg_goal_rad: npt.ArrayLike,
    *,
    delta_e_rad: float = TABLE_I.delta_e_max_rad,
    input_connector: str = "D",
    max_stages: int = 400,
) -> StagePlan:
    """Stages from a (measured) start to a goal, interpolated in pose space.

    The start's pose is the least-squares fit of its six angles. Eq. (8) gives the
    first stage count; it grows until no SLG changes by more than ``delta_e_rad``
    between consecutive stages (the map from pose to SLG angles is not linear).
    The last stage's target is the goal itself.
    """
    start = np.asarray(slg_start_rad, dtype=float)
    goal = np.asarray(slg_goal_rad, dtype=float)
    pose0, _ = slg_to_pose(start, input_connector)
    pose1, _ = slg_to_pose(goal, input_connector)
    consistent_start = pose_to_slg(pose0, input_connector)
    k = stage_count(consistent_start, goal, delta_e_rad)
    while True:
        poses = interpolate_poses(pose0, pose1, k + 1)[1:]
        slg = np.asarray(pose_to_slg(poses, input_connector), dtype=float)
        slg[-1] = goal
        path = np.vstack([consistent_start, slg])
        if float(np.abs(np.diff(path, axis=0)).max()) <= delta_e_rad + 1e-9 or k >= max_stages:
            return StagePlan(poses, slg, input_connector)
        k += 1


def slgs_of_connector(connector: str) -> tuple[int, ...]:
    """Indices of the three SLGs that end at ``connector``."""
    c = CONNECTORS.index(connector)
    return tuple(i for i, (a, b) in enumerate(SLG_PAIRS) if c in (a, b))


def local_input_for(connector: str) -> str:
    """The input label under which ``connector`` moves alone in pose space."""
    return _LOCAL_INPUT[connector]


@dataclass
class _StallWatch:
    direction: int = 0
    since_s: float = 0.0
    start_rad: float = 0.0


@dataclass
class HapidRun:
    """One module's HAPID motion, ticked by a control loop.

    Args:
        module_id: for messages.
        start_slg_rad: the measured start (six calibrated angles).
        goal_slg_rad: the goal (six angles of a valid shape).
        fitted: which SLG motors are fitted (six flags).
        control: "global" (all fitted SLGs) or "local" (one connector's three SLGs).
        connector: the moving connector for local control.
    """

    module_id: str
    start_slg_rad: FloatArray
    goal_slg_rad: FloatArray
    fitted: Sequence[bool] = (True,) * 6
    control: Literal["global", "local"] = "global"
    connector: str | None = None
    final: bool = True
    """False for an intermediate waypoint: its last stage takes the loose threshold."""
    settings: HapidSettings = DEFAULT_HAPID
    motion: MotionModel = DEFAULT_MOTION
    stage: int = 0
    done: bool = False
    stages: StagePlan = field(init=False)
    driven: tuple[int, ...] = field(init=False)

    def __post_init__(self) -> None:
        if self.control == "local":
            if self.connector not in CONNECTORS:
                raise ExecutionError(f"{self.module_id}: local control needs a connector")
            slgs = slgs_of_connector(self.connector)
            input_connector = local_input_for(self.connector)
        else:
            slgs, input_connector = tuple(range(6)), "D"
        self.driven = tuple(i for i in slgs if self.fitted[i])
        self.stages = plan_stages(
            self.start_slg_rad,
            self.goal_slg_rad,
            delta_e_rad=self.settings.delta_e_rad,
            input_connector=input_connector,
        )
        limit = self.settings.time_limit_s
        if limit is None:
            limit = 3.0 * self.motion.duration_s(self.start_slg_rad, self.goal_slg_rad) + 3.0
        self.time_limit_s = limit
        self._t0: float | None = None
        self._watch = [_StallWatch() for _ in range(6)]
        self._on_since = [0.0] * 6
        self._last: list[DriveEntry] = [_OFF] * 6

    @property
    def target_rad(self) -> FloatArray:
        return np.asarray(self.stages.slg_rad[self.stage], dtype=float)

    def errors_rad(self, reading: Reading) -> FloatArray:
        """Target minus measured for the driven SLGs (others 0)."""
        err = np.zeros(6)
        idx = list(self.driven)
        err[idx] = self.target_rad[idx] - reading.slg_rad[idx]
        return err

    def update(self, reading: Reading) -> list[DriveEntry]:
        """One control tick: the six relay commands for the module (all off when done).

        Raises:
            SensorFault: a driven SLG's sensor failed.
            MotorStalled: a driven SLG did not move within the stall window.
            ExecutionError: the time limit ran out.
        """
        now = reading.time_s
        if self._t0 is None:
            self._t0 = now
        reading.require_sensors(range(6) if self.control == "global" else self.driven)
        if self.done:
            return [_OFF] * 6
        if now - self._t0 > self.time_limit_s:
            raise ExecutionError(
                f"{self.module_id}: HAPID did not reach stage {self.stage + 1} of "
                f"{self.stages.count} within {self.time_limit_s:.1f} s (errors "
                f"{np.degrees(self.errors_rad(reading)).round(2).tolist()} deg)"
            )
        last = self.stage == self.stages.count - 1
        tight = last and self.final
        tol = self.settings.goal_tol_rad if tight else self.settings.loose_tol_rad
        err = self.errors_rad(reading)
        if all(abs(err[i]) <= tol for i in self.driven):
            if last:
                self.done = True
                self._last = [_OFF] * 6
                return self._last
            self.stage += 1
            err = self.errors_rad(reading)
        entries = [self._decide(i, err[i], now) if i in self.driven else _OFF for i in range(6)]
        self._watch_stalls(entries, reading)
        self._last = entries
        return entries

    def _decide(self, i: int, err: float, now: float) -> DriveEntry:
        s = self.settings
        prev = self._last[i]
        want = Direction.EXTEND if err > 0 else Direction.CONTRACT
        if abs(err) <= s.deadband_rad:
            if (
                prev[0] != Direction.OFF
                and prev[0] == want
                and now - self._on_since[i] < s.min_on_s
            ):
                remaining = s.min_on_s - (now - self._on_since[i])
                return (prev[0], max(1, round(remaining * 1000)))
            return _OFF
        if prev[0] != want:
            self._on_since[i] = now
        run_s = min(max(abs(err) / self.motion.slg_rate_rad_s, s.min_on_s), s.max_on_s)
        return (want, max(1, round(run_s * 1000)))

    def _watch_stalls(self, entries: list[DriveEntry], reading: Reading) -> None:
        now = reading.time_s
        for i, (direction, _) in enumerate(entries):
            watch = self._watch[i]
            d = 0 if direction == Direction.OFF else (1 if direction == Direction.EXTEND else -1)
            if d != watch.direction:
                self._watch[i] = _StallWatch(d, now, float(reading.slg_rad[i]))
                continue
            if d == 0 or now - watch.since_s < self.settings.stall_window_s:
                continue
            moved = d * (float(reading.slg_rad[i]) - watch.start_rad)
            if moved < self.settings.stall_min_rad:
                raise MotorStalled(
                    f"{self.module_id}: SLG_{SLG_NAMES[i]} driven for "
                    f"{now - watch.since_s:.2f} s but moved {math.degrees(moved):.2f} deg: "
                    "the motor is stalled or its sensor is stuck"
                )
            self._watch[i] = _StallWatch(d, now, float(reading.slg_rad[i]))
