"""``modur workspace --chain CONFIG --end MODULE.CONNECTOR``: the reachable workspace of a
chain's end connector as JSON data and a figure (the multi-module version of Fig. 4)."""

from __future__ import annotations

from pathlib import Path
from typing import Any

import numpy as np

from planner.reach_sampling import ChainWorkspace

__all__ = ["chain_workspace_json", "chain_workspace_summary", "plot_chain_workspace"]

#: At most about this many reached points are drawn.
MAX_DRAWN = 20_000
METHOD = (
    "sampled: valid joint states of the moving modules (each module's pose parameters "
    "uniform in the pose box until it passes the four constraints, then collision-free "
    "assemblies kept), the reached face centres binned in cubic cells; the volume is the "
    "occupied cells' (a lower bound that grows with the samples), the samples doubled "
    "until one doubling adds less than the tolerance"
)


def chain_workspace_json(
    ws: ChainWorkspace, *, end: str, moving: list[str], centre_mm: np.ndarray
) -> dict[str, Any]:
    """The measurement: volume, how it was measured, and the spread of the reach."""
    reach = np.linalg.norm(ws.points_mm - centre_mm, axis=-1) if ws.samples else np.zeros(1)
    return {
        "end": end,
        "moving": moving,
        "volume_mm3": round(ws.volume_mm3, 1),
        "volume_m3": round(ws.volume_mm3 * 1e-9, 6),
        "method": METHOD,
        "cell_mm": ws.cell_mm,
        "cells": ws.cells,
        "samples": ws.samples,
        "seed": ws.seed,
        "converged": ws.converged,
        "tolerance_percent": round(100.0 * ws.tolerance, 6),
        "history": [{"samples": n, "volume_mm3": round(v, 1)} for n, v in ws.history],
        "reach_from_fixed_centre_mm": {
            "min": round(float(reach.min()), 3),
            "max": round(float(reach.max()), 3),
        },
        "bounds_mm": {
            "min": [round(float(x), 3) for x in ws.points_mm.min(axis=0)] if ws.samples else None,
            "max": [round(float(x), 3) for x in ws.points_mm.max(axis=0)] if ws.samples else None,
        },
    }


def chain_workspace_summary(data: dict[str, Any]) -> str:
    state = "converged" if data["converged"] else "NOT converged"
    last = data["history"][-2:] if len(data["history"]) > 1 else data["history"]
    gain = (
        100.0 * (last[-1]["volume_mm3"] - last[0]["volume_mm3"]) / last[0]["volume_mm3"]
        if len(last) == 2 and last[0]["volume_mm3"]
        else 0.0
    )
    return (
        f"workspace of {data['end']} (moving {', '.join(data['moving'])}): "
        f"{data['volume_m3']:.4f} m^3\n"
        f"  ({data['cell_mm']:g}-mm cells, {data['cells']:,} occupied, "
        f"{data['samples']:,} valid states sampled, {state}: the last doubling added "
        f"{gain:.2f} %)"
    )


def plot_chain_workspace(
    ws: ChainWorkspace, path: Path, *, title: str, chain_mm: np.ndarray
) -> Path:
    """Three projections of the reached face centres (about ``MAX_DRAWN`` of them), the
    start chain's centres drawn."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, axes = plt.subplots(1, 3, figsize=(13, 4.4))
    pts = ws.points_mm[:: max(1, len(ws.points_mm) // MAX_DRAWN)]  # every k-th: a light file
    for ax, (i, j), names in zip(
        axes, ((0, 1), (0, 2), (1, 2)), (("x", "y"), ("x", "z"), ("y", "z")), strict=True
    ):
        ax.scatter(pts[:, i], pts[:, j], s=0.8, alpha=0.3, color="tab:blue", linewidths=0)
        ax.plot(chain_mm[:, i], chain_mm[:, j], "o-", color="black", ms=4, lw=1.2)
        ax.set_xlabel(f"{names[0]} (mm)")
        ax.set_ylabel(f"{names[1]} (mm)")
        ax.set_aspect("equal", adjustable="datalim")
        ax.grid(alpha=0.3)
    axes[1].axhline(0.0, color="grey", lw=0.8)
    axes[2].axhline(0.0, color="grey", lw=0.8)
    fig.suptitle(
        f"{title}: {ws.volume_mm3 * 1e-9:.4f} m^3 ({ws.cell_mm:g}-mm cells, "
        f"{ws.samples:,} valid states); black: the start chain's centres",
        fontsize=10,
    )
    fig.tight_layout()
    try:
        fig.savefig(path, dpi=90)
    finally:
        plt.close(fig)
    return path
