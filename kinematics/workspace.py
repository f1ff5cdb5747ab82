"""Workspace of an output connector (Sec. IV-B): the share of the sphere it can reach.

The reached connector (B or C) is binned on a latitude-longitude grid of its sphere
(:class:`SphereGrid`, cells of ``resolution`` by ``resolution``, weighted by their
area). A and the other output connector are either free or fixed; D is the input.

Two estimators, chosen by what is free:

* **sampled** (A or the other connector free): poses are drawn uniformly (phi_A
  uniform on A's arc; B and C area-uniform on the band of elevations that
  ``edge_range`` allows with D, and, with ``require_centre_inside``, on the side of
  the plane DOA that handedness gives them), checked against all four constraints,
  and the cell of the reached connector of every valid pose is marked. A cell counts
  once any valid pose puts the connector in it, so the estimate grows towards its
  limit from below. Convergence rule: start with ``initial_samples`` and double the
  sample count (adding as many new samples as already drawn) until one doubling adds
  less than ``tolerance`` (a fraction of the sphere), or ``max_samples`` is reached
  (``converged`` is then False).
* **cell-centre** (A and the other connector both fixed): deterministic, each cell
  counts if the pose with the reached connector at the cell centre is valid.

Connector B with C fixed is the mirror image of C with B fixed (theta -> -theta).

>>> import math
>>> r = workspace("C", fix_a_rad=0.0, fix_other_rad=(0.0, math.radians(270)),
...               resolution_rad=math.radians(5))
>>> r.method, round(r.ws, 4)
('cell-centre', 0.0739)
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from typing import Final, Literal

import numpy as np
import numpy.typing as npt

from kinematics import _workspace_kernels as kernels
from kinematics._types import BoolArray, FloatArray
from kinematics.constraints import DEFAULT_LIMITS, ConstraintLimits
from topology.errors import InputError

__all__ = [
    "DEFAULT_RESOLUTION_RAD",
    "DEFAULT_TOLERANCE",
    "Connector",
    "SphereGrid",
    "WorkspaceResult",
    "connector_band",
    "pair_workspace",
    "workspace",
]

Connector = Literal["B", "C"]
Method = Literal["sampled", "cell-centre"]

DEFAULT_RESOLUTION_RAD: Final = math.radians(2.0)
#: Largest gain (fraction of the sphere) from the last doubling at convergence: 0.1 pp.
DEFAULT_TOLERANCE: Final = 1e-3
_ROW: Final = {"B": 1, "C": 2}
_CHUNK: Final = 1 << 20
_TWO_PI: Final = 2.0 * math.pi


@dataclass(frozen=True)
class SphereGrid:
    """Latitude-longitude cells of equal angular size on the unit sphere.

    Row ``i`` spans latitudes ``[-pi/2 + i res, -pi/2 + (i+1) res]``, column ``j``
    longitudes ``[j res, (j+1) res]``; ``resolution_rad`` divides pi.
    """

    resolution_rad: float
    n_lat: int = field(init=False)
    n_lon: int = field(init=False)

    def __post_init__(self) -> None:
        res = self.resolution_rad
        n = round(math.pi / res) if math.isfinite(res) and res > 0 else 0
        if n < 2 or abs(n * res - math.pi) > 1e-9:
            raise InputError(
                f"grid resolution {math.degrees(res):g} deg: must divide 180 deg into "
                "at least 2 rows"
            )
        object.__setattr__(self, "n_lat", n)
        object.__setattr__(self, "n_lon", 2 * n)

    @property
    def shape(self) -> tuple[int, int]:
        return (self.n_lat, self.n_lon)

    @property
    def lat_centres_rad(self) -> FloatArray:
        """(n_lat,) latitudes of the cell centres."""
        i = np.arange(self.n_lat, dtype=np.float64)
        lat: FloatArray = -0.5 * math.pi + (i + 0.5) * self.resolution_rad
        return lat

    @property
    def lon_centres_rad(self) -> FloatArray:
        """(n_lon,) longitudes of the cell centres, in [0, 2 pi)."""
        lon: FloatArray = (np.arange(self.n_lon, dtype=np.float64) + 0.5) * self.resolution_rad
        return lon

    @property
    def cell_area(self) -> FloatArray:
        """(n_lat,) area of one cell of each row as a fraction of the sphere."""
        edges = -0.5 * math.pi + np.arange(self.n_lat + 1) * self.resolution_rad
        area: FloatArray = np.diff(np.sin(edges)) * self.resolution_rad / (4.0 * math.pi)
        return area

    def area_of(self, mask: npt.ArrayLike) -> float:
        """Fraction of the sphere covered by the cells where ``mask`` (n_lat, n_lon) holds."""
        m = np.asarray(mask, dtype=bool)
        return float(np.sum(m * self.cell_area[:, None]))


@dataclass(frozen=True, kw_only=True)
class WorkspaceResult:
    """The workspace of one connector, with how it was measured."""

    connector: Connector
    ws: float
    """Fraction of the sphere's surface the connector reaches, 0..1."""
    reached: BoolArray
    """(n_lat, n_lon) cells of ``grid`` the connector reaches."""
    grid: SphereGrid
    method: Method
    samples: int
    """Poses checked: uniform samples plus refinement proposals, or cells evaluated."""
    uniform_samples: int
    """Poses drawn uniformly (0 for the cell-centre method)."""
    valid_samples: int
    """Uniform samples that were valid (valid cells for the cell-centre method)."""
    seed: int | None
    converged: bool
    history: tuple[tuple[int, float], ...]
    """(poses checked so far, ws) after the first batch and after each doubling."""
    tolerance: float
    refined: bool
    fix_a_rad: float | None
    fix_other_rad: tuple[float, float] | None
    limits: ConstraintLimits

    @property
    def last_gain(self) -> float:
        """What the last doubling added to ``ws`` (0 for the cell-centre method)."""
        if len(self.history) < 2:
            return 0.0
        return self.history[-1][1] - self.history[-2][1]


