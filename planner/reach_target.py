"""A connector's target pose, and the inverse-kinematics residual that puts it there.

A target names where a connector's face frame F_P (docs/model.md, "Connector
frames and mating") should be: its origin (the face centre, in mm, world frame), its
outward axis z_P and, optionally, its x axis x_P (the tangent towards its Outer
partner). Tolerances say when a state counts as there.

The residual (mm-equivalent, batch first) stacks the position error, ``L (z_P -
axis)``, ``L (x_P - x_target)`` when the x axis is asked for, penalties on the
moving modules' constraint margins, on modules without face contact closing in on
each other and on faces dipping under the base plane (the shapes of
:mod:`planner.alignment`'s mating residual), and a pull towards the start state so
that the nearest solution wins.
"""

from __future__ import annotations

import math
from collections.abc import Callable
from dataclasses import dataclass
from typing import Final

import numpy as np
import numpy.typing as npt

from kinematics._types import FloatArray
from kinematics.constants import TABLE_I
from planner.margins import pose_margins
from planner.space import MotionSpace
from topology.errors import InputError

__all__ = [
    "DEFAULT_ANGLE_TOL_RAD",
    "DEFAULT_POSITION_TOL_MM",
    "ReachTarget",
    "TargetError",
    "reach_residual",
    "target_error",
]

#: Default tolerances of a target: far inside the simulator's closure tolerances (3 mm,
#: 2 deg), well above what inverse kinematics converges to (about 1e-3 mm).
DEFAULT_POSITION_TOL_MM: Final = 1.0
DEFAULT_ANGLE_TOL_RAD: Final = math.radians(1.0)
#: How far from perpendicular to the axis a given x axis may be (it is projected).
X_AXIS_SLACK_RAD: Final = math.radians(5.0)

# Margin targets (rad) of the 37 constraint margins (planner.margins): a little room
# inside every limit, so that the motion to the solution is not pinned to a boundary.
_MARGIN_TARGET: Final = np.full(37, math.radians(0.2))
_MARGIN_TARGET[36] = 0.01
_MARGIN_WEIGHT: Final = 400.0  # mm per rad of a margin short of its target
_CLOSE_WEIGHT: Final = 4.0
_R_MM: Final = TABLE_I.connector_radius_mm


def _unit(value: npt.ArrayLike, what: str) -> FloatArray:
    v = np.asarray(value, dtype=np.float64).reshape(-1)
    if v.shape != (3,) or not np.all(np.isfinite(v)):
        raise InputError(f"{what}: three finite numbers expected, got {value!r}")
    n = float(np.linalg.norm(v))
    if n < 1e-9:
        raise InputError(f"{what}: the zero vector has no direction")
    return v / n


@dataclass(frozen=True)
class ReachTarget:
    """Where a connector's face should be.

    Attributes:
        position_mm: (3,) the face centre in the world frame.
        axis: (3,) the outward axis z_P (normalised here), or None for any direction
            (the position alone, as the paper's tracking experiment asks).
        x_axis: (3,) the x axis x_P, or None for any turn about the axis; projected
            onto the plane normal to ``axis`` (it may be up to 5 deg off it); only
            with an axis.
        position_tol_mm: largest distance of the face centre from ``position_mm``.
        axis_tol_rad, x_tol_rad: largest angles of z_P from ``axis``, x_P from
            ``x_axis``.

    Raises:
        InputError: a vector not finite, zero, or an x axis not across the axis; a
            tolerance not positive.
    """

    position_mm: FloatArray
    axis: FloatArray | None
    x_axis: FloatArray | None = None
    position_tol_mm: float = DEFAULT_POSITION_TOL_MM
    axis_tol_rad: float = DEFAULT_ANGLE_TOL_RAD
    x_tol_rad: float = DEFAULT_ANGLE_TOL_RAD

    def __post_init__(self) -> None:
        p = np.asarray(self.position_mm, dtype=np.float64).reshape(-1)
        if p.shape != (3,) or not np.all(np.isfinite(p)):
            raise InputError(f"position: three finite numbers (mm) expected, got {p.tolist()}")
        object.__setattr__(self, "position_mm", p)
        if self.axis is None:
            if self.x_axis is not None:
                raise InputError("x axis: only with an axis")
            z = None
        else:
            z = _unit(self.axis, "axis")
        object.__setattr__(self, "axis", z)
        if self.x_axis is not None and z is not None:
            x = _unit(self.x_axis, "x axis")
            off = abs(math.asin(min(1.0, abs(float(x @ z)))))
            if off > X_AXIS_SLACK_RAD:
                raise InputError(
                    f"x axis: {math.degrees(off):.1f} deg out of the plane normal to the "
                    f"axis (at most {math.degrees(X_AXIS_SLACK_RAD):g} deg)"
                )
            object.__setattr__(self, "x_axis", _unit(x - (x @ z) * z, "x axis"))
        for name in ("position_tol_mm", "axis_tol_rad", "x_tol_rad"):
            value = getattr(self, name)
            if not (math.isfinite(value) and value > 0):
                raise InputError(f"{name} must be a positive number, got {value!r}")


