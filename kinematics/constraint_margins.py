"""Signed margins of the module constraints: guides for inverse kinematics, and the
replay's margins (how far each constraint is from failing).

The predicates of :mod:`kinematics.constraints` say valid or not; an optimiser needs
to know by how much. :func:`pose_margins` gives, per pose, numbers that are all
positive exactly when (up to the kernel's tolerance) the four constraints hold:

* 12 for ``edge_range``: ``delta_ij - delta_min`` and ``delta_max - delta_ij``;
* 12 for ``clearance``: at each connector the angle between every two SLG arms
  minus ``gap_min``;
* 12 for the centre-inside part of ``clearance``: at each connector the sines of
  the three oriented gaps between consecutive arms (all positive when every gap is
  below 180 deg; the orientation alternates with the connector, fixed by eq. 5);
* 1 for ``handedness``: ``det[B - A, C - A, D - A]``.

Margins are in rad (sines for the oriented gaps, the determinant unitless); the
kernel stays the judge: inverse kinematics accepts only what it passes.
:func:`pose_margins` runs compiled; :func:`pose_margins_reference` is the numpy form
it is tested against. :data:`EDGE_RANGE`, :data:`ARM_GAPS`, :data:`CENTRE_INSIDE` and
:data:`HANDEDNESS` are the slices of the 37 by constraint; :data:`EDGES` and
:data:`ARM_CONNECTOR` say which pair of roles or which role each margin is about.
"""

from __future__ import annotations

import math
from typing import Final

import numba
import numpy as np
import numpy.typing as npt

from kinematics._types import FloatArray
from kinematics.constraints import DEFAULT_LIMITS, ConstraintLimits, pose_vectors_into
from kinematics.module import pose_to_vectors

__all__ = [
    "ARM_CONNECTOR",
    "ARM_GAPS",
    "CENTRE_INSIDE",
    "EDGES",
    "EDGE_RANGE",
    "HANDEDNESS",
    "N_MARGINS",
    "pose_margins",
    "pose_margins_reference",
]

N_MARGINS = 37
_EDGES = np.array([(0, 1), (0, 2), (0, 3), (1, 2), (1, 3), (2, 3)])
_OTHERS = np.array([[q for q in range(4) if q != p] for p in range(4)])
_RING_A, _RING_B = np.array([0, 1, 2]), np.array([1, 2, 0])
# Orientation of the arms about each connector in a right-handed module (eq. 5).
_RING_SIGN = np.array([-1.0, 1.0, -1.0, 1.0])

EDGE_RANGE: Final = slice(0, 12)
"""``delta - delta_min`` of the six SLGs (in :data:`EDGES` order), then ``delta_max - delta``."""
ARM_GAPS: Final = slice(12, 24)
"""Three arm gaps minus ``gap_min`` at each role connector in turn (:data:`ARM_CONNECTOR`)."""
CENTRE_INSIDE: Final = slice(24, 36)
"""Sines of the oriented gaps, three per role connector (:data:`ARM_CONNECTOR`)."""
HANDEDNESS: Final = slice(36, 37)
EDGES: Final = tuple((int(i), int(j)) for i, j in _EDGES)
"""Role connector pairs (A, B, C, D = 0..3) of the six edge margins."""
ARM_CONNECTOR: Final = tuple(q for q in range(4) for _ in range(3))
"""Role connector of each of the 12 arm-gap (and centre-inside) margins."""


def pose_margins(pose: npt.ArrayLike, limits: ConstraintLimits = DEFAULT_LIMITS) -> FloatArray:
    """The 37 signed margins (..., 37) of poses (..., 5); all > 0 means valid."""
    p = np.asarray(pose, dtype=np.float64)
    flat = np.ascontiguousarray(p.reshape(-1, 5))
    out = _margins(
        flat,
        limits.delta_min_rad,
        limits.delta_max_rad,
        limits.gap_min_rad,
        limits.require_centre_inside,
    )
    return out.reshape(*p.shape[:-1], N_MARGINS)


