"""The data behind Fig. 4 of the paper: WSA, WSB and the workspace maps of C.

Definitions (Sec. IV-B), with the enumeration grids they depend on:

* ``ws_ab[a, i, j]``: WS of C (cell-centre method on ``c_grid``) with A at
  ``a_grid_rad[a]`` and B at the centre of cell (i, j) of ``b_grid``.
* **WSA** (``wsa[a]``): the paper's sum of WS of C over the enumerated B positions,
  ``sum_ij ws_ab[a, i, j]``. It grows with the number of B positions, so
  ``wsa_mean[a]``, the area-weighted mean over B on the sphere, is given beside it.
* **WSB** (``wsb[i, j]``): for B at cell (i, j), the fraction of the enumerated A
  positions for which C has a non-zero workspace, ``mean_a (ws_ab[a, i, j] > 0)``.

The default A grid is phi_A = -30, -20, ..., 80 deg: at phi_A = 90 deg A is
antipodal to D, the arm of SLG_AD at D has no direction and ``clearance`` fails, so
that end of the arc has no workspace at all and is left out.

Panels: (a) WSB over B; (b) WSA over phi_A; (c) WS of C with A and B free;
(d) ``ws_ab`` over B for selected A; (e) for each selected A the WS of C with B free
(the starred diagram) and with B at selected positions. The text of the paper swaps
(a) and (b) against its caption; the caption's letters are used here.
"""

from __future__ import annotations

import math
from collections.abc import Callable
from dataclasses import dataclass
from typing import Final

import numpy as np
import numpy.typing as npt

from kinematics._types import FloatArray
from kinematics.constraints import DEFAULT_LIMITS, ConstraintLimits
from kinematics.workspace import (
    DEFAULT_RESOLUTION_RAD,
    SphereGrid,
    WorkspaceResult,
    pair_workspace,
    workspace,
)
from topology.errors import InputError

__all__ = [
    "DEFAULT_A_GRID_RAD",
    "DEFAULT_SELECTED_A_RAD",
    "DEFAULT_SELECTED_B_RAD",
    "Figure4Data",
    "WsaWsb",
    "figure4_data",
    "wsa_wsb",
]

DEFAULT_A_GRID_RAD: Final = np.radians(np.arange(-30.0, 81.0, 10.0))
DEFAULT_SELECTED_A_RAD: Final = np.radians([-30.0, 0.0, 30.0, 60.0])
#: B positions (phi, theta) of panel (e): B rising on the meridian theta = 240 deg.
DEFAULT_SELECTED_B_RAD: Final = np.radians(
    [[-20.0, 240.0], [0.0, 240.0], [20.0, 240.0], [40.0, 240.0]]
)


@dataclass(frozen=True, kw_only=True)
class WsaWsb:
    """WS of C for every pair (A on ``a_grid_rad``, B at a ``b_grid`` centre)."""

    a_grid_rad: FloatArray
    b_grid: SphereGrid
    c_grid: SphereGrid
    ws_ab: FloatArray
    """(NA, nb_lat, nb_lon) fractions of the sphere."""
    wsa: FloatArray
    """(NA,) sum of ``ws_ab`` over the B positions (the paper's WSA)."""
    wsa_mean: FloatArray
    """(NA,) area-weighted mean of ``ws_ab`` over B on the sphere."""
    wsb: FloatArray
    """(nb_lat, nb_lon) fraction of A positions with a non-zero WS of C (WSB)."""


def _grid_centres(grid: SphereGrid) -> FloatArray:
    lat, lon = np.meshgrid(grid.lat_centres_rad, grid.lon_centres_rad, indexing="ij")
    centres: FloatArray = np.stack([lat, lon], axis=-1).reshape(-1, 2)
    return centres


def wsa_wsb(
    a_grid_rad: npt.ArrayLike = DEFAULT_A_GRID_RAD,
    *,
    b_grid: SphereGrid,
    c_grid: SphereGrid,
    limits: ConstraintLimits = DEFAULT_LIMITS,
) -> WsaWsb:
    """WSA and WSB on the given grids (cell-centre WS of C for every A, B pair).

    Cost: NA * (cells of ``b_grid``) * (cells of ``c_grid``) constraint checks, most
    of them ending at the first edge test. The default grids (12 A, 5-deg B and C
    cells) take a few seconds.
    """
    a = np.asarray(a_grid_rad, dtype=np.float64).reshape(-1)
    if not len(a):
        raise InputError("a_grid_rad: need at least one position of A")
    ws = pair_workspace("C", a, _grid_centres(b_grid), grid=c_grid, limits=limits)
    ws_ab = ws.reshape(len(a), *b_grid.shape)
    return WsaWsb(
        a_grid_rad=a,
        b_grid=b_grid,
        c_grid=c_grid,
        ws_ab=ws_ab,
        wsa=ws_ab.sum(axis=(1, 2)),
        wsa_mean=np.sum(ws_ab * b_grid.cell_area[None, :, None], axis=(1, 2)),
        wsb=np.mean(ws_ab > 0, axis=0),
    )


