"""Collision tests of the planner: the module body as points, in a compiled kernel.

The body model is the simulator's (the judge of every plan): each SLG band is the
great-circle arc between its connectors at radius ``L - band_inset``, sampled every
``spacing_mm`` or closer; each connector is its face disc (centre and a ring of radius
R = 16.7 mm at distance L) and its hub ring at the band radius. Two modules collide
when points of the two come nearer than ``contact_mm``; the two connectors of a
mated (or about to be mated, or released but still touching) pair of faces are left
out of that pair's test. A point below ``-base_tol_mm`` is in the base plane.

The planner plans with a wider ``contact_mm`` than the simulator checks with
(:data:`PLANNING_BODY`), so that what moves between two checked states cannot close
the gap: every plan keeps a margin the replay does not need.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Final

import numba
import numpy as np
import numpy.typing as npt

from kinematics._types import FloatArray, Frames
from kinematics.constants import SLG_PAIRS, TABLE_I, ModuleGeometry

__all__ = [
    "PLANNING_BODY",
    "SIMULATOR_BODY",
    "BodyModel",
    "CollisionQuery",
    "body_points",
]

_PAIRS = np.array(SLG_PAIRS, dtype=np.int64)


@dataclass(frozen=True, kw_only=True)
class BodyModel:
    """Parameters of the point model, in mm."""

    contact_mm: float = TABLE_I.w_mm
    band_inset_mm: float = TABLE_I.w_mm
    spacing_mm: float = 10.0
    ring_points: int = 8
    base_tol_mm: float = 0.5
    geometry: ModuleGeometry = TABLE_I

    def __post_init__(self) -> None:
        for name in ("contact_mm", "band_inset_mm", "spacing_mm", "base_tol_mm"):
            value = getattr(self, name)
            if not (math.isfinite(value) and value >= 0):
                raise ValueError(f"BodyModel.{name} must be finite and >= 0, got {value}")
        if self.spacing_mm <= 0 or self.ring_points < 3:
            raise ValueError("BodyModel needs spacing_mm > 0 and ring_points >= 3")

    @property
    def band_radius_mm(self) -> float:
        return self.geometry.L_mm - self.band_inset_mm

    @property
    def arc_points(self) -> int:
        """Points per band, ends included: the longest arc (180 deg) at ``spacing_mm``."""
        return max(2, math.ceil(math.pi * self.band_radius_mm / self.spacing_mm) + 1)

    def kernel_args(self) -> tuple[int, int, float, float, float, float, float]:
        g = self.geometry
        return (
            self.arc_points,
            self.ring_points,
            self.band_radius_mm,
            g.connector_radius_mm,
            self.contact_mm,
            self.base_tol_mm,
            g.L_mm,
        )


SIMULATOR_BODY: Final = BodyModel()
"""The simulator's parameters (its replay judges plans with these)."""
PLANNING_BODY: Final = BodyModel(contact_mm=TABLE_I.w_mm + 2.0, base_tol_mm=1e-6)
"""What the planner plans with: 2 mm more between bodies, nothing below the base."""


@numba.njit(cache=True)
def _ring(centre: FloatArray, axis: FloatArray, radius: float, count: int, out: FloatArray) -> None:
    if abs(axis[0]) < 0.9:
        hx, hy, hz = 1.0, 0.0, 0.0
    else:
        hx, hy, hz = 0.0, 1.0, 0.0
    ux = axis[1] * hz - axis[2] * hy
    uy = axis[2] * hx - axis[0] * hz
    uz = axis[0] * hy - axis[1] * hx
    n = math.sqrt(ux * ux + uy * uy + uz * uz)
    ux, uy, uz = ux / n, uy / n, uz / n
    vx = axis[1] * uz - axis[2] * uy
    vy = axis[2] * ux - axis[0] * uz
    vz = axis[0] * uy - axis[1] * ux
    for k in range(count):
        a = 2.0 * math.pi * k / count
        c, s = radius * math.cos(a), radius * math.sin(a)
        out[k, 0] = centre[0] + c * ux + s * vx
        out[k, 1] = centre[1] + c * uy + s * vy
        out[k, 2] = centre[2] + c * uz + s * vz


