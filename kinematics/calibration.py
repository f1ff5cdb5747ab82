"""Sensor calibration (eq. 7) and the unfold error estimated from the redundancy.

An AS5600 in an SLG reads ``delta_s``; the arc angle is ``delta = delta_s + 2 alpha +
delta_e`` (eq. 7). ``2 alpha`` is a calibration offset, one per SLG (nominally 40 deg,
measured per SLG on the robot). ``delta_e`` is an unknown, load-dependent unfold error
of up to 9 deg: it is not a constant to add but what the sixth, redundant angle
reveals. :func:`estimate_unfold_error` fits the five-DOF shape to all six angles and
returns, per SLG, how far the measured angle is from that shape. The misfit has one
dimension (six angles, five DOF): it shows that and how much the SLGs disagree, not
which one sags.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np
import numpy.typing as npt

from kinematics._types import FloatArray, Poses, SlgAngles
from kinematics.constants import TABLE_I
from kinematics.module import pose_to_slg, slg_to_pose

__all__ = ["SlgCalibration", "UnfoldEstimate", "estimate_unfold_error"]


def _nominal_offsets() -> tuple[float, ...]:
    return (2.0 * TABLE_I.alpha_rad,) * 6


@dataclass(frozen=True)
class SlgCalibration:
    """Per-SLG offsets ``2 alpha`` of eq. (7), in rad, in SLG order AB..CD."""

    offset_rad: tuple[float, ...] = field(default_factory=_nominal_offsets)

    def __post_init__(self) -> None:
        if len(self.offset_rad) != 6 or not all(math.isfinite(x) for x in self.offset_rad):
            raise ValueError("SlgCalibration needs six finite offsets (AB, AC, AD, BC, BD, CD)")

    def actual_from_sensed(self, sensed_rad: npt.ArrayLike) -> SlgAngles:
        """``delta_s + 2 alpha`` per SLG; (..., 6)."""
        return np.asarray(sensed_rad, dtype=np.float64) + np.asarray(self.offset_rad)

    def sensed_from_actual(self, actual_rad: npt.ArrayLike) -> SlgAngles:
        """The reading a sensor gives for an arc angle, with no unfold error; (..., 6)."""
        return np.asarray(actual_rad, dtype=np.float64) - np.asarray(self.offset_rad)

    @classmethod
    def from_reference(
        cls, sensed_rad: npt.ArrayLike, reference_rad: npt.ArrayLike
    ) -> SlgCalibration:
        """Offsets from readings taken at a known reference shape (unloaded)."""
        diff = np.asarray(reference_rad, float) - np.asarray(sensed_rad, float)
        if diff.shape != (6,):
            raise ValueError("from_reference needs six readings and six reference angles")
        return cls(tuple(float(x) for x in diff))


@dataclass(frozen=True)
class UnfoldEstimate:
    """The shape that best explains six angles, and what it leaves unexplained."""

    pose: Poses
    """(..., 5) fitted pose parameters."""
    consistent_slg_rad: SlgAngles
    """(..., 6) the SLG angles of that pose."""
    delta_e_rad: SlgAngles
    """(..., 6) measured minus consistent: the estimated unfold error per SLG."""
    rms_rad: FloatArray
    """(...) RMS of ``delta_e_rad``."""


def estimate_unfold_error(slg_rad: npt.ArrayLike, input_connector: str = "D") -> UnfoldEstimate:
    """Fit the shape to six calibrated angles; the misfit estimates ``delta_e``."""
    measured = np.asarray(slg_rad, dtype=np.float64)
    pose, rms = slg_to_pose(measured, input_connector)
    consistent = pose_to_slg(pose, input_connector)
    return UnfoldEstimate(pose, consistent, measured - consistent, rms)
