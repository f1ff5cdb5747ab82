"""The compiled collision test: :func:`kinematics.collision.collision_free` state by state.

The same body model, phases and formulas as the batch-first numpy code of
:mod:`kinematics.collision`, :mod:`kinematics.collision_body` and
:mod:`kinematics.collision_geometry` (which stay the reference and the reporting path,
:func:`kinematics.collision.find_collisions`), written as loops that stop at a state's
first collision. The planner checks tens of thousands of states per motion, one or a
few at a time; the numpy code pays its array overhead for each call (about 1-3 ms for
one state of six modules), this kernel a few microseconds.

Results agree with the numpy code to rounding: a state whose deepest element overlap
lies within 1e-9 mm of the tolerance may be judged either way.
"""

from __future__ import annotations

import math

import numba
import numpy as np
import numpy.typing as npt

from kinematics._types import BoolArray, FloatArray
from kinematics.collision_body import BodyModel
from kinematics.constants import SLG_PAIRS

__all__ = ["body_parameters", "collision_free_kernel"]

_GOLDEN = (math.sqrt(5.0) - 1.0) / 2.0
_N_PUCKS = 8
_PAIR_I = np.array([a for a, _ in SLG_PAIRS], dtype=np.int64)
_PAIR_J = np.array([b for _, b in SLG_PAIRS], dtype=np.int64)
_OTHER = np.array([[k for k in range(4) if k not in pair] for pair in SLG_PAIRS], dtype=np.int64)


def body_parameters(body: BodyModel) -> FloatArray:
    """The body model as the kernel's parameter vector."""
    eps = body.puck_ball_mm
    return np.array(
        [
            body.L_mm,
            eps,
            body.connector_radius_mm - eps,  # the pucks' disc radius
            body.band_centre_mm,
            body.band_trim_rad,
            body.band_half_thickness_mm,
            body.bound_mm,
            body.tolerance_mm,
            body.plane_z_mm,
            float(body.band_segments),
        ]
    )


@numba.njit(cache=True, inline="always")
def _dot(a: FloatArray, b: FloatArray) -> float:
    return a[0] * b[0] + a[1] * b[1] + a[2] * b[2]


@numba.njit(cache=True)
def _point_disc(x: FloatArray, c: FloatArray, n: FloatArray, radius: float) -> float:
    v0, v1, v2 = x[0] - c[0], x[1] - c[1], x[2] - c[2]
    h = v0 * n[0] + v1 * n[1] + v2 * n[2]
    radial = math.sqrt(max(v0 * v0 + v1 * v1 + v2 * v2 - h * h, 0.0))
    return math.hypot(h, max(radial - radius, 0.0))


@numba.njit(cache=True)
def _segment_point(p0: FloatArray, d: FloatArray, t: float, out: FloatArray) -> FloatArray:
    for k in range(3):
        out[k] = p0[k] + t * d[k]
    return out


@numba.njit(cache=True)
def _segment_disc(
    p0: FloatArray, p1: FloatArray, c: FloatArray, n: FloatArray, radius: float
) -> float:
    """Golden-section search over the segment, 20 iterations (as the numpy code)."""
    d = p1 - p0
    x = np.empty(3)
    lo, hi = 0.0, 1.0
    m1, m2 = hi - _GOLDEN * (hi - lo), lo + _GOLDEN * (hi - lo)
    f1 = _point_disc(_segment_point(p0, d, m1, x), c, n, radius)
    f2 = _point_disc(_segment_point(p0, d, m2, x), c, n, radius)
    for _ in range(20):
        left = f1 < f2
        if left:
            hi = m2
        else:
            lo = m1
        new_m1, new_m2 = hi - _GOLDEN * (hi - lo), lo + _GOLDEN * (hi - lo)
        f_new = _point_disc(_segment_point(p0, d, new_m1 if left else new_m2, x), c, n, radius)
        if left:
            f2, f1 = f1, f_new
            m2, m1 = m1, new_m1
        else:
            f2, f1 = f_new, f2
            m2, m1 = new_m2, m2
    ends = min(_point_disc(p0, c, n, radius), _point_disc(p1, c, n, radius))
    return min(min(f1, f2), ends)


