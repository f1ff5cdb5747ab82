"""Signed margins of the module constraints: smooth guides for inverse kinematics.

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
"""

from __future__ import annotations

import numpy as np
import numpy.typing as npt

from kinematics._types import FloatArray
from kinematics.constraints import DEFAULT_LIMITS, ConstraintLimits
from kinematics.module import pose_to_vectors

__all__ = ["N_MARGINS", "pose_margins"]

N_MARGINS = 37
_EDGES = np.array([(0, 1), (0, 2), (0, 3), (1, 2), (1, 3), (2, 3)])
_OTHERS = np.array([[q for q in range(4) if q != p] for p in range(4)])
_RING_A, _RING_B = np.array([0, 1, 2]), np.array([1, 2, 0])
# Orientation of the arms about each connector in a right-handed module (eq. 5).
_RING_SIGN = np.array([-1.0, 1.0, -1.0, 1.0])


def pose_margins(pose: npt.ArrayLike, limits: ConstraintLimits = DEFAULT_LIMITS) -> FloatArray:
    """The 37 signed margins (..., 37) of poses (..., 5); all > 0 means valid."""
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