def connector_band(limits: ConstraintLimits = DEFAULT_LIMITS) -> tuple[float, float]:
    """Elevations (rad) an output connector can take: ``delta_XD = pi/2 + phi_X``.

    This is also A's arc (phi_A in [-30, 90] deg by default). The samplers keep to
    the band exactly: widening it by the edge tolerance would touch a whole row of
    cells below -30 deg that only the tolerance admits.
    """
    return limits.delta_min_rad - 0.5 * math.pi, limits.delta_max_rad - 0.5 * math.pi


def _check_fixed(
    fix_a_rad: float | None, fix_other_rad: tuple[float, float] | None, limits: ConstraintLimits
) -> tuple[float, float] | None:
    if fix_a_rad is not None:
        lo, hi = connector_band(limits)
        slack = limits.tol_rad
        if not (math.isfinite(fix_a_rad) and lo - slack <= fix_a_rad <= hi + slack):
            raise InputError(
                f"fix_a_rad {fix_a_rad!r}: phi_A must lie on A's arc "
                f"[{math.degrees(lo):.4g}, {math.degrees(hi):.4g}] deg"
            )
    if fix_other_rad is None:
        return None
    phi, theta = (float(x) for x in fix_other_rad)
    if not (math.isfinite(phi) and math.isfinite(theta) and abs(phi) <= 0.5 * math.pi):
        raise InputError(
            f"fix_other_rad {fix_other_rad!r}: need finite (phi, theta) with |phi| <= pi/2"
        )
    return phi, theta % _TWO_PI


def _sampling_box(
    connector: Connector,
    fix_a_rad: float | None,
    fix_other: tuple[float, float] | None,
    limits: ConstraintLimits,
) -> tuple[FloatArray, FloatArray]:
    """``lo``, ``span`` of (phi_A, z_B, theta_B, z_C, theta_C) for the sampler."""
    phi_lo, phi_hi = connector_band(limits)
    z_lo, z_hi = math.sin(phi_lo), math.sin(phi_hi)
    if limits.require_centre_inside:  # B and C on opposite sides of the plane DOA
        theta_b, theta_c = (math.pi, _TWO_PI), (0.0, math.pi)
    else:
        theta_b = theta_c = (0.0, _TWO_PI)
    box = [(phi_lo, phi_hi), (z_lo, z_hi), theta_b, (z_lo, z_hi), theta_c]
    if fix_a_rad is not None:
        box[0] = (fix_a_rad, fix_a_rad)
    if fix_other is not None:
        row = 3 - _ROW[connector]
        z = math.sin(fix_other[0])
        box[2 * row - 1], box[2 * row] = (z, z), (fix_other[1], fix_other[1])
    lo = np.array([b[0] for b in box])
    return lo, np.array([b[1] for b in box]) - lo