@numba.njit(cache=True)
def _points(
    centre: FloatArray,
    conn_T: FloatArray,
    n_arc: int,
    n_ring: int,
    band_r: float,
    conn_r: float,
    L: float,
    pairs: npt.NDArray[np.int64],
    out: FloatArray,
    owner: npt.NDArray[np.int64],
) -> None:
    p = np.empty((4, 3))
    for k in range(4):
        for d in range(3):
            p[k, d] = (conn_T[k, d, 3] - centre[d]) / L
    m = 0
    for e in range(6):
        a, b = p[pairs[e, 0]], p[pairs[e, 1]]
        dot = min(1.0, max(-1.0, a[0] * b[0] + a[1] * b[1] + a[2] * b[2]))
        omega = math.acos(dot)
        sin_o = max(math.sin(omega), 1e-9)
        for s_i in range(n_arc):
            s = s_i / (n_arc - 1)
            wa = math.sin((1.0 - s) * omega) / sin_o
            wb = math.sin(s * omega) / sin_o
            x0, x1, x2 = wa * a[0] + wb * b[0], wa * a[1] + wb * b[1], wa * a[2] + wb * b[2]
            n = math.sqrt(x0 * x0 + x1 * x1 + x2 * x2)
            out[m, 0] = centre[0] + band_r * x0 / n
            out[m, 1] = centre[1] + band_r * x1 / n
            out[m, 2] = centre[2] + band_r * x2 / n
            owner[m] = -1
            m += 1
    hub = np.empty(3)
    face = np.empty(3)
    for k in range(4):
        for d in range(3):
            face[d] = conn_T[k, d, 3]
            hub[d] = centre[d] + band_r * p[k, d]
        out[m, :] = face
        owner[m] = k
        m += 1
        _ring(face, p[k], conn_r, n_ring, out[m : m + n_ring])
        owner[m : m + n_ring] = k
        m += n_ring
        _ring(hub, p[k], conn_r, n_ring, out[m : m + n_ring])
        owner[m : m + n_ring] = k
        m += n_ring


@numba.njit(cache=True)
def _first_hit(
    centres: FloatArray,
    conn_T: FloatArray,
    pair_list: npt.NDArray[np.int64],
    exempt: npt.NDArray[np.bool_],
    base: npt.NDArray[np.bool_],
    n_arc: int,
    n_ring: int,
    band_r: float,
    conn_r: float,
    contact: float,
    base_tol: float,
    L: float,
    pairs: npt.NDArray[np.int64],
) -> int:
    """-1 when free; ``p`` when pair ``p`` collides; ``P + i`` when module i hits the base."""
    n = centres.shape[0]
    k_pts = 6 * n_arc + 4 * (1 + 2 * n_ring)
    pts = np.empty((n, k_pts, 3))
    owner = np.empty(k_pts, dtype=np.int64)
    done = np.zeros(n, dtype=np.bool_)
    reach = L + contact
    c2 = contact * contact
    for q in range(pair_list.shape[0]):
        i, j = pair_list[q, 0], pair_list[q, 1]
        dx = centres[i, 0] - centres[j, 0]
        dy = centres[i, 1] - centres[j, 1]
        dz = centres[i, 2] - centres[j, 2]
        if dx * dx + dy * dy + dz * dz >= 4.0 * reach * reach:
            continue
        for m in (i, j):
            if not done[m]:
                _points(
                    centres[m], conn_T[m], n_arc, n_ring, band_r, conn_r, L, pairs, pts[m], owner
                )
                done[m] = True
        for a in range(k_pts):
            if owner[a] >= 0 and exempt[q, 0, owner[a]]:
                continue
            pa = pts[i, a]
            ex = pa[0] - centres[j, 0]
            ey = pa[1] - centres[j, 1]
            ez = pa[2] - centres[j, 2]
            if ex * ex + ey * ey + ez * ez >= reach * reach:
                continue
            for b in range(k_pts):
                if owner[b] >= 0 and exempt[q, 1, owner[b]]:
                    continue
                pb = pts[j, b]
                fx, fy, fz = pa[0] - pb[0], pa[1] - pb[1], pa[2] - pb[2]
                if fx * fx + fy * fy + fz * fz < c2:
                    return q
    for i in range(n):
        if not base[i]:
            continue
        if not done[i]:
            _points(centres[i], conn_T[i], n_arc, n_ring, band_r, conn_r, L, pairs, pts[i], owner)
            done[i] = True
        for a in range(k_pts):
            if pts[i, a, 2] < -base_tol:
                return pair_list.shape[0] + i
    return -1


