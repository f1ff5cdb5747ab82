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
  limit from below. After each batch, unless ``refine`` is off, the reached set grows
  into neighbouring cells: proposals start from the pose that reached a neighbour,
  move the connector into the new cell and perturb the free parameters slightly;
  a valid one marks the cell. Thin parts of the workspace that uniform samples find
  only after billions of draws are filled in a fraction of a second, and every cell
  counted still has a valid pose inside it. Convergence rule: start with
  ``initial_samples`` and double the uniform samples (adding as many new samples as
  already drawn, refining after each batch) until one doubling adds less than
  ``tolerance`` (a fraction of the sphere), or ``max_samples`` would be exceeded
  (``converged`` is then False).
* **cell-centre** (A and the other connector both fixed): deterministic, each cell
  counts if the pose with the reached connector at the cell centre is valid.

Connector B with C fixed is the mirror image of C with B fixed (theta -> -theta).

>>> import math
>>> r = workspace("C", fix_a_rad=0.0, fix_other_rad=(0.0, math.radians(240)),
...               resolution_rad=math.radians(5))
>>> r.method, round(r.ws, 4)  # C on phi in [0, 90], theta in [60, 180] deg
('cell-centre', 0.1667)
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Final, Literal

import numpy as np
import numpy.typing as npt

from kinematics import _workspace_kernels as kernels
from kinematics._types import BoolArray, FloatArray
from kinematics._workspace_sampler import Sampler
from kinematics.constraints import DEFAULT_LIMITS, ConstraintLimits
from kinematics.sphere_grid import SphereGrid
from topology.errors import InputError

__all__ = [
    "DEFAULT_RESOLUTION_RAD",
    "DEFAULT_TOLERANCE",
    "Connector",
    "SphereGrid",
    "WorkspaceResult",
    "connector_band",
    "pair_workspace",
    "pose_box",
    "workspace",
]

Connector = Literal["B", "C"]
Method = Literal["sampled", "cell-centre"]

DEFAULT_RESOLUTION_RAD: Final = math.radians(2.0)
#: Largest gain (fraction of the sphere) from the last doubling at convergence: 0.1 pp.
DEFAULT_TOLERANCE: Final = 1e-3
_ROW: Final = {"B": 1, "C": 2}
_TWO_PI: Final = 2.0 * math.pi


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


def pose_box(limits: ConstraintLimits = DEFAULT_LIMITS) -> tuple[FloatArray, FloatArray]:
    """Bounds (5,) of (phi_A, phi_B, theta_B, phi_C, theta_C) in rad, lower and upper.

    Every elevation on :func:`connector_band`; eq. (5) with the centre inside puts B
    at theta in (pi, 2 pi) and C in (0, pi).
    """
    lo, hi = connector_band(limits)
    return np.array([lo, lo, math.pi, lo, 0.0]), np.array([hi, hi, _TWO_PI, hi, math.pi])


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
    box = _sampling_box(connector, fix_a_rad, fix_other, limits)
    sampler = Sampler(_ROW[connector], grid, limits, box, seed)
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

    Raises:
        InputError: a connector other than B or C, a position that is not finite.
    """
    if connector not in _ROW:
        raise InputError(f"connector {connector!r}: must be 'B' or 'C'")
    a = np.ascontiguousarray(phi_a_rad, dtype=np.float64).reshape(-1)
    other = np.asarray(other_rad, dtype=np.float64).reshape(-1, 2)
    if not (np.isfinite(a).all() and np.isfinite(other).all()):
        raise InputError("pair_workspace: positions of A and the other connector must be finite")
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