@numba.njit(cache=True)
def _rim_to_disc(
    c1: FloatArray, n1: FloatArray, a1: float, c2: FloatArray, n2: FloatArray, a2: float
) -> float:
    """Smallest distance from the rim of disc 1 to disc 2: 24 samples, then refined."""
    if abs(n1[0]) < 0.9:
        hx, hy, hz = 1.0, 0.0, 0.0
    else:
        hx, hy, hz = 0.0, 1.0, 0.0
    u = np.array([n1[1] * hz - n1[2] * hy, n1[2] * hx - n1[0] * hz, n1[0] * hy - n1[1] * hx])
    u /= math.sqrt(_dot(u, u))
    v = np.array(
        [n1[1] * u[2] - n1[2] * u[1], n1[2] * u[0] - n1[0] * u[2], n1[0] * u[1] - n1[1] * u[0]]
    )
    x = np.empty(3)
    samples = 24
    step = 2.0 * math.pi / samples
    best_value, best = math.inf, 0.0
    for g in range(samples):
        theta = step * g
        ct, st = math.cos(theta), math.sin(theta)
        for k in range(3):
            x[k] = c1[k] + a1 * (ct * u[k] + st * v[k])
        value = _point_disc(x, c2, n2, a2)
        if value < best_value:
            best_value, best = value, theta
    lo, hi = best - step, best + step
    for _ in range(16):
        m1, m2 = hi - _GOLDEN * (hi - lo), lo + _GOLDEN * (hi - lo)
        c_a, s_a, c_b, s_b = math.cos(m1), math.sin(m1), math.cos(m2), math.sin(m2)
        for k in range(3):
            x[k] = c1[k] + a1 * (c_a * u[k] + s_a * v[k])
        fa = _point_disc(x, c2, n2, a2)
        for k in range(3):
            x[k] = c1[k] + a1 * (c_b * u[k] + s_b * v[k])
        fb = _point_disc(x, c2, n2, a2)
        if fa < fb:
            hi = m2
        else:
            lo = m1
    mid = 0.5 * (lo + hi)
    cm, sm = math.cos(mid), math.sin(mid)
    for k in range(3):
        x[k] = c1[k] + a1 * (cm * u[k] + sm * v[k])
    return min(best_value, _point_disc(x, c2, n2, a2))


@numba.njit(cache=True)
def _segment_segment(p0: FloatArray, p1: FloatArray, q0: FloatArray, q1: FloatArray) -> float:
    """Ericson 5.1.9, as :func:`kinematics.collision_geometry.segment_segment_distance`."""
    d1, d2, r = p1 - p0, q1 - q0, p0 - q0
    a, e, f = _dot(d1, d1), _dot(d2, d2), _dot(d2, r)
    c, b = _dot(d1, r), _dot(d1, d2)
    tiny = 1e-12
    safe_a, safe_e = max(a, tiny), max(e, tiny)
    denom = a * e - b * b
    s = (b * f - c * e) / max(denom, tiny) if denom > tiny * max(a * e, tiny) else 0.0
    s = min(max(s, 0.0), 1.0)
    t = (b * s + f) / safe_e
    if t < 0.0:
        s = min(max(-c / safe_a, 0.0), 1.0)
    elif t > 1.0:
        s = min(max((b - c) / safe_a, 0.0), 1.0)
    t = min(max(t, 0.0), 1.0)
    if e <= tiny:
        s = min(max(-c / safe_a, 0.0), 1.0)
        t = 0.0
    if a <= tiny:
        t = min(max(f / safe_e, 0.0), 1.0) if e > tiny else 0.0
        s = 0.0
    g0 = p0[0] + s * d1[0] - q0[0] - t * d2[0]
    g1 = p0[1] + s * d1[1] - q0[1] - t * d2[1]
    g2 = p0[2] + s * d1[2] - q0[2] - t * d2[2]
    return math.sqrt(g0 * g0 + g1 * g1 + g2 * g2)