def body_points(
    centre_mm: FloatArray, conn_T: Frames, model: BodyModel = SIMULATOR_BODY
) -> tuple[FloatArray, npt.NDArray[np.int64]]:
    """The sample points (K, 3) of one module's body and their owners (K,).

    ``owner`` is the connector index 0..3 (A..D) of a connector point, -1 for a band.
    """
    n_arc, n_ring, band_r, conn_r, _, _, L = model.kernel_args()
    k_pts = 6 * n_arc + 4 * (1 + 2 * n_ring)
    out = np.empty((k_pts, 3))
    owner = np.empty(k_pts, dtype=np.int64)
    _points(
        np.ascontiguousarray(centre_mm, dtype=np.float64),
        np.ascontiguousarray(conn_T, dtype=np.float64),
        n_arc,
        n_ring,
        band_r,
        conn_r,
        L,
        _PAIRS,
        out,
        owner,
    )
    return out, owner


class CollisionQuery:
    """Which pairs and which modules to test, and which connectors are exempt.

    Args:
        n_modules: modules in the assembly.
        pairs: (i, j) module pairs to test.
        mated: (i, connector of i, j, connector of j) faces that touch by design;
            those connectors are exempt in that pair's test.
        base: modules to test against the base plane.
        model: the body model.
    """

    def __init__(
        self,
        n_modules: int,
        pairs: list[tuple[int, int]],
        mated: list[tuple[int, int, int, int]],
        base: list[int],
        model: BodyModel = PLANNING_BODY,
    ) -> None:
        self.n_modules = n_modules
        self.pairs = np.array(sorted({(min(a, b), max(a, b)) for a, b in pairs}), dtype=np.int64)
        self.pairs = self.pairs.reshape(-1, 2)
        self.exempt = np.zeros((len(self.pairs), 2, 4), dtype=np.bool_)
        index = {(int(a), int(b)): q for q, (a, b) in enumerate(self.pairs)}
        for i, ci, j, cj in mated:
            if (min(i, j), max(i, j)) not in index:
                continue
            q = index[(min(i, j), max(i, j))]
            first, second = (ci, cj) if i < j else (cj, ci)
            self.exempt[q, 0, first] = True
            self.exempt[q, 1, second] = True
        self.base = np.zeros(n_modules, dtype=np.bool_)
        self.base[list(base)] = True
        self.model = model
        self._args = model.kernel_args()

    @classmethod
    def all_pairs(
        cls,
        n_modules: int,
        mated: list[tuple[int, int, int, int]],
        model: BodyModel = PLANNING_BODY,
    ) -> CollisionQuery:
        """Every pair and every module against the base."""
        pairs = [(i, j) for i in range(n_modules) for j in range(i + 1, n_modules)]
        return cls(n_modules, pairs, mated, list(range(n_modules)), model)

    def first_hit(self, centres: FloatArray, conn_T: Frames) -> tuple[int, int] | None:
        """None when free, else the colliding (i, j), with j = -1 for the base plane."""
        n_arc, n_ring, band_r, conn_r, contact, base_tol, L = self._args
        hit = _first_hit(
            np.ascontiguousarray(centres),
            np.ascontiguousarray(conn_T),
            self.pairs,
            self.exempt,
            self.base,
            n_arc,
            n_ring,
            band_r,
            conn_r,
            contact,
            base_tol,
            L,
            _PAIRS,
        )
        if hit < 0:
            return None
        if hit < len(self.pairs):
            return int(self.pairs[hit, 0]), int(self.pairs[hit, 1])
        return hit - len(self.pairs), -1

    def free(self, centres: FloatArray, conn_T: Frames) -> bool:
        """True when nothing collides in one state ((N, 3) and (N, 4, 4, 4))."""
        return self.first_hit(centres, conn_T) is None
