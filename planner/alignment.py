"""Face alignment of two connectors, as a measure and as an inverse-kinematics residual.

Two faces P (on the mover) and Q (on the target) are mated at deflection phi when
their origins coincide, ``z_P = -z_Q``, and ``x_P`` is ``x_Q`` turned by phi about
``z_Q`` (docs/model.md).

Before locking, P approaches to within ``gap_mm`` (l_dk) of Q. Straight out along
``z_Q`` is often impossible: three mutually mated modules form an equilateral
triangle whose angles sit at the 60 deg limit, so moving M_C's face out along M_R's
axis would need less than 60 deg at M_C. The approach state therefore asks for the
face distance ``gap_mm`` with no sideways offset and the axes as opposed as they can
be (weighted less): a hinge-like last motion that closes the gap.

The residual (mm-equivalent, batch first) stacks the position error (contact) or the
distance error and the lateral offset (approach), ``L (z_P + z_Q)`` and
``L (x_P - x_target)``, penalties on the margins of the moving modules' constraints
and on modules closing in on each other or the base, and a pull towards a reference
state (so the nearest solution wins).
"""

from __future__ import annotations

import math
from collections.abc import Callable
from dataclasses import dataclass

import numpy as np

from kinematics._types import FloatArray, Frames
from kinematics.constants import TABLE_I
from planner.margins import pose_margins
from planner.space import MotionSpace

__all__ = ["FaceError", "alignment_residual", "face_error"]

# Targets of the margins (rad; see planner.margins). The edge limits get none: the
# triangle of three mutually mated modules needs delta = 60 deg exactly.
_MARGIN_TARGET = np.concatenate(
    [np.zeros(12), np.full(12, math.radians(0.2)), np.full(12, math.radians(0.2)), [0.01]]
)
_MARGIN_WEIGHT = 400.0  # mm per rad of a constraint margin short of its target
_CLOSE_WEIGHT = 4.0
_APPROACH_TURN_WEIGHT = 0.1  # the approach prefers a hinge-like offset to a sideways one
_R_MM = TABLE_I.connector_radius_mm


@dataclass(frozen=True)
class FaceError:
    """How far two faces are from mated: mm, rad, rad (the deflection error)."""

    position_mm: float
    axis_rad: float
    deflection_rad: float

    def within(self, position_mm: float, angle_rad: float) -> bool:
        return (
            self.position_mm <= position_mm
            and self.axis_rad <= angle_rad
            and self.deflection_rad <= angle_rad
        )


def face_error(mover_T: Frames, target_T: Frames, deflection_rad: float) -> FaceError:
    """The errors of face ``mover_T`` against ``target_T`` (both (4, 4) world frames)."""
    zq, xq, yq = target_T[:3, 2], target_T[:3, 0], target_T[:3, 1]
    pos = float(np.linalg.norm(mover_T[:3, 3] - target_T[:3, 3]))
    axis = float(np.arccos(np.clip(-mover_T[:3, 2] @ zq, -1.0, 1.0)))
    x_t = math.cos(deflection_rad) * xq + math.sin(deflection_rad) * yq
    twist = float(np.arccos(np.clip(mover_T[:3, 0] @ x_t, -1.0, 1.0)))
    return FaceError(pos, axis, twist)


def alignment_residual(
    space: MotionSpace,
    mover: tuple[int, int],
    target: tuple[int, int],
    *,
    deflection_rad: float | None,
    gap_mm: float,
    reg_mm_per_rad: float,
    q_ref: FloatArray,
    apart: list[tuple[int, int]],
) -> Callable[[FloatArray], FloatArray]:
    """The batched residual (B, d) -> (B, m) of mating ``mover`` with ``target``.

    Args:
        space: the motion's variables.
        mover, target: (module index, connector index) of the two faces.
        deflection_rad: the deflection to reach (None: any, no twist term).
        gap_mm: the approach gap along the target's axis.
        reg_mm_per_rad: weight of the pull towards ``q_ref``.
        apart: module pairs that must keep their bodies apart (centres 2 L or more).
    """
    model = space.model
    L = model.L_mm
    c = math.cos(deflection_rad or 0.0)
    s = math.sin(deflection_rad or 0.0)
    moving = space.moving
    pi = np.array([a for a, _ in apart], dtype=np.int64)
    pj = np.array([b for _, b in apart], dtype=np.int64)
    affected = np.array(space.affected, dtype=np.int64)
    limits = space.limits

    def residual(q: FloatArray) -> FloatArray:
        poses = space.poses(q)
        centres, conn_T = model.frames(poses)
        fm = conn_T[:, mover[0], mover[1]]
        ft = conn_T[:, target[0], target[1]]
        zt = ft[:, :3, 2]
        offset = fm[:, :3, 3] - ft[:, :3, 3]
        turn = 1.0
        if gap_mm > 0.0:
            along = np.sum(offset * zt, axis=-1, keepdims=True)
            dist = np.linalg.norm(offset, axis=-1, keepdims=True) - gap_mm
            pos = np.concatenate([dist, offset - along * zt], axis=-1)
            turn = _APPROACH_TURN_WEIGHT
        else:
            pos = offset
        axis = turn * L * (fm[:, :3, 2] + zt)
        twist = turn * L * (fm[:, :3, 0] - (c * ft[:, :3, 0] + s * ft[:, :3, 1]))
        if deflection_rad is None:
            twist = twist[:, :0]
        margins = pose_margins(poses[:, moving], limits).reshape(len(q), -1)
        short = _MARGIN_WEIGHT * np.minimum(0.0, margins - np.tile(_MARGIN_TARGET, len(moving)))
        parts = [pos, axis, twist, short, reg_mm_per_rad * (q - q_ref)]
        if len(pi):
            dist = np.linalg.norm(centres[:, pi] - centres[:, pj], axis=-1)
            parts.append(_CLOSE_WEIGHT * np.minimum(0.0, dist - 2.0 * L))
        faces = conn_T[:, affected, :, :3, :]  # (B, K, 4, 3, 4)
        z_face = faces[..., 2, 3]
        tilt = np.sqrt(np.maximum(0.0, 1.0 - faces[..., 2, 2] ** 2))
        parts.append(_CLOSE_WEIGHT * np.minimum(0.0, z_face - _R_MM * tilt).reshape(len(q), -1))
        return np.concatenate([p.reshape(len(q), -1) for p in parts], axis=-1)

    return residual