def workspace(
    connector: Connector = "C",
    *,
    fix_a_rad: float | None = None,
    fix_other_rad: tuple[float, float] | None = None,
    limits: ConstraintLimits = DEFAULT_LIMITS,
    resolution_rad: float = DEFAULT_RESOLUTION_RAD,
    seed: int = 0,
    tolerance: float = DEFAULT_TOLERANCE,
    initial_samples: int | None = None,
    max_samples: int = 1 << 28,
    refine: bool = True,
) -> WorkspaceResult:
    """WS of ``connector`` with A and the other output connector free or fixed.

    Args:
        connector: ``"B"`` or ``"C"``, the connector whose reach is measured.
        fix_a_rad: phi_A if A is fixed (on its arc), else None (free).
        fix_other_rad: (phi, theta) of the other output connector (C when measuring
            B, B when measuring C) if fixed, else None.
        resolution_rad: cell size of the reached connector's grid; divides pi.
        seed: seed of the numpy Generator that draws the samples.
        tolerance: stop when a doubling adds less than this (fraction of the sphere).
        initial_samples: first batch; default about 128 per cell, a power of two (at
            most ``max_samples``).
        max_samples: give up doubling beyond this many poses (``converged`` False).
        refine: after each batch, grow the reached set into neighbouring cells from
            the poses that reached their neighbours (see the module docstring).

    Raises:
        InputError: a connector other than B or C, a fixed position off its range,
            a resolution that does not divide 180 deg, a negative seed or tolerance.
    """
    if connector not in _ROW:
        raise InputError(f"connector {connector!r}: must be 'B' or 'C'")
    grid = SphereGrid(resolution_rad)
    fix_other = _check_fixed(fix_a_rad, fix_other_rad, limits)
    if fix_a_rad is not None and fix_other is not None:
        return _centre_workspace(connector, fix_a_rad, fix_other, limits, grid)
    if isinstance(seed, bool) or not (isinstance(seed, int) and seed >= 0):
        raise InputError(f"seed {seed!r}: must be an integer >= 0")
    if not (math.isfinite(tolerance) and tolerance > 0):
        raise InputError(f"tolerance {tolerance!r}: must be a positive fraction")
    if initial_samples is None:
        cells = grid.n_lat * grid.n_lon
        initial_samples = min(1 << max(14, math.ceil(math.log2(cells * 128))), max_samples)
    if not 1 <= initial_samples <= max_samples:
        raise InputError(f"need 1 <= initial_samples {initial_samples} <= max_samples")
    sampler = _Sampler(
        connector, grid, limits, _sampling_box(connector, fix_a_rad, fix_other, limits), seed
    )
    history: list[tuple[int, float]] = []
    target = initial_samples
    while True:
        sampler.draw_until(target)
        if refine:
            sampler.refine()
        history.append((sampler.checked, grid.area_of(sampler.reached)))
        converged = len(history) > 1 and history[-1][1] - history[-2][1] < tolerance
        if converged or 2 * sampler.drawn > max_samples:
            break
        target = 2 * sampler.drawn
    return WorkspaceResult(
        connector=connector,
        ws=history[-1][1],
        reached=sampler.reached,
        grid=grid,
        method="sampled",
        samples=sampler.checked,
        uniform_samples=sampler.drawn,
        valid_samples=sampler.valid,
        seed=seed,
        converged=converged,
        history=tuple(history),
        tolerance=tolerance,
        refined=refine,
        fix_a_rad=fix_a_rad,
        fix_other_rad=fix_other,
        limits=limits,
    )


#: Step sizes of the refinement proposals, cycled: 11.5 deg down to 0.36 deg.
_SIGMA: Final[FloatArray] = 0.2 * 0.5 ** (np.arange(32, dtype=np.float64) % 6)
_NEIGHBOURS: Final = tuple((di, dj) for di in (-1, 0, 1) for dj in (-1, 0, 1) if di or dj)


class _Sampler:
    """The state of one sampled measurement: reached cells and their witness poses."""

    def __init__(
        self,
        connector: Connector,
        grid: SphereGrid,
        limits: ConstraintLimits,
        box: tuple[FloatArray, FloatArray],
        seed: int,
    ) -> None:
        self.grid, self.row = grid, _ROW[connector]
        self.lo, self.span = box
        self.kargs = limits.kernel_args()
        self.rng = np.random.default_rng(seed)
        cells = grid.n_lat * grid.n_lon
        self.flat = np.zeros(cells, dtype=bool)
        self.witness = np.zeros((cells, 5))
        self.drawn = self.valid = self.checked = 0

    @property
    def reached(self) -> BoolArray:
        return self.flat.reshape(self.grid.shape)

    def draw_until(self, target: int) -> None:
        """Uniform samples until ``target`` have been drawn in all."""
        g = self.grid
        while self.drawn < target:
            n = min(_CHUNK, target - self.drawn)
            self.valid += kernels.sample_reach(
                self.rng.random((n, 5)),
                self.lo,
                self.span,
                self.row,
                g.n_lat,
                g.n_lon,
                1.0 / g.resolution_rad,
                *self.kargs,
                self.flat,
                self.witness,
            )
            self.drawn += n
            self.checked += n

    def refine(self) -> None:
        """Grow into frontier cells, pass after pass, until a pass reaches none."""
        g = self.grid
        for _ in range(g.n_lat + g.n_lon):
            cells, neighbours = _frontier(self.reached)
            if not len(cells):
                return
            u = self.rng.random((len(cells), len(_SIGMA), 6))
            found, params, tries = kernels.refine_cells(
                cells,
                neighbours,
                self.witness,
                u,
                _SIGMA,
                self.lo,
                self.span,
                self.row,
                g.n_lat,
                g.n_lon,
                g.resolution_rad,
                *self.kargs,
            )
            self.checked += tries
            if not found.any():
                return
            self.flat[cells[found]] = True
            self.witness[cells[found]] = params[found]


