"""Compiled loops of the workspace analysis (numba, cached on disk).

:func:`~kinematics.constraints.valid_one` is the all-four-constraints test of
:mod:`kinematics.constraints` (the same predicates as ``violation_mask``) with early
exit and caller-owned scratch space, so a sweep does no allocation per pose. The tests
check that it agrees with ``valid_poses`` exactly on large random batches.

Parallel loops give each iteration its own scratch arrays and output slots and read
only inputs that no iteration writes, so results do not depend on the number of
threads or their order.
"""

from __future__ import annotations

import math

import numba
import numpy as np
import numpy.typing as npt

from kinematics._types import FloatArray
from kinematics.constraints import valid_one

__all__ = ["centre_mask", "pair_ws", "refine_cells", "sample_reach", "valid_one"]


@numba.njit(cache=True, fastmath=False, inline="always")
def _set_unit(v: FloatArray, row: int, z: float, theta: float) -> None:
    r = math.sqrt(max(1.0 - z * z, 0.0))
    v[row, 0] = r * math.cos(theta)
    v[row, 1] = r * math.sin(theta)
    v[row, 2] = z


@numba.njit(cache=True, fastmath=False, inline="always")
def _set_base(v: FloatArray, phi_a: float) -> None:
    v[0, 0], v[0, 1], v[0, 2] = math.cos(phi_a), 0.0, math.sin(phi_a)
    v[3, 0], v[3, 1], v[3, 2] = 0.0, 0.0, -1.0


@numba.njit(cache=True, fastmath=False, inline="always")
def _cell(z: float, theta: float, n_lat: int, n_lon: int, inv_res: float) -> int:
    i = int((math.asin(min(max(z, -1.0), 1.0)) + 0.5 * math.pi) * inv_res)
    j = int((theta % (2.0 * math.pi)) * inv_res)
    return min(i, n_lat - 1) * n_lon + min(j, n_lon - 1)


@numba.njit(cache=True, fastmath=False)
def sample_reach(
    u: FloatArray,
    lo: FloatArray,
    span: FloatArray,
    reached_row: int,
    n_lat: int,
    n_lon: int,
    inv_res: float,
    cos_lo: float,
    cos_hi: float,
    cos_gap: float,
    centre: bool,
    reached: npt.NDArray[np.bool_],
    witness: FloatArray,
) -> int:
    """Check sampled poses and mark the cell of the reached connector of each valid one.

    ``u`` (N, 5) holds uniforms in [0, 1) mapped affinely by ``lo + span * u`` to
    (phi_A, z_B, theta_B, z_C, theta_C), z = sin(phi): B and C are area-uniform on
    their bands. ``reached_row`` is 1 (B) or 2 (C). ``reached`` (cells,) and
    ``witness`` (cells, 5) are updated in place: a cell reached for the first time
    keeps the parameters of the pose that reached it. Sequential, so that the
    witnesses, and everything built on them, depend on the seed only.
    Returns the number of valid poses.
    """
    v = np.empty((4, 3))
    t = np.empty((3, 3))
    p = np.empty(5)
    count = 0
    for k in range(u.shape[0]):
        for q in range(5):
            p[q] = lo[q] + span[q] * u[k, q]
        _set_base(v, p[0])
        _set_unit(v, 1, p[1], p[2])
        _set_unit(v, 2, p[3], p[4])
        if valid_one(v, t, cos_lo, cos_hi, cos_gap, centre):
            count += 1
            cell = _cell(p[2 * reached_row - 1], p[2 * reached_row], n_lat, n_lon, inv_res)
            if not reached[cell]:
                reached[cell] = True
                witness[cell, :] = p
    return count