@numba.njit(cache=True)
def _elements(
    centres: FloatArray,
    axes: FloatArray,
    prm: FloatArray,
    el_c: FloatArray,
    el_r: FloatArray,
    low_z: FloatArray,
    seg: FloatArray,
) -> None:
    """One state's elements (as :func:`kinematics.collision_body.body_elements`)."""
    L, eps, disc, band_c, trim, rho = prm[0], prm[1], prm[2], prm[3], prm[4], prm[5]
    s_count = int(prm[9])
    n = centres.shape[0]
    for m in range(n):
        for q in range(4):
            p = axes[m, q]
            tilt = math.sqrt(max(0.0, 1.0 - p[2] * p[2]))
            for k in range(2):
                depth = L - eps * (1.0 if k == 0 else 3.0)
                e = 2 * q + k
                for x in range(3):
                    el_c[m, e, x] = centres[m, x] + depth * p[x]
                el_r[m, e] = disc + eps
                low_z[m, e] = el_c[m, e, 2] - disc * tilt - eps
        for s in range(6):
            pi, pj = axes[m, _PAIR_I[s]], axes[m, _PAIR_J[s]]
            cos = min(max(_dot(pi, pj), -1.0), 1.0)
            sin = math.sqrt(1.0 - cos * cos)
            tangent = np.empty(3)
            if sin < 1e-6:  # antipodal: the side away from the other two connectors
                oa, ob = axes[m, _OTHER[s, 0]], axes[m, _OTHER[s, 1]]
                for x in range(3):
                    tangent[x] = -(oa[x] + ob[x])
                h = _dot(tangent, pi)
                for x in range(3):
                    tangent[x] -= h * pi[x]
                norm = max(math.sqrt(_dot(tangent, tangent)), 1e-300)
                for x in range(3):
                    tangent[x] /= norm
            else:
                for x in range(3):
                    tangent[x] = (pj[x] - cos * pi[x]) / sin
            span = max(math.acos(cos) - 2.0 * trim, 0.0)
            half = span / (2 * s_count)
            radius = 2.0 * band_c / (1.0 + math.cos(half))
            half_chord = radius * math.sin(half)
            for k in range(s_count + 1):
                t = trim + span * (k / s_count)
                ct, st = math.cos(t), math.sin(t)
                for x in range(3):
                    point = centres[m, x] + radius * (ct * pi[x] + st * tangent[x])
                    if k < s_count:
                        seg[m, s * s_count + k, 0, x] = point
                    if k > 0:
                        seg[m, s * s_count + k - 1, 1, x] = point
            for k in range(s_count):
                e = _N_PUCKS + s * s_count + k
                a, b = seg[m, s * s_count + k, 0], seg[m, s * s_count + k, 1]
                for x in range(3):
                    el_c[m, e, x] = 0.5 * (a[x] + b[x])
                el_r[m, e] = half_chord + rho
                low_z[m, e] = min(a[2], b[2]) - rho


@numba.njit(cache=True)
def _capsule_puck(
    a: FloatArray, b: FloatArray, c: FloatArray, n: FloatArray, disc: float, reach: float
) -> float:
    ha = (a[0] - c[0]) * n[0] + (a[1] - c[1]) * n[1] + (a[2] - c[2]) * n[2]
    hb = (b[0] - c[0]) * n[0] + (b[1] - c[1]) * n[1] + (b[2] - c[2]) * n[2]
    if min(ha, hb) > reach or max(ha, hb) < -reach:
        return max(min(abs(ha), abs(hb)) - reach, 0.0)
    return _segment_disc(a, b, c, n, disc) - reach


@numba.njit(cache=True)
def _puck_puck(
    c1: FloatArray, n1: FloatArray, c2: FloatArray, n2: FloatArray, disc: float, reach: float
) -> float:
    h12 = (c2[0] - c1[0]) * n1[0] + (c2[1] - c1[1]) * n1[1] + (c2[2] - c1[2]) * n1[2]
    h21 = (c1[0] - c2[0]) * n2[0] + (c1[1] - c2[1]) * n2[1] + (c1[2] - c2[2]) * n2[2]
    cx = n1[1] * n2[2] - n1[2] * n2[1]
    cy = n1[2] * n2[0] - n1[0] * n2[2]
    cz = n1[0] * n2[1] - n1[1] * n2[0]
    lower = max(abs(h12), abs(h21)) - disc * math.sqrt(cx * cx + cy * cy + cz * cz)
    if lower > reach:
        return lower - reach
    return (
        min(_rim_to_disc(c1, n1, disc, c2, n2, disc), _rim_to_disc(c2, n2, disc, c1, n1, disc))
        - reach
    )


