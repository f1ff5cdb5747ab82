"""PNG plots of workspace results (matplotlib, Agg canvas, no pyplot state).

Maps are equirectangular: azimuth theta (deg) across, elevation phi (deg) up, in the
module frame {O} (D at phi = -90, A at theta = 0).
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from pathlib import Path

import numpy as np
from matplotlib.axes import Axes
from matplotlib.backends.backend_agg import FigureCanvasAgg
from matplotlib.colors import ListedColormap
from matplotlib.figure import Figure

from kinematics._types import FloatArray
from kinematics.workspace import SphereGrid, WorkspaceResult
from kinematics.workspace_figures import Figure4Data

__all__ = ["FIGURE4_FILES", "plot_figure4", "plot_workspace"]

FIGURE4_FILES = {
    "a": "fig4a_wsb.png",
    "b": "fig4b_wsa.png",
    "c": "fig4c_ws_free.png",
    "d": "fig4d_heatmaps.png",
    "e": "fig4e_diagrams.png",
}
_REACHED = ListedColormap(["#f2f2f2", "#2b7bba"])
_ORDER = {"B": "C", "C": "B"}


def _edges(grid: SphereGrid) -> tuple[FloatArray, FloatArray]:
    res = math.degrees(grid.resolution_rad)
    lon: FloatArray = np.arange(grid.n_lon + 1, dtype=np.float64) * res
    lat: FloatArray = -90.0 + np.arange(grid.n_lat + 1, dtype=np.float64) * res
    return lon, lat


def _frame(ax: Axes, *, labels: bool = True) -> None:
    ax.set_xlim(0, 360)
    ax.set_ylim(-90, 90)
    ax.set_xticks(range(0, 361, 90))
    ax.set_yticks(range(-90, 91, 30))
    ax.grid(True, color="#999999", linewidth=0.4, alpha=0.6)
    if labels:
        ax.set_xlabel("theta (deg)")
        ax.set_ylabel("phi (deg)")


def _mark(ax: Axes, name: str, phi_rad: float, theta_rad: float) -> None:
    x, y = math.degrees(theta_rad) % 360.0, math.degrees(phi_rad)
    ax.plot([x], [y], marker="o", color="#d62728", markersize=5, markeredgecolor="k")
    ax.annotate(name, (x, y), xytext=(4, 4), textcoords="offset points", fontsize=8)


def _mask_map(ax: Axes, result: WorkspaceResult, title: str, *, labels: bool = True) -> None:
    xe, ye = _edges(result.grid)
    ax.pcolormesh(xe, ye, result.reached.astype(float), cmap=_REACHED, vmin=0, vmax=1)
    _frame(ax, labels=labels)
    if result.fix_a_rad is not None:
        _mark(ax, "A", result.fix_a_rad, 0.0)
    if result.fix_other_rad is not None:
        _mark(ax, _ORDER[result.connector], *result.fix_other_rad)
    ax.set_title(title, fontsize=9)


def _describe(result: WorkspaceResult) -> str:
    fixed = []
    other = _ORDER[result.connector]
    if result.fix_a_rad is None:
        fixed.append("A free")
    else:
        fixed.append(f"A at {math.degrees(result.fix_a_rad):.4g}")
    if result.fix_other_rad is None:
        fixed.append(f"{other} free")
    else:
        phi, theta = (math.degrees(x) for x in result.fix_other_rad)
        fixed.append(f"{other} at ({phi:.4g}, {theta:.4g})")
    return ", ".join(fixed)


def _save(fig: Figure, path: Path) -> Path:
    FigureCanvasAgg(fig)
    fig.savefig(path, dpi=120)
    return path


def plot_workspace(result: WorkspaceResult, path: Path) -> Path:
    """The cells ``result`` reaches, as a map; written to ``path`` (PNG)."""
    fig = Figure(figsize=(7.5, 4.2), layout="constrained")
    ax = fig.add_subplot()
    res = math.degrees(result.grid.resolution_rad)
    _mask_map(
        ax,
        result,
        f"WS of {result.connector} ({_describe(result)}): {100 * result.ws:.2f} % "
        f"({res:g}-deg cells, {result.method})",
    )
    return _save(fig, path)


def _heat(ax: Axes, grid: SphereGrid, values: FloatArray, vmax: float, label: str) -> None:
    xe, ye = _edges(grid)
    mesh = ax.pcolormesh(xe, ye, values, cmap="viridis", vmin=0, vmax=vmax)
    ax.figure.colorbar(mesh, ax=ax, label=label, shrink=0.9)


def _panel_a(data: Figure4Data, path: Path) -> Path:
    m = data.maps
    fig = Figure(figsize=(7.5, 4.2), layout="constrained")
    ax = fig.add_subplot()
    _heat(ax, m.b_grid, m.wsb, 1.0, "WSB")
    _frame(ax)
    a = np.degrees(m.a_grid_rad)
    ax.set_title(
        f"Fig. 4(a) WSB: share of {len(a)} A positions (phi_A {a[0]:g}..{a[-1]:g} deg) "
        "with WS of C > 0, over B",
        fontsize=9,
    )
    return _save(fig, path)


def _panel_b(data: Figure4Data, path: Path) -> Path:
    m = data.maps
    fig = Figure(figsize=(7.0, 4.0), layout="constrained")
    ax = fig.add_subplot()
    a = np.degrees(m.a_grid_rad)
    step = float(np.min(np.diff(a))) if len(a) > 1 else 10.0
    ax.bar(a, m.wsa, width=0.7 * step, color="#2b7bba")
    ax.set_xlabel("phi_A (deg)")
    ax.set_ylabel(f"WSA: sum of WS of C over {m.b_grid.n_lat * m.b_grid.n_lon} B positions")
    right = ax.twinx()
    right.plot(a, 100 * m.wsa_mean, "o-", color="#d62728")
    right.set_ylabel("area-weighted mean over B (%)", color="#d62728")
    right.set_ylim(0, 100 * max(float(m.wsa_mean.max()), 1e-3) * 1.15)
    ax.set_ylim(0, max(float(m.wsa.max()), 1e-3) * 1.15)
    bres, cres = (math.degrees(g.resolution_rad) for g in (m.b_grid, m.c_grid))
    ax.set_title(
        f"Fig. 4(b) WSA over phi_A (B on {bres:g}-deg, C on {cres:g}-deg cells)", fontsize=9
    )
    return _save(fig, path)


def _panel_d(data: Figure4Data, path: Path) -> Path:
    k = len(data.selected_a_rad)
    fig = Figure(figsize=(4.2 * k, 3.4), layout="constrained")
    vmax = 100 * max(float(data.heatmaps.max()), 1e-3)
    for n, phi_a in enumerate(data.selected_a_rad):
        ax = fig.add_subplot(1, k, n + 1)
        xe, ye = _edges(data.maps.b_grid)
        mesh = ax.pcolormesh(xe, ye, 100 * data.heatmaps[n], cmap="viridis", vmin=0, vmax=vmax)
        _frame(ax, labels=n == 0)
        for m, (phi, theta) in enumerate(data.selected_b_rad):
            ax.plot([math.degrees(theta)], [math.degrees(phi)], "w*", markersize=7)
            ax.annotate(
                str(m + 1),
                (math.degrees(theta), math.degrees(phi)),
                xytext=(4, -8),
                textcoords="offset points",
                color="w",
                fontsize=7,
            )
        ax.set_title(f"phi_A = {math.degrees(phi_a):.4g} deg", fontsize=9)
    fig.colorbar(mesh, ax=fig.axes, label="WS of C (%) for B here", shrink=0.9)
    fig.suptitle("Fig. 4(d) WS of C over the position of B (theta_B, phi_B), A fixed", fontsize=10)
    return _save(fig, path)


def _panel_e(data: Figure4Data, path: Path) -> Path:
    rows, cols = len(data.star), 1 + len(data.selected_b_rad)
    fig = Figure(figsize=(3.3 * cols, 2.2 * rows + 0.6), layout="constrained")
    for r in range(rows):
        results: Sequence[WorkspaceResult] = (data.star[r], *data.fixed[r])
        for c, result in enumerate(results):
            ax = fig.add_subplot(rows, cols, r * cols + c + 1)
            head = "* B free" if c == 0 else f"B{c}"
            a = math.degrees(data.selected_a_rad[r])
            _mask_map(ax, result, f"{head}, phi_A {a:.4g}: {100 * result.ws:.1f} %", labels=False)
    fig.suptitle(
        "Fig. 4(e) workspace of C: B free (*) and B at the positions 1-4 of panel (d)",
        fontsize=10,
    )
    return _save(fig, path)


def plot_figure4(data: Figure4Data, directory: Path) -> list[Path]:
    """Write the five panels of Fig. 4 into ``directory``; returns the files written."""
    free = data.free
    fig = Figure(figsize=(7.5, 4.2), layout="constrained")
    ax = fig.add_subplot()
    res = math.degrees(free.grid.resolution_rad)
    _mask_map(
        ax,
        free,
        f"Fig. 4(c) WS of C, A and B free: {100 * free.ws:.2f} % ({res:g}-deg cells)",
    )
    return [
        _panel_a(data, directory / FIGURE4_FILES["a"]),
        _panel_b(data, directory / FIGURE4_FILES["b"]),
        _save(fig, directory / FIGURE4_FILES["c"]),
        _panel_d(data, directory / FIGURE4_FILES["d"]),
        _panel_e(data, directory / FIGURE4_FILES["e"]),
    ]
