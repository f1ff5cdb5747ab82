"""The four constraints on one module's shape, as named predicates (docs/model.md).

1. ``edge_range``: every SLG angle within [delta_min, delta_max] (inclusive, +- tol).
2. ``clearance``: at every connector the three SLG arms (tangent directions about
   its axis) leave angular gaps each at least ``gap_min`` and, with
   ``require_centre_inside``, each below 180 deg (the centre strictly inside the
   tetrahedron).
3. ``crossing``: the opposite arcs (AB, CD), (AC, BD), (AD, BC) do not intersect.
4. ``handedness``: eq. (5), ``det[B - A, C - A, D - A] > 0``.

All four are invariant under the relabeling of docs/model.md, so a shape is valid or
not whichever connector is the input. Each is one compiled predicate here
(:func:`edge_range_fails`, :func:`clearance_fails`, :func:`crossing_fails`,
:func:`handedness_fails`): the named mask (:func:`violation_mask`) and the workspace
sweeps' early-exit test (:func:`valid_one`) are built from them, with the limits of
:class:`ConstraintLimits` (Table I's by default). Changing a constraint (the clearance
reading is a hypothesis) means changing its predicate here and its plain-numpy oracle
:func:`check_vectors_reference`, which the tests hold equal; the planner's signed
margins (``planner/margins.py``, guides for inverse kinematics, tested to imply
validity) and the replay report's measures (``kinematics/replay/measures.py``) say
by how much and follow it.

>>> import numpy as np
>>> violations(np.radians([[0, 11.6, -175.4, 33.8, 53.0], [0, 0, 270, 0, 90]]))
[[], ['clearance']]
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Final

import numba
import numpy as np
import numpy.typing as npt

from kinematics._types import BoolArray, FloatArray, Vectors
from kinematics.constants import TABLE_I
from kinematics.module import as_poses

__all__ = [
    "CONSTRAINT_NAMES",
    "DEFAULT_LIMITS",
    "ConstraintLimits",
    "arm_tangent",
    "check_poses",
    "check_vectors",
    "check_vectors_reference",
    "clearance_fails",
    "crossing_fails",
    "edge_range_fails",
    "handedness_fails",
    "pose_vectors_into",
    "valid_one",
    "valid_poses",
    "violation_mask",
    "violations",
]

CONSTRAINT_NAMES: Final = ("edge_range", "clearance", "crossing", "handedness")
_EDGES: Final = ((0, 1), (0, 2), (0, 3), (1, 2), (1, 3), (2, 3))
_OPPOSITE: Final = (((0, 1), (2, 3)), ((0, 2), (1, 3)), ((0, 3), (1, 2)))


@dataclass(frozen=True, kw_only=True)
class ConstraintLimits:
    """Parameters of the constraints. Angles in rad.

    ``tol_rad`` widens the inclusive edge limits: working poses sit exactly at 60 deg,
    and published poses rounded to 0.1 deg land a hundredth of a degree inside or out.
    The default is about half a count of the 12-bit AS5600 (0.088 deg).
    """

    delta_min_rad: float = TABLE_I.delta_min_rad
    delta_max_rad: float = TABLE_I.delta_max_rad
    gap_min_rad: float = TABLE_I.w_mm / TABLE_I.L_mm
    require_centre_inside: bool = True
    tol_rad: float = math.radians(0.05)

    def __post_init__(self) -> None:
        for name in ("delta_min_rad", "delta_max_rad", "gap_min_rad", "tol_rad"):
            value = getattr(self, name)
            if not (math.isfinite(value) and value >= 0):
                raise ValueError(f"ConstraintLimits.{name} must be finite and >= 0, got {value}")
        if not self.delta_min_rad <= self.delta_max_rad <= math.pi:
            raise ValueError(
                "ConstraintLimits: need 0 <= delta_min <= delta_max <= 180 deg, got "
                f"{math.degrees(self.delta_min_rad):g}..{math.degrees(self.delta_max_rad):g}"
            )
        if self.gap_min_rad >= 2 * math.pi / 3:
            raise ValueError("ConstraintLimits.gap_min_rad must be below 120 deg")

    def kernel_args(self) -> tuple[float, float, float, bool]:
        """(cos upper bound, cos lower bound, cos gap_min, centre flag) for the kernel."""
        lo = max(self.delta_min_rad - self.tol_rad, 0.0)
        hi = min(self.delta_max_rad + self.tol_rad, math.pi)
        return math.cos(lo), math.cos(hi), math.cos(self.gap_min_rad), self.require_centre_inside


DEFAULT_LIMITS: Final = ConstraintLimits()

# Bits of the violation mask, in CONSTRAINT_NAMES order.
_EDGE, _CLEAR, _CROSS, _HAND = 1, 2, 4, 8
#: Triple products this small put the centre on a face (a gap of exactly 180 deg, as
#: when two connectors have opposite azimuths about a third): not strictly inside.
#: Without it, rounding noise of about 1e-17 decided such poses either way.
_FACE_EPS: Final = 1e-12


@numba.njit(cache=True, fastmath=False, inline="always")
def arm_tangent(v: FloatArray, i: int, j: int, out: FloatArray) -> None:
    """Unit tangent (3,) at connector ``i`` of the arc towards ``j`` (its SLG arm)."""
    d = v[i, 0] * v[j, 0] + v[i, 1] * v[j, 1] + v[i, 2] * v[j, 2]
    n2 = 0.0
    for k in range(3):
        out[k] = v[j, k] - d * v[i, k]
        n2 += out[k] * out[k]
    inv = 1.0 / math.sqrt(n2) if n2 > 1e-30 else 0.0
    for k in range(3):
        out[k] *= inv


@numba.njit(cache=True, fastmath=False, inline="always")
def edge_range_fails(v: FloatArray, cos_lo: float, cos_hi: float) -> bool:
    """``edge_range`` on unit vectors ``v`` (4, 3), limits as cosines (kernel_args)."""
    for i, j in _EDGES:
        c = v[i, 0] * v[j, 0] + v[i, 1] * v[j, 1] + v[i, 2] * v[j, 2]
        if c > cos_lo or c < cos_hi:
            return True
    return False


@numba.njit(cache=True, fastmath=False, inline="always")
def clearance_fails(v: FloatArray, t: FloatArray, cos_gap: float, centre: bool) -> bool:
    """``clearance`` on unit vectors ``v`` (4, 3); ``t`` is (3, 3) scratch space."""
    for p in range(4):
        k = 0
        for q in range(4):
            if q != p:
                arm_tangent(v, p, q, t[k])
                k += 1
        for a, b in ((0, 1), (1, 2), (0, 2)):
            if t[a, 0] * t[b, 0] + t[a, 1] * t[b, 1] + t[a, 2] * t[b, 2] > cos_gap:
                return True
        if centre:
            # every gap below 180 deg <=> the axis lies strictly inside the cone of
            # the three arms: the triple products about the axis share one sign.
            prev = 0.0
            for a, b in ((0, 1), (1, 2), (2, 0)):
                cx = t[a, 1] * t[b, 2] - t[a, 2] * t[b, 1]
                cy = t[a, 2] * t[b, 0] - t[a, 0] * t[b, 2]
                cz = t[a, 0] * t[b, 1] - t[a, 1] * t[b, 0]
                s = cx * v[p, 0] + cy * v[p, 1] + cz * v[p, 2]
                if abs(s) <= _FACE_EPS or (prev != 0.0 and (s > 0.0) != (prev > 0.0)):
                    return True
                prev = s
    return False


@numba.njit(cache=True, fastmath=False, inline="always")
def crossing_fails(v: FloatArray) -> bool:
    """``crossing`` on unit vectors ``v`` (4, 3): an opposite pair of arcs intersects."""
    for (a, b), (c, d) in _OPPOSITE:  # noqa: SIM110 (a plain loop compiles in numba)
        if _arcs_cross(v, a, b, c, d):
            return True
    return False


@numba.njit(cache=True, fastmath=False, inline="always")
def handedness_fails(v: FloatArray) -> bool:
    """``handedness`` on unit vectors ``v`` (4, 3): eq. (5), det[B-A, C-A, D-A] > 0."""
    ux, uy, uz = v[1, 0] - v[0, 0], v[1, 1] - v[0, 1], v[1, 2] - v[0, 2]
    wx, wy, wz = v[2, 0] - v[0, 0], v[2, 1] - v[0, 1], v[2, 2] - v[0, 2]
    zx, zy, zz = v[3, 0] - v[0, 0], v[3, 1] - v[0, 1], v[3, 2] - v[0, 2]
    det = ux * (wy * zz - wz * zy) - uy * (wx * zz - wz * zx) + uz * (wx * zy - wy * zx)
    return not det > 0.0


@numba.njit(cache=True, fastmath=False)
def _mask_one(v: FloatArray, cos_lo: float, cos_hi: float, cos_gap: float, centre: bool) -> int:
    mask = 0
    if edge_range_fails(v, cos_lo, cos_hi):
        mask |= _EDGE
    if clearance_fails(v, np.empty((3, 3)), cos_gap, centre):
        mask |= _CLEAR
    if crossing_fails(v):
        mask |= _CROSS
    if handedness_fails(v):
        mask |= _HAND
    return mask


@numba.njit(cache=True, fastmath=False)
def valid_one(
    v: FloatArray, t: FloatArray, cos_lo: float, cos_hi: float, cos_gap: float, centre: bool
) -> bool:
    """All four constraints on unit vectors ``v`` (4, 3) with early exit, cheapest test
    first; ``t`` is (3, 3) caller-owned scratch, so a sweep allocates nothing per pose."""
    return not (
        edge_range_fails(v, cos_lo, cos_hi)
        or handedness_fails(v)
        or clearance_fails(v, t, cos_gap, centre)
        or crossing_fails(v)
    )


@numba.njit(cache=True, fastmath=False, inline="always")
def _arcs_cross(v: FloatArray, a: int, b: int, c: int, d: int) -> bool:
    # n1, n2: normals of the great circles through arc ab and arc cd.
    n1x = v[a, 1] * v[b, 2] - v[a, 2] * v[b, 1]
    n1y = v[a, 2] * v[b, 0] - v[a, 0] * v[b, 2]
    n1z = v[a, 0] * v[b, 1] - v[a, 1] * v[b, 0]
    n2x = v[c, 1] * v[d, 2] - v[c, 2] * v[d, 1]
    n2y = v[c, 2] * v[d, 0] - v[c, 0] * v[d, 2]
    n2z = v[c, 0] * v[d, 1] - v[c, 1] * v[d, 0]
    sc = n1x * v[c, 0] + n1y * v[c, 1] + n1z * v[c, 2]
    sd = n1x * v[d, 0] + n1y * v[d, 1] + n1z * v[d, 2]
    sa = n2x * v[a, 0] + n2y * v[a, 1] + n2z * v[a, 2]
    sb = n2x * v[b, 0] + n2y * v[b, 1] + n2z * v[b, 2]
    if sc * sd >= 0.0 or sa * sb >= 0.0:
        return False
    # Each minor arc meets the other great circle once, at +-x with x = n1 x n2; the
    # arcs cross when both pick the same sign (the arc's midpoint hemisphere).
    xx = n1y * n2z - n1z * n2y
    xy = n1z * n2x - n1x * n2z
    xz = n1x * n2y - n1y * n2x
    m1 = xx * (v[a, 0] + v[b, 0]) + xy * (v[a, 1] + v[b, 1]) + xz * (v[a, 2] + v[b, 2])
    m2 = xx * (v[c, 0] + v[d, 0]) + xy * (v[c, 1] + v[d, 1]) + xz * (v[c, 2] + v[d, 2])
    return (m1 > 0.0) == (m2 > 0.0)


@numba.njit(cache=True, fastmath=False, inline="always")
def pose_vectors_into(p: FloatArray, v: FloatArray) -> None:
    """Role unit vectors (4, 3) of pose parameters ``p`` (5,) into ``v`` (docs/model.md)."""
    ca = math.cos(p[0])
    v[0, 0], v[0, 1], v[0, 2] = ca, 0.0, math.sin(p[0])
    cb = math.cos(p[1])
    v[1, 0], v[1, 1], v[1, 2] = cb * math.cos(p[2]), cb * math.sin(p[2]), math.sin(p[1])
    cc = math.cos(p[3])
    v[2, 0], v[2, 1], v[2, 2] = cc * math.cos(p[4]), cc * math.sin(p[4]), math.sin(p[3])
    v[3, 0], v[3, 1], v[3, 2] = 0.0, 0.0, -1.0


@numba.njit(cache=True, fastmath=False)
def _mask_poses(
    poses: FloatArray, cos_lo: float, cos_hi: float, cos_gap: float, centre: bool
) -> npt.NDArray[np.uint8]:
    n = poses.shape[0]
    out = np.empty(n, dtype=np.uint8)
    v = np.empty((4, 3))
    for k in range(n):
        pose_vectors_into(poses[k], v)
        out[k] = _mask_one(v, cos_lo, cos_hi, cos_gap, centre)
    return out


@numba.njit(cache=True, fastmath=False)
def _mask_vectors(
    vectors: FloatArray, cos_lo: float, cos_hi: float, cos_gap: float, centre: bool
) -> npt.NDArray[np.uint8]:
    n = vectors.shape[0]
    out = np.empty(n, dtype=np.uint8)
    for k in range(n):
        out[k] = _mask_one(vectors[k], cos_lo, cos_hi, cos_gap, centre)
    return out


def violation_mask(
    pose: npt.ArrayLike, limits: ConstraintLimits = DEFAULT_LIMITS
) -> npt.NDArray[np.uint8]:
    """Bit mask per pose (bit k set: ``CONSTRAINT_NAMES[k]`` fails); shape (...)."""
    arr = as_poses(pose)
    flat = np.ascontiguousarray(arr.reshape(-1, 5))
    return _mask_poses(flat, *limits.kernel_args()).reshape(arr.shape[:-1])


def _unpack(mask: npt.NDArray[np.uint8]) -> dict[str, BoolArray]:
    return {name: (mask & (1 << k)) != 0 for k, name in enumerate(CONSTRAINT_NAMES)}


def check_poses(
    pose: npt.ArrayLike, limits: ConstraintLimits = DEFAULT_LIMITS
) -> dict[str, BoolArray]:
    """For each constraint name, a boolean array (...) that is True where it FAILS."""
    return _unpack(violation_mask(pose, limits))


def check_vectors(
    vectors: npt.ArrayLike, limits: ConstraintLimits = DEFAULT_LIMITS
) -> dict[str, BoolArray]:
    """:func:`check_poses` for connector unit vectors (..., 4, 3) in any frame/labels."""
    v = np.asarray(vectors, dtype=np.float64)
    flat = np.ascontiguousarray(v.reshape(-1, 4, 3))
    return _unpack(_mask_vectors(flat, *limits.kernel_args()).reshape(v.shape[:-2]))


def valid_poses(pose: npt.ArrayLike, limits: ConstraintLimits = DEFAULT_LIMITS) -> BoolArray:
    """True where a pose satisfies all four constraints; shape (...)."""
    return violation_mask(pose, limits) == 0


def violations(pose: npt.ArrayLike, limits: ConstraintLimits = DEFAULT_LIMITS) -> list[list[str]]:
    """Names of the failing constraints for each pose of a (N, 5) array."""
    masks = violation_mask(np.atleast_2d(as_poses(pose)), limits)
    return [[n for k, n in enumerate(CONSTRAINT_NAMES) if m & (1 << k)] for m in masks.ravel()]


def check_vectors_reference(
    vectors: Vectors, limits: ConstraintLimits = DEFAULT_LIMITS
) -> dict[str, BoolArray]:
    """Loop-free numpy version of the checks (the kernel's test oracle and baseline)."""
    v = np.asarray(vectors, dtype=np.float64)
    cos_lo, cos_hi, cos_gap, centre = limits.kernel_args()
    i, j = np.array(_EDGES).T
    cosines = np.sum(v[..., i, :] * v[..., j, :], axis=-1)
    edge = np.any((cosines > cos_lo) | (cosines < cos_hi), axis=-1)

    others = np.array([[q for q in range(4) if q != p] for p in range(4)])
    p_vec = v[..., :, None, :]  # (..., 4, 1, 3)
    q_vec = v[..., others, :]  # (..., 4, 3, 3)
    t = q_vec - np.sum(p_vec * q_vec, axis=-1, keepdims=True) * p_vec
    t /= np.maximum(np.linalg.norm(t, axis=-1, keepdims=True), 1e-300)
    pairs_a, pairs_b = np.array([0, 1, 0]), np.array([1, 2, 2])
    gap_bad = np.any(np.sum(t[..., pairs_a, :] * t[..., pairs_b, :], axis=-1) > cos_gap, axis=-1)
    if centre:
        ring_a, ring_b = np.array([0, 1, 2]), np.array([1, 2, 0])
        s = np.sum(np.cross(t[..., ring_a, :], t[..., ring_b, :]) * p_vec, axis=-1)
        inside = np.all(s > _FACE_EPS, axis=-1) | np.all(s < -_FACE_EPS, axis=-1)
        gap_bad |= ~inside
    clearance = np.any(gap_bad, axis=-1)

    crossing = np.zeros(v.shape[:-2], dtype=bool)
    for (a, b), (c, d) in _OPPOSITE:
        crossing |= _arcs_cross_reference(v[..., a, :], v[..., b, :], v[..., c, :], v[..., d, :])
    det = np.linalg.det(
        np.stack(
            [v[..., 1, :] - v[..., 0, :], v[..., 2, :] - v[..., 0, :], v[..., 3, :] - v[..., 0, :]],
            axis=-2,
        )
    )
    return {
        "edge_range": edge,
        "clearance": clearance,
        "crossing": crossing,
        "handedness": ~(det > 0),
    }


def _arcs_cross_reference(a: FloatArray, b: FloatArray, c: FloatArray, d: FloatArray) -> BoolArray:
    n1, n2 = np.cross(a, b), np.cross(c, d)
    straddle = (np.sum(n1 * c, -1) * np.sum(n1 * d, -1) < 0) & (
        np.sum(n2 * a, -1) * np.sum(n2 * b, -1) < 0
    )
    x = np.cross(n1, n2)
    same = (np.sum(x * (a + b), -1) > 0) == (np.sum(x * (c + d), -1) > 0)
    result: BoolArray = straddle & same
    return result