@dataclass(frozen=True)
class TargetError:
    """How far a connector face is from its target: mm, rad (x: 0 when not asked)."""

    position_mm: float
    axis_rad: float
    x_rad: float

    def within(self, target: ReachTarget) -> bool:
        return (
            self.position_mm <= target.position_tol_mm
            and self.axis_rad <= target.axis_tol_rad
            and self.x_rad <= target.x_tol_rad
        )

    def score(self, L_mm: float) -> float:
        """One number, mm-equivalent (angles times L)."""
        return self.position_mm + L_mm * (self.axis_rad + self.x_rad)


def _angle(a: FloatArray, b: FloatArray) -> float:
    return math.acos(max(-1.0, min(1.0, float(a @ b))))


def target_error(frame: FloatArray, target: ReachTarget) -> TargetError:
    """The error of a world connector frame (4, 4) against ``target``."""
    x = 0.0 if target.x_axis is None else _angle(frame[:3, 0], target.x_axis)
    z = 0.0 if target.axis is None else _angle(frame[:3, 2], target.axis)
    return TargetError(float(np.linalg.norm(frame[:3, 3] - target.position_mm)), z, x)


def reach_residual(
    space: MotionSpace,
    end: tuple[int, int],
    target: ReachTarget,
    *,
    reg_mm_per_rad: float,
    q_ref: FloatArray,
    apart: list[tuple[int, int]],
) -> Callable[[FloatArray], FloatArray]:
    """The batched residual (B, d) -> (B, m) of connector ``end`` (module, connector
    index) at ``target``.

    Args:
        space: the motion's variables.
        end: the connector that reaches.
        target: where to.
        reg_mm_per_rad: weight of the pull towards ``q_ref``.
        q_ref: (d,) the state the solution should stay near.
        apart: module pairs that must keep their bodies apart (centres 2 L or more).
    """
    model = space.model
    L = model.L_mm
    moving = space.moving
    pi = np.array([a for a, _ in apart], dtype=np.int64)
    pj = np.array([b for _, b in apart], dtype=np.int64)
    affected = np.array(space.affected, dtype=np.int64)
    limits = space.limits
    margin_target = np.tile(_MARGIN_TARGET, len(moving))
    p_t, z_t, x_t = target.position_mm, target.axis, target.x_axis

    def residual(q: FloatArray) -> FloatArray:
        n = len(q)
        poses = space.poses(q)
        centre_T, conn_T = model.frames_full(poses)
        frame = conn_T[:, end[0], end[1]]
        parts = [frame[:, :3, 3] - p_t]
        if z_t is not None:
            parts.append(L * (frame[:, :3, 2] - z_t))
        if x_t is not None:
            parts.append(L * (frame[:, :3, 0] - x_t))
        margins = pose_margins(poses[:, moving], limits).reshape(n, -1)
        parts.append(_MARGIN_WEIGHT * np.minimum(0.0, margins - margin_target))
        parts.append(reg_mm_per_rad * (q - q_ref))
        if len(pi):
            centres = centre_T[..., :3, 3]
            dist = np.linalg.norm(centres[:, pi] - centres[:, pj], axis=-1)
            parts.append(_CLOSE_WEIGHT * np.minimum(0.0, dist - 2.0 * L))
        faces = conn_T[:, affected, :, :3, :]  # (B, K, 4, 3, 4)
        tilt = np.sqrt(np.maximum(0.0, 1.0 - faces[..., 2, 2] ** 2))
        parts.append(_CLOSE_WEIGHT * np.minimum(0.0, faces[..., 2, 3] - _R_MM * tilt))
        return np.concatenate([p.reshape(n, -1) for p in parts], axis=-1)

    return residual
