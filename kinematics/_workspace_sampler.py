"""Sampled workspace measurement: uniform batches and the refinement into neighbours.

Used by :func:`kinematics.workspace.workspace`; see its module docstring for the
method. Every cell marked here is backed by a checked valid pose (its witness) whose
reached connector lies in that cell.
"""

from __future__ import annotations

from typing import Final

import numpy as np
import numpy.typing as npt

from kinematics import _workspace_kernels as kernels
from kinematics._types import BoolArray, FloatArray
from kinematics.constraints import ConstraintLimits
from kinematics.sphere_grid import SphereGrid

__all__ = ["Sampler", "frontier"]

_CHUNK: Final = 1 << 20
#: Step sizes of the refinement proposals, cycled: 11.5 deg down to 0.36 deg.
_SIGMA: Final[FloatArray] = 0.2 * 0.5 ** (np.arange(32, dtype=np.float64) % 6)
_NEIGHBOURS: Final = tuple((di, dj) for di in (-1, 0, 1) for dj in (-1, 0, 1) if di or dj)


class Sampler:
    """The state of one sampled measurement: reached cells and their witness poses.

    ``row`` is the reached connector's row in the role vectors (1 for B, 2 for C);
    ``box`` the (lo, span) of (phi_A, z_B, theta_B, z_C, theta_C) to sample.
    """

    def __init__(
        self,
        row: int,
        grid: SphereGrid,
        limits: ConstraintLimits,
        box: tuple[FloatArray, FloatArray],
        seed: int,
    ) -> None:
        self.grid, self.row = grid, row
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
            cells, neighbours = frontier(self.reached)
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


def frontier(reached: BoolArray) -> tuple[npt.NDArray[np.int64], npt.NDArray[np.int64]]:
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