@numba.njit(cache=True)
def _element_gap(
    i: int,
    ei: int,
    j: int,
    ej: int,
    axes: FloatArray,
    el_c: FloatArray,
    seg: FloatArray,
    prm: FloatArray,
) -> float:
    eps, disc, rho = prm[1], prm[2], prm[5]
    cap_i, cap_j = ei >= _N_PUCKS, ej >= _N_PUCKS
    if cap_i and cap_j:
        si, sj = seg[i, ei - _N_PUCKS], seg[j, ej - _N_PUCKS]
        return _segment_segment(si[0], si[1], sj[0], sj[1]) - 2.0 * rho
    if cap_i:
        si = seg[i, ei - _N_PUCKS]
        return _capsule_puck(si[0], si[1], el_c[j, ej], axes[j, ej // 2], disc, rho + eps)
    if cap_j:
        sj = seg[j, ej - _N_PUCKS]
        return _capsule_puck(sj[0], sj[1], el_c[i, ei], axes[i, ei // 2], disc, rho + eps)
    return _puck_puck(el_c[i, ei], axes[i, ei // 2], el_c[j, ej], axes[j, ej // 2], disc, 2.0 * eps)


@numba.njit(cache=True)
def _state_free(
    centres: FloatArray,
    axes: FloatArray,
    mated: npt.NDArray[np.int64],
    docked: npt.NDArray[np.bool_],
    prm: FloatArray,
    el_c: FloatArray,
    el_r: FloatArray,
    low_z: FloatArray,
    seg: FloatArray,
) -> bool:
    n = centres.shape[0]
    n_el = el_c.shape[1]
    bound, tol, plane_z = prm[6], prm[7], prm[8]
    _elements(centres, axes, prm, el_c, el_r, low_z, seg)
    for m in range(n):  # the base plane, cheapest first
        for e in range(n_el):
            if e < _N_PUCKS and docked[m, e // 2]:
                continue
            if plane_z - low_z[m, e] > tol:
                return False
    reach = 2.0 * bound + 1.0
    near_i = np.empty(n_el, dtype=np.bool_)
    near_j = np.empty(n_el, dtype=np.bool_)
    for i in range(n):
        for j in range(i + 1, n):
            dx = centres[i, 0] - centres[j, 0]
            dy = centres[i, 1] - centres[j, 1]
            dz = centres[i, 2] - centres[j, 2]
            if dx * dx + dy * dy + dz * dz >= reach * reach:
                continue
            for e in range(n_el):
                near_i[e] = _distance(el_c[i, e], centres[j]) < bound + el_r[i, e]
                near_j[e] = _distance(el_c[j, e], centres[i]) < bound + el_r[j, e]
            for ei in range(n_el):
                if not near_i[ei]:
                    continue
                for ej in range(n_el):
                    if not near_j[ej]:
                        continue
                    if _distance(el_c[i, ei], el_c[j, ej]) - el_r[i, ei] - el_r[j, ej] >= 0.0:
                        continue
                    if ei < _N_PUCKS and ej < _N_PUCKS and mated[i, ei // 2] == 4 * j + ej // 2:
                        continue  # mated faces are exempt from each other
                    if _element_gap(i, ei, j, ej, axes, el_c, seg, prm) < -tol:
                        return False
    return True


@numba.njit(cache=True, inline="always")
def _distance(a: FloatArray, b: FloatArray) -> float:
    dx, dy, dz = a[0] - b[0], a[1] - b[1], a[2] - b[2]
    return math.sqrt(dx * dx + dy * dy + dz * dz)


@numba.njit(cache=True)
def collision_free_kernel(
    centres: FloatArray,
    axes: FloatArray,
    mated: npt.NDArray[np.int64],
    docked: npt.NDArray[np.bool_],
    prm: FloatArray,
) -> BoolArray:
    """True where no two modules overlap and none is below the base plane; (B,).

    Args:
        centres: (B, N, 3) module centres; axes: (B, N, 4, 3) outward connector axes.
        mated: (N, 4) per connector the mated ``module * 4 + connector`` (-1 free).
        docked: (N, 4) connectors on a dock (exempt from the base plane).
        prm: :func:`body_parameters`.
    """
    b_count, n = centres.shape[0], centres.shape[1]
    s_count = int(prm[9])
    n_el = _N_PUCKS + 6 * s_count
    el_c = np.empty((n, n_el, 3))
    el_r = np.empty((n, n_el))
    low_z = np.empty((n, n_el))
    seg = np.empty((n, 6 * s_count, 2, 3))
    out = np.empty(b_count, dtype=np.bool_)
    for b in range(b_count):
        out[b] = _state_free(centres[b], axes[b], mated, docked, prm, el_c, el_r, low_z, seg)
    return out
