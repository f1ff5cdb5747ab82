"""Face alignment of two connectors as an inverse-kinematics residual (the measure is
:func:`kinematics.alignment.measure_alignment`).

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

import numba
import numpy as np
import numpy.typing as npt

from kinematics._types import FloatArray
from kinematics.constants import TABLE_I
from planner.assembly import _PARTNER, _fk
from planner.margins import _margins, pose_margins
from planner.space import MotionSpace

__all__ = ["alignment_residual", "alignment_residual_reference"]

# Targets of the margins (rad; see planner.margins). The edge limits get none: the
# triangle of three mutually mated modules needs delta = 60 deg exactly.
_MARGIN_TARGET = np.concatenate(
    [np.zeros(12), np.full(12, math.radians(0.2)), np.full(12, math.radians(0.2)), [0.01]]
)
_MARGIN_WEIGHT = 400.0  # mm per rad of a constraint margin short of its target
_CLOSE_WEIGHT = 4.0
_APPROACH_TURN_WEIGHT = 0.1  # the approach prefers a hinge-like offset to a sideways one
_R_MM = TABLE_I.connector_radius_mm


def alignment_residual_reference(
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
    """:func:`alignment_residual` in plain numpy (the compiled kernel's test oracle).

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

    Compiled; the same numbers as :func:`alignment_residual_reference`.

    Args:
        space: the motion's variables.
        mover, target: (module index, connector index) of the two faces.
        deflection_rad: the deflection to reach (None: any, no twist term).
        gap_mm: the approach gap (0: face contact).
        reg_mm_per_rad: weight of the pull towards ``q_ref``.
        apart: module pairs that must keep their bodies apart (centres 2 L or more).
    """
    model = space.model
    limits = space.limits
    args = (
        np.ascontiguousarray(space.base_poses),
        np.ascontiguousarray(space.variables[:, 0]),
        np.ascontiguousarray(space.variables[:, 1]),
        model.order,
        model.parent,
        model.parent_connector,
        model.root_T,
        model.mate_T,
        model.perm,
        _PARTNER,
        model.L_mm,
        np.array(space.moving, dtype=np.int64),
        np.array([mover[0], mover[1], target[0], target[1]], dtype=np.int64),
        np.array(
            [
                math.cos(deflection_rad or 0.0),
                math.sin(deflection_rad or 0.0),
                gap_mm,
                _APPROACH_TURN_WEIGHT if gap_mm > 0.0 else 1.0,
                reg_mm_per_rad,
                _MARGIN_WEIGHT,
                _CLOSE_WEIGHT,
                _R_MM,
            ]
        ),
        deflection_rad is not None,
        (limits.delta_min_rad, limits.delta_max_rad, limits.gap_min_rad),
        limits.require_centre_inside,
        _MARGIN_TARGET,
        np.array([a for a, _ in apart], dtype=np.int64),
        np.array([b for _, b in apart], dtype=np.int64),
        np.array(space.affected, dtype=np.int64),
        np.ascontiguousarray(q_ref, dtype=np.float64),
    )

    def residual(q: FloatArray) -> FloatArray:
        out: FloatArray = _residual(np.ascontiguousarray(q, dtype=np.float64), *args)
        return out

    return residual


@numba.njit(cache=True)
def _residual(
    q: FloatArray,
    base: FloatArray,
    var_m: npt.NDArray[np.int64],
    var_p: npt.NDArray[np.int64],
    order: npt.NDArray[np.int64],
    parent: npt.NDArray[np.int64],
    parent_connector: npt.NDArray[np.int64],
    root_T: FloatArray,
    mate_T: FloatArray,
    perm: npt.NDArray[np.int64],
    partner: npt.NDArray[np.int64],
    L: float,
    moving: npt.NDArray[np.int64],
    ends: npt.NDArray[np.int64],
    w: FloatArray,
    twist_on: bool,
    limits: tuple[float, float, float],
    centre: bool,
    margin_target: FloatArray,
    pi: npt.NDArray[np.int64],
    pj: npt.NDArray[np.int64],
    affected: npt.NDArray[np.int64],
    q_ref: FloatArray,
) -> FloatArray:
    c, s, gap, turn, reg, margin_w, close_w, radius = w[0], w[1], w[2], w[3], w[4], w[5], w[6], w[7]
    n_b, d = q.shape
    n = base.shape[0]
    poses = np.empty((n_b, n, 5))
    for b in range(n_b):
        poses[b] = base
        for k in range(d):
            poses[b, var_m[k], var_p[k]] = q[b, k]
    centre_T = np.empty((n_b, n, 4, 4))
    conn_T = np.empty((n_b, n, 4, 4, 4))
    _fk(poses, order, parent, parent_connector, root_T, mate_T, perm, partner, L, centre_T, conn_T)
    n_m = len(moving)
    flat = np.empty((n_b * n_m, 5))
    for b in range(n_b):
        for k in range(n_m):
            flat[b * n_m + k] = poses[b, moving[k]]
    margins = _margins(flat, limits[0], limits[1], limits[2], centre)
    n_pos = 4 if gap > 0.0 else 3
    n_twist = 3 if twist_on else 0
    m = n_pos + 3 + n_twist + 37 * n_m + d + len(pi) + 4 * len(affected)
    out = np.zeros((n_b, m))
    for b in range(n_b):
        fm = conn_T[b, ends[0], ends[1]]
        ft = conn_T[b, ends[2], ends[3]]
        off = np.empty(3)
        along = 0.0
        for x in range(3):
            off[x] = fm[x, 3] - ft[x, 3]
            along += off[x] * ft[x, 2]
        r = 0
        if gap > 0.0:
            out[b, 0] = math.sqrt(off[0] ** 2 + off[1] ** 2 + off[2] ** 2) - gap
            for x in range(3):
                out[b, 1 + x] = off[x] - along * ft[x, 2]
            r = 4
        else:
            for x in range(3):
                out[b, x] = off[x]
            r = 3
        for x in range(3):
            out[b, r + x] = turn * L * (fm[x, 2] + ft[x, 2])
        r += 3
        if twist_on:
            for x in range(3):
                out[b, r + x] = turn * L * (fm[x, 0] - (c * ft[x, 0] + s * ft[x, 1]))
            r += 3
        for k in range(n_m):
            for e in range(37):
                out[b, r] = margin_w * min(0.0, margins[b * n_m + k, e] - margin_target[e])
                r += 1
        for k in range(d):
            out[b, r] = reg * (q[b, k] - q_ref[k])
            r += 1
        for k in range(len(pi)):
            dx = centre_T[b, pi[k], 0, 3] - centre_T[b, pj[k], 0, 3]
            dy = centre_T[b, pi[k], 1, 3] - centre_T[b, pj[k], 1, 3]
            dz = centre_T[b, pi[k], 2, 3] - centre_T[b, pj[k], 2, 3]
            out[b, r] = close_w * min(0.0, math.sqrt(dx * dx + dy * dy + dz * dz) - 2.0 * L)
            r += 1
        for k in range(len(affected)):
            for f in range(4):
                face = conn_T[b, affected[k], f]
                tilt = math.sqrt(max(0.0, 1.0 - face[2, 2] ** 2))
                out[b, r] = close_w * min(0.0, face[2, 3] - radius * tilt)
                r += 1
    return out