def pose_margins_reference(
    pose: npt.ArrayLike, limits: ConstraintLimits = DEFAULT_LIMITS
) -> FloatArray:
    """:func:`pose_margins` in plain numpy (the compiled kernel's test oracle)."""
    v = pose_to_vectors(np.asarray(pose, dtype=np.float64))
    i, j = _EDGES.T
    cos = np.clip(np.sum(v[..., i, :] * v[..., j, :], axis=-1), -1.0, 1.0)
    delta = np.arccos(cos)
    edge = np.concatenate([delta - limits.delta_min_rad, limits.delta_max_rad - delta], axis=-1)
    p = v[..., :, None, :]
    q = v[..., _OTHERS, :]
    t = q - np.sum(p * q, axis=-1, keepdims=True) * p
    t /= np.maximum(np.linalg.norm(t, axis=-1, keepdims=True), 1e-12)
    arm_cos = np.clip(np.sum(t[..., _RING_A, :] * t[..., _RING_B, :], axis=-1), -1.0, 1.0)
    arms = (np.arccos(arm_cos) - limits.gap_min_rad).reshape(*v.shape[:-2], 12)
    sines = np.sum(np.cross(t[..., _RING_A, :], t[..., _RING_B, :]) * p, axis=-1)
    ring = (sines * _RING_SIGN[:, None]).reshape(*v.shape[:-2], 12)
    if not limits.require_centre_inside:
        ring = np.ones_like(ring)
    edges = v[..., 1:, :] - v[..., :1, :]
    det = np.linalg.det(edges)[..., None]
    return np.concatenate([edge, arms, ring, det], axis=-1)


@numba.njit(cache=True)
def _margins(
    poses: FloatArray, d_min: float, d_max: float, gap_min: float, centre: bool
) -> FloatArray:
    n = poses.shape[0]
    out = np.empty((n, N_MARGINS))
    v = np.empty((4, 3))
    t = np.empty((3, 3))
    for k in range(n):
        pose_vectors_into(poses[k], v)
        for e in range(6):
            i, j = _EDGES[e, 0], _EDGES[e, 1]
            c = min(1.0, max(-1.0, v[i, 0] * v[j, 0] + v[i, 1] * v[j, 1] + v[i, 2] * v[j, 2]))
            delta = math.acos(c)
            out[k, e] = delta - d_min
            out[k, 6 + e] = d_max - delta
        for q in range(4):
            for a in range(3):
                o = _OTHERS[q, a]
                d = v[q, 0] * v[o, 0] + v[q, 1] * v[o, 1] + v[q, 2] * v[o, 2]
                norm = 0.0
                for x in range(3):
                    t[a, x] = v[o, x] - d * v[q, x]
                    norm += t[a, x] * t[a, x]
                norm = max(math.sqrt(norm), 1e-12)
                for x in range(3):
                    t[a, x] /= norm
            for r in range(3):
                a, b = _RING_A[r], _RING_B[r]
                c = t[a, 0] * t[b, 0] + t[a, 1] * t[b, 1] + t[a, 2] * t[b, 2]
                out[k, 12 + 3 * q + r] = math.acos(min(1.0, max(-1.0, c))) - gap_min
                if centre:
                    cx = t[a, 1] * t[b, 2] - t[a, 2] * t[b, 1]
                    cy = t[a, 2] * t[b, 0] - t[a, 0] * t[b, 2]
                    cz = t[a, 0] * t[b, 1] - t[a, 1] * t[b, 0]
                    sine = cx * v[q, 0] + cy * v[q, 1] + cz * v[q, 2]
                    out[k, 24 + 3 * q + r] = sine * _RING_SIGN[q]
                else:
                    out[k, 24 + 3 * q + r] = 1.0
        ux, uy, uz = v[1, 0] - v[0, 0], v[1, 1] - v[0, 1], v[1, 2] - v[0, 2]
        wx, wy, wz = v[2, 0] - v[0, 0], v[2, 1] - v[0, 1], v[2, 2] - v[0, 2]
        zx, zy, zz = v[3, 0] - v[0, 0], v[3, 1] - v[0, 1], v[3, 2] - v[0, 2]
        out[k, 36] = ux * (wy * zz - wz * zy) - uy * (wx * zz - wz * zx) + uz * (wx * zy - wy * zx)
    return out