@dataclass(frozen=True, kw_only=True)
class Figure4Data:
    """Everything Fig. 4 (a)-(e) shows; see the module docstring for the panels."""

    limits: ConstraintLimits
    maps: WsaWsb
    """Panels (a) (``wsb``) and (b) (``wsa``)."""
    free: WorkspaceResult
    """Panel (c): WS of C with A and B free."""
    selected_a_rad: FloatArray
    """(K,) the A positions of panels (d) and (e)."""
    heatmaps: FloatArray
    """(K, nb_lat, nb_lon) panel (d): WS of C over B's position, per selected A."""
    selected_b_rad: FloatArray
    """(M, 2) the B positions (phi, theta) of panel (e)."""
    star: tuple[WorkspaceResult, ...]
    """(K,) panel (e), first column: A fixed, B free."""
    fixed: tuple[tuple[WorkspaceResult, ...], ...]
    """(K, M) panel (e), other columns: A and B fixed."""


def figure4_data(
    *,
    limits: ConstraintLimits = DEFAULT_LIMITS,
    a_grid_rad: npt.ArrayLike = DEFAULT_A_GRID_RAD,
    b_resolution_rad: float = math.radians(5.0),
    c_resolution_rad: float = math.radians(5.0),
    resolution_rad: float = DEFAULT_RESOLUTION_RAD,
    selected_a_rad: npt.ArrayLike = DEFAULT_SELECTED_A_RAD,
    selected_b_rad: npt.ArrayLike = DEFAULT_SELECTED_B_RAD,
    seed: int = 0,
    progress: Callable[[str], None] | None = None,
) -> Figure4Data:
    """Compute the data of Fig. 4 (a)-(e).

    Args:
        a_grid_rad: enumerated elevations of A for WSA and WSB.
        b_resolution_rad, c_resolution_rad: cell sizes of the enumerated B positions
            and of C's grid in the WSA/WSB sweep and the heatmaps of panel (d).
        resolution_rad: C's grid in the workspace maps of panels (c) and (e).
        selected_a_rad: (K,) A positions of panels (d) and (e), on A's arc.
        selected_b_rad: (M, 2) B positions (phi, theta) of panel (e).
        seed: seed of the sampled workspaces (panels (c) and (e), first column).
        progress: told what is being computed, before each part.

    Raises:
        InputError: a grid that does not divide 180 deg, a position off its range.
    """
    b_grid, c_grid = SphereGrid(b_resolution_rad), SphereGrid(c_resolution_rad)
    sel_a = np.asarray(selected_a_rad, dtype=np.float64).reshape(-1)
    sel_b = np.asarray(selected_b_rad, dtype=np.float64).reshape(-1, 2)
    say = progress if progress is not None else (lambda _: None)
    say("WSA and WSB over A's arc (panels a, b)")
    maps = wsa_wsb(a_grid_rad, b_grid=b_grid, c_grid=c_grid, limits=limits)
    say("heatmaps of C over B (panel d)")
    heat = pair_workspace("C", sel_a, _grid_centres(b_grid), grid=c_grid, limits=limits)

    total = 1 + len(sel_a) * (1 + len(sel_b))
    done = [0]

    def measure(phi_a: float | None, b: tuple[float, float] | None) -> WorkspaceResult:
        done[0] += 1
        say(f"workspace map {done[0]} of {total} (panels c, e)")
        return workspace(
            "C",
            fix_a_rad=phi_a,
            fix_other_rad=b,
            limits=limits,
            resolution_rad=resolution_rad,
            seed=seed,
        )

    star = tuple(measure(float(a), None) for a in sel_a)
    fixed = tuple(
        tuple(measure(float(a), (float(b[0]), float(b[1]))) for b in sel_b) for a in sel_a
    )
    return Figure4Data(
        limits=limits,
        maps=maps,
        free=measure(None, None),
        selected_a_rad=sel_a,
        heatmaps=heat.reshape(len(sel_a), *b_grid.shape),
        selected_b_rad=sel_b,
        star=star,
        fixed=fixed,
    )