@numba.njit(cache=True, fastmath=False, parallel=True)
def refine_cells(
    cells: npt.NDArray[np.int64],
    neighbours: npt.NDArray[np.int64],
    witness: FloatArray,
    u: FloatArray,
    sigma: FloatArray,
    lo: FloatArray,
    span: FloatArray,
    reached_row: int,
    n_lat: int,
    n_lon: int,
    res: float,
    cos_lo: float,
    cos_hi: float,
    cos_gap: float,
    centre: bool,
) -> tuple[npt.NDArray[np.bool_], FloatArray, int]:
    """Try to reach frontier cells from the witnesses of their reached neighbours.

    For frontier cell ``cells[f]`` with reached neighbours ``neighbours[f]`` (-1
    padded), proposal ``k`` takes a neighbour's witness, moves the reached connector
    to a uniform point of the cell (within the sampling box, and binned by the same
    rule as :func:`sample_reach`, so rounding at a cell edge that coincides with the
    box edge cannot mark a cell the uniform samples never touch), and shifts each free
    parameter of A and the other connector by up to ``sigma[k]`` (kept in the box).
    ``u`` (F, K, 6) are the uniforms. Returns, per frontier cell, whether a proposal
    was valid and its parameters, and the number of poses checked. Reads only
    snapshots, so threads do not interact.
    """
    nf, m = u.shape[0], u.shape[1]
    found = np.zeros(nf, dtype=np.bool_)
    out = np.zeros((nf, 5))
    tries = np.zeros(nf, dtype=np.int64)
    rz, rt = 2 * reached_row - 1, 2 * reached_row
    for f in numba.prange(nf):
        i, j = cells[f] // n_lon, cells[f] % n_lon
        z0 = max(math.sin(-0.5 * math.pi + i * res), lo[rz])
        z1 = min(math.sin(-0.5 * math.pi + (i + 1) * res), lo[rz] + span[rz])
        t0 = max(j * res, lo[rt])
        t1 = min((j + 1) * res, lo[rt] + span[rt])
        if z1 - z0 < 1e-12 or t1 - t0 < 1e-12:
            continue  # the cell lies outside the sampling box
        nn = 0
        while nn < neighbours.shape[1] and neighbours[f, nn] >= 0:
            nn += 1
        v = np.empty((4, 3))
        t = np.empty((3, 3))
        p = np.empty(5)
        for k in range(m):
            p[:] = witness[neighbours[f, min(int(u[f, k, 0] * nn), nn - 1)]]
            p[rz] = z0 + (z1 - z0) * u[f, k, 1]
            p[rt] = t0 + (t1 - t0) * u[f, k, 2]
            if _cell(p[rz], p[rt], n_lat, n_lon, 1.0 / res) != cells[f]:
                continue
            s = 3
            for q in range(5):
                if q != rz and q != rt:
                    if span[q] > 0.0:
                        x = p[q] + sigma[k] * (2.0 * u[f, k, s] - 1.0)
                        p[q] = min(max(x, lo[q]), lo[q] + span[q])
                    s += 1
            _set_base(v, p[0])
            _set_unit(v, 1, p[1], p[2])
            _set_unit(v, 2, p[3], p[4])
            tries[f] += 1
            if valid_one(v, t, cos_lo, cos_hi, cos_gap, centre):
                found[f] = True
                out[f, :] = p
                break
    return found, out, int(tries.sum())


@numba.njit(cache=True, fastmath=False, parallel=True)
def centre_mask(
    phi_a: float,
    other_z: float,
    other_theta: float,
    reached_row: int,
    lat_z: FloatArray,
    lon: FloatArray,
    cos_lo: float,
    cos_hi: float,
    cos_gap: float,
    centre: bool,
) -> npt.NDArray[np.bool_]:
    """Validity with A and the other connector fixed, the reached one at every cell centre.

    ``lat_z`` (n_lat,) are sin(latitude) of the cell centres, ``lon`` (n_lon,) their
    longitudes. Returns a (n_lat, n_lon) mask.
    """
    other_row = 3 - reached_row
    out = np.zeros((lat_z.shape[0], lon.shape[0]), dtype=np.bool_)
    for i in numba.prange(lat_z.shape[0]):
        v = np.empty((4, 3))
        t = np.empty((3, 3))
        _set_base(v, phi_a)
        _set_unit(v, other_row, other_z, other_theta)
        for j in range(lon.shape[0]):
            _set_unit(v, reached_row, lat_z[i], lon[j])
            out[i, j] = valid_one(v, t, cos_lo, cos_hi, cos_gap, centre)
    return out


@numba.njit(cache=True, fastmath=False, parallel=True)
def pair_ws(
    phi_a: FloatArray,
    other_z: FloatArray,
    other_theta: FloatArray,
    reached_row: int,
    lat_z: FloatArray,
    lon: FloatArray,
    area: FloatArray,
    cos_lo: float,
    cos_hi: float,
    cos_gap: float,
    centre: bool,
    first_only: bool,
) -> FloatArray:
    """Cell-centre WS of the reached connector for every (A, other) pair.

    ``phi_a`` (NA,), ``other_z``/``other_theta`` (NB,), ``area`` (n_lat,) the area
    fraction of one cell in each latitude row. Returns (NA, NB) fractions of the
    sphere; with ``first_only`` each entry stops at the first valid cell (it is then
    only a test of WS > 0).
    """
    na, nb = phi_a.shape[0], other_z.shape[0]
    other_row = 3 - reached_row
    out = np.zeros(na * nb)
    for pair in numba.prange(na * nb):
        a, b = pair // nb, pair % nb
        v = np.empty((4, 3))
        t = np.empty((3, 3))
        _set_base(v, phi_a[a])
        _set_unit(v, other_row, other_z[b], other_theta[b])
        total = 0.0
        for i in range(lat_z.shape[0]):
            for j in range(lon.shape[0]):
                _set_unit(v, reached_row, lat_z[i], lon[j])
                if valid_one(v, t, cos_lo, cos_hi, cos_gap, centre):
                    total += area[i]
                    if first_only:
                        break
            if first_only and total > 0.0:
                break
        out[pair] = total
    return out.reshape((na, nb))
