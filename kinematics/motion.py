"""The explicit motion model that gives plans their times (docs/model.md, Sec. V).

Relays switch each SLG motor on or off in either direction (no PWM), so an SLG moves
at a roughly fixed rate or not at all.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Final

import numpy as np
import numpy.typing as npt

__all__ = ["DEFAULT_MOTION", "SAMPLE_STEP_RAD", "MotionModel"]

SAMPLE_STEP_RAD: Final = math.radians(0.5)
"""Largest change of any SLG between two samples the simulator checks by default
(0.5 deg: under 1 mm at a face); the planner verifies its motions at the same step."""


@dataclass(frozen=True, kw_only=True)
class MotionModel:
    """Rates and durations of one module's motions. Angles in rad, times in s."""

    slg_rate_rad_s: float = math.radians(12.0)
    """Speed of an SLG whose motor is on (N20 gear motor on a lead screw)."""
    thrust_s: float = 1.5
    """Connector phase 1: the hook is thrust towards its counterpart."""
    rotate_lock_s: float = 1.0
    """Connector phase 2: the hook rotates and locks."""
    release_s: float = 2.0
    """Unlocking and withdrawing a hook."""
    max_step_rad: float = math.radians(2.0)
    """Largest change of any SLG between two waypoints of a plan."""

    def __post_init__(self) -> None:
        for name in ("slg_rate_rad_s", "thrust_s", "rotate_lock_s", "release_s", "max_step_rad"):
            value = getattr(self, name)
            if not (math.isfinite(value) and value > 0):
                raise ValueError(f"MotionModel.{name} must be finite and > 0, got {value}")

    @property
    def connect_s(self) -> float:
        """Time to make a connection once the faces are aligned."""
        return self.thrust_s + self.rotate_lock_s

    def duration_s(self, slg_from_rad: npt.ArrayLike, slg_to_rad: npt.ArrayLike) -> float:
        """Time to move from one SLG state to another, all SLGs moving at once.

        Arrays of shape (..., 6); the slowest SLG of any module sets the time.
        """
        change = np.abs(np.asarray(slg_to_rad, float) - np.asarray(slg_from_rad, float))
        return float(change.max(initial=0.0)) / self.slg_rate_rad_s


DEFAULT_MOTION: Final = MotionModel()