def _frontier(reached: BoolArray) -> tuple[npt.NDArray[np.int64], npt.NDArray[np.int64]]:
    """Unreached cells with a reached 8-neighbour (longitude wraps), and those neighbours.

    Returns the flat cell indices (F,) and their reached neighbours (F, 8), -1 padded.
    """
    n_lat, n_lon = reached.shape
    i, j = np.indices(reached.shape)
    index = np.full((n_lat, n_lon, 8), -1, dtype=np.int64)
    for k, (di, dj) in enumerate(_NEIGHBOURS):
        ii, jj = i + di, (j + dj) % n_lon
        inside = (ii >= 0) & (ii < n_lat)
        ii = np.clip(ii, 0, n_lat - 1)
        ok = inside & reached[ii, jj]
        index[..., k] = np.where(ok, ii * n_lon + jj, -1)
    frontier = ~reached & np.any(index >= 0, axis=-1)
    cells = np.flatnonzero(frontier).astype(np.int64)
    neighbours = -np.sort(-index[frontier], axis=-1)  # valid indices first, -1 last
    return cells, np.ascontiguousarray(neighbours)


def _centre_workspace(
    connector: Connector,
    fix_a_rad: float,
    fix_other: tuple[float, float],
    limits: ConstraintLimits,
    grid: SphereGrid,
) -> WorkspaceResult:
    mask = kernels.centre_mask(
        fix_a_rad,
        math.sin(fix_other[0]),
        fix_other[1],
        _ROW[connector],
        np.sin(grid.lat_centres_rad),
        grid.lon_centres_rad,
        *limits.kernel_args(),
    )
    ws = grid.area_of(mask)
    cells = grid.n_lat * grid.n_lon
    return WorkspaceResult(
        connector=connector,
        ws=ws,
        reached=mask,
        grid=grid,
        method="cell-centre",
        samples=cells,
        uniform_samples=0,
        valid_samples=int(mask.sum()),
        seed=None,
        converged=True,
        history=((cells, ws),),
        tolerance=0.0,
        refined=False,
        fix_a_rad=fix_a_rad,
        fix_other_rad=fix_other,
        limits=limits,
    )


def pair_workspace(
    connector: Connector,
    phi_a_rad: npt.ArrayLike,
    other_rad: npt.ArrayLike,
    *,
    grid: SphereGrid,
    limits: ConstraintLimits = DEFAULT_LIMITS,
    nonzero_only: bool = False,
) -> FloatArray:
    """Cell-centre WS of ``connector`` for every pair (A at ``phi_a_rad``, other fixed).

    Args:
        phi_a_rad: (NA,) elevations of A.
        other_rad: (NB, 2) positions (phi, theta) of the other output connector.
        nonzero_only: stop each pair at its first valid cell; the entries are then
            only meaningful as ``> 0`` (the test WSB needs), and much faster.

    Returns:
        (NA, NB) fractions of the sphere.
    """
    if connector not in _ROW:
        raise InputError(f"connector {connector!r}: must be 'B' or 'C'")
    a = np.ascontiguousarray(phi_a_rad, dtype=np.float64).reshape(-1)
    other = np.asarray(other_rad, dtype=np.float64).reshape(-1, 2)
    result: FloatArray = kernels.pair_ws(
        a,
        np.ascontiguousarray(np.sin(other[:, 0])),
        np.ascontiguousarray(other[:, 1]),
        _ROW[connector],
        np.sin(grid.lat_centres_rad),
        grid.lon_centres_rad,
        grid.cell_area,
        *limits.kernel_args(),
        nonzero_only,
    )
    return result
