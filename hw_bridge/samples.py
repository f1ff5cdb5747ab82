"""What an execution shows an observer besides its journal: schedules and readings.

:class:`~hw_bridge.execute.PlanExecutor` hands each of these to its ``on_sample``
callback (a recorder, a live view) from its own thread. Both are references to data
the executor made anyway (the schedule of a step, the readings of one poll); the
callback should only queue them: the work of turning them into files or messages
belongs to another thread.

Times are execution time: seconds since the ``started`` journal entry, the clock of
the journal's ``t_s``.
"""

from __future__ import annotations

from collections.abc import Mapping
from dataclasses import dataclass

import numpy as np
import numpy.typing as npt

from .client import Reading

__all__ = ["ExecutionSample", "ScheduledSegment", "StateSample", "StepSchedule"]

FloatArray = npt.NDArray[np.float64]


@dataclass(frozen=True)
class ScheduledSegment:
    """One setpoint window of the host's schedule: the module tracks ``target_rad``
    (six calibrated SLG angles) from ``t0_s`` to ``t1_s``."""

    t0_s: float
    t1_s: float
    target_rad: FloatArray
    waypoint: int
    """The plan waypoint (index within the step) the window leads to."""


@dataclass(frozen=True)
class StepSchedule:
    """The setpoint schedule of one step, made before its motion begins."""

    step: int
    segments: Mapping[str, tuple[ScheduledSegment, ...]]
    """Per moving module, in time order."""
    goals_rad: Mapping[str, tuple[FloatArray, ...]]
    """Per moving module, the plan's waypoints (six angles each)."""
    driven: Mapping[str, tuple[int, ...]]
    """Per moving module, the SLGs it drives."""


@dataclass(frozen=True)
class StateSample:
    """Every module's reading of one poll during a step's motion."""

    t_s: float
    step: int
    readings: Mapping[str, Reading]


ExecutionSample = StepSchedule | StateSample
