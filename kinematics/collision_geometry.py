"""Distances between the core shapes of swept-sphere volumes, batch-first.

A capsule is a segment swept by a ball; a puck (rounded cylinder) is a disc swept by a
ball. Two such volumes overlap when the distance between their cores is below the sum
of their ball radii, so everything reduces to core distances. All functions take
arrays of shape (M, 3) (points, directions) and (M,) (radii) and return (M,) in mm.
"""

from __future__ import annotations

import math
from typing import Final

import numpy as np

from kinematics._types import FloatArray

__all__ = [
    "disc_basis",
    "disc_disc_distance",
    "point_disc_distance",
    "segment_disc_distance",
    "segment_segment_distance",
]

_GOLDEN: Final = (math.sqrt(5.0) - 1.0) / 2.0


def _dot(a: FloatArray, b: FloatArray) -> FloatArray:
    return np.einsum("...k,...k->...", a, b)


def segment_segment_distance(
    p0: FloatArray, p1: FloatArray, q0: FloatArray, q1: FloatArray
) -> FloatArray:
    """Shortest distance between segments [p0, p1] and [q0, q1] (exact; either may be a
    point). Ericson, Real-Time Collision Detection, 5.1.9, vectorised."""
    d1, d2, r = p1 - p0, q1 - q0, p0 - q0
    a, e, f = _dot(d1, d1), _dot(d2, d2), _dot(d2, r)
    c, b = _dot(d1, r), _dot(d1, d2)
    tiny = 1e-12
    safe_a, safe_e = np.maximum(a, tiny), np.maximum(e, tiny)
    denom = a * e - b * b
    s = np.where(
        denom > tiny * np.maximum(a * e, tiny), (b * f - c * e) / np.maximum(denom, tiny), 0.0
    )
    s = np.clip(s, 0.0, 1.0)
    t = (b * s + f) / safe_e
    # t outside [0, 1]: clamp it and recompute s for the clamped t
    s = np.where(t < 0.0, np.clip(-c / safe_a, 0.0, 1.0), s)
    s = np.where(t > 1.0, np.clip((b - c) / safe_a, 0.0, 1.0), s)
    t = np.clip(t, 0.0, 1.0)
    # degenerate segments: a point against a segment, or two points
    point_q = e <= tiny
    s = np.where(point_q, np.clip(-c / safe_a, 0.0, 1.0), s)
    t = np.where(point_q, 0.0, t)
    point_p = a <= tiny
    t = np.where(point_p, np.clip(f / safe_e, 0.0, 1.0), t)
    s = np.where(point_p, 0.0, s)
    t = np.where(point_p & point_q, 0.0, t)
    gap = (p0 + s[..., None] * d1) - (q0 + t[..., None] * d2)
    distance: FloatArray = np.linalg.norm(gap, axis=-1)
    return distance


def point_disc_distance(
    x: FloatArray, centre: FloatArray, normal: FloatArray, radius: FloatArray
) -> FloatArray:
    """Distance from points ``x`` (..., 3) to discs (centre, unit normal, radius)."""
    v = x - centre
    h = _dot(v, normal)
    radial = np.sqrt(np.maximum(_dot(v, v) - h * h, 0.0))
    out: FloatArray = np.hypot(h, np.maximum(radial - radius, 0.0))
    return out


def segment_disc_distance(
    p0: FloatArray,
    p1: FloatArray,
    centre: FloatArray,
    normal: FloatArray,
    radius: FloatArray,
    *,
    iterations: int = 20,
) -> FloatArray:
    """Distance between segments and discs.

    The distance to a convex set is convex along a line, so a golden-section search
    over the segment parameter converges to the minimum (to about 1e-7 of the segment
    length after the default 20 iterations: a few um for a band segment).
    """
    d = p1 - p0
    lo, hi = np.zeros(p0.shape[:-1]), np.ones(p0.shape[:-1])

    def f(t: FloatArray) -> FloatArray:
        return point_disc_distance(p0 + t[..., None] * d, centre, normal, radius)

    m1, m2 = hi - _GOLDEN * (hi - lo), lo + _GOLDEN * (hi - lo)
    f1, f2 = f(m1), f(m2)
    for _ in range(iterations):
        left = f1 < f2  # the minimum lies in [lo, m2]
        hi = np.where(left, m2, hi)
        lo = np.where(left, lo, m1)
        new_m1, new_m2 = hi - _GOLDEN * (hi - lo), lo + _GOLDEN * (hi - lo)
        f_new = f(np.where(left, new_m1, new_m2))
        f2, f1 = np.where(left, f1, f_new), np.where(left, f_new, f2)
        m2, m1 = np.where(left, m1, new_m2), np.where(left, new_m1, m2)
    ends = np.minimum(f(np.zeros_like(lo)), f(np.ones_like(lo)))
    out: FloatArray = np.minimum(np.minimum(f1, f2), ends)
    return out


def disc_basis(normal: FloatArray) -> tuple[FloatArray, FloatArray]:
    """Two unit vectors (..., 3) spanning the plane normal to each unit ``normal``."""
    helper = np.where(np.abs(normal[..., :1]) < 0.9, [1.0, 0.0, 0.0], [0.0, 1.0, 0.0])
    u = np.cross(normal, helper)
    u /= np.linalg.norm(u, axis=-1, keepdims=True)
    return u, np.cross(normal, u)


def _rim_to_disc(
    c1: FloatArray,
    n1: FloatArray,
    a1: FloatArray,
    c2: FloatArray,
    n2: FloatArray,
    a2: FloatArray,
    samples: int,
) -> FloatArray:
    """Smallest distance from the rim of disc 1 to disc 2: sampled, then refined."""
    u, v = disc_basis(n1)

    def f(theta: FloatArray) -> FloatArray:
        rim = c1 + a1[..., None] * (np.cos(theta)[..., None] * u + np.sin(theta)[..., None] * v)
        return point_disc_distance(rim, c2, n2, a2)

    grid = np.linspace(0.0, 2 * math.pi, samples, endpoint=False)
    values = np.stack([f(np.full(c1.shape[:-1], g)) for g in grid], axis=-1)
    best = grid[np.argmin(values, axis=-1)]
    step = 2 * math.pi / samples
    lo, hi = best - step, best + step
    for _ in range(16):  # golden section in the bracket around the best sample
        m1, m2 = hi - _GOLDEN * (hi - lo), lo + _GOLDEN * (hi - lo)
        left = f(m1) < f(m2)
        hi, lo = np.where(left, m2, hi), np.where(left, lo, m1)
    out: FloatArray = np.minimum(values.min(axis=-1), f(0.5 * (lo + hi)))
    return out


def disc_disc_distance(
    c1: FloatArray,
    n1: FloatArray,
    a1: FloatArray,
    c2: FloatArray,
    n2: FloatArray,
    a2: FloatArray,
    *,
    samples: int = 24,
) -> FloatArray:
    """Distance between two discs (centre, unit normal, radius each).

    One of the closest points lies on a rim (and where the discs cross, a crossing
    point does), so this is the smaller of rim-1-to-disc-2 and rim-2-to-disc-1.
    The rim is sampled at ``samples`` angles and the best one refined.
    """
    return np.minimum(
        _rim_to_disc(c1, n1, a1, c2, n2, a2, samples),
        _rim_to_disc(c2, n2, a2, c1, n1, a1, samples),
    )
