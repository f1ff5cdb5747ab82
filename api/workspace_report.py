"""Workspace results as JSON-ready dicts (degrees), for the command line and the service."""

from __future__ import annotations

from typing import Any

import numpy as np

from kinematics.constraints import ConstraintLimits
from kinematics.workspace import WorkspaceResult
from kinematics.workspace_figures import Figure4Data
from topology.units import rad_to_deg

__all__ = ["CONVERGENCE_RULE", "figure4_json", "limits_json", "result_json"]

CONVERGENCE_RULE = (
    "double the uniform samples (then refine into neighbouring cells) until one doubling "
    "adds less than the tolerance"
)
_OTHER = {"B": "C", "C": "B"}


def _deg(x: float) -> float:
    return round(rad_to_deg(float(x)), 6)


def limits_json(limits: ConstraintLimits) -> dict[str, Any]:
    return {
        "delta_min_deg": _deg(limits.delta_min_rad),
        "delta_max_deg": _deg(limits.delta_max_rad),
        "gap_min_deg": _deg(limits.gap_min_rad),
        "require_centre_inside": limits.require_centre_inside,
        "tol_deg": _deg(limits.tol_rad),
    }


def _position(phi_theta: tuple[float, float] | None) -> dict[str, float] | None:
    if phi_theta is None:
        return None
    return {"phi_deg": _deg(phi_theta[0]), "theta_deg": _deg(phi_theta[1])}


def result_json(result: WorkspaceResult) -> dict[str, Any]:
    """One workspace measurement: the figure, how it was measured, and the limits."""
    fixed: dict[str, Any] = {
        "A": None if result.fix_a_rad is None else {"phi_deg": _deg(result.fix_a_rad)},
        _OTHER[result.connector]: _position(result.fix_other_rad),
    }
    grid = result.grid
    out: dict[str, Any] = {
        "connector": result.connector,
        "ws": result.ws,
        "ws_percent": round(100.0 * result.ws, 4),
        "method": result.method,
        "resolution_deg": _deg(grid.resolution_rad),
        "grid": {
            "rows": grid.n_lat,
            "columns": grid.n_lon,
            "cells": "latitude-longitude, area-weighted; a cell counts once reached",
        },
        "samples": result.samples,
        "uniform_samples": result.uniform_samples,
        "valid_samples": result.valid_samples,
        "seed": result.seed,
        "converged": result.converged,
        "fixed": fixed,
        "limits": limits_json(result.limits),
    }
    if result.method == "sampled":
        out["convergence"] = {
            "rule": CONVERGENCE_RULE,
            "tolerance_pp": round(100.0 * result.tolerance, 6),
            "last_gain_pp": round(100.0 * result.last_gain, 6),
            "refined": result.refined,
            "history": [{"samples": n, "ws": ws} for n, ws in result.history],
        }
    return out


def _round(values: Any, digits: int = 6) -> Any:
    return np.round(np.asarray(values, dtype=float), digits).tolist()


def figure4_json(data: Figure4Data) -> dict[str, Any]:
    """The numbers behind Fig. 4 (a)-(e); maps are rows from phi = -90 deg upwards."""
    m = data.maps

    def grid_json(res_rad: float, what: str) -> dict[str, Any]:
        return {"resolution_deg": _deg(res_rad), "of": what}

    return {
        "limits": limits_json(data.limits),
        "grids": {
            "A": {"phi_deg": _round(np.degrees(m.a_grid_rad))},
            "B": grid_json(m.b_grid.resolution_rad, "enumerated B positions (cell centres)"),
            "C": grid_json(m.c_grid.resolution_rad, "C in the WSA/WSB sweep and panel (d)"),
            "maps": grid_json(data.free.grid.resolution_rad, "C in panels (c) and (e)"),
        },
        "a_wsb": {"wsb": _round(m.wsb)},
        "b_wsa": {"wsa": _round(m.wsa), "wsa_mean": _round(m.wsa_mean)},
        "c_free": result_json(data.free),
        "d_heatmaps": {
            "phi_a_deg": _round(np.degrees(data.selected_a_rad)),
            "ws": _round(data.heatmaps),
        },
        "e_diagrams": {
            "phi_a_deg": _round(np.degrees(data.selected_a_rad)),
            "b_deg": _round(np.degrees(data.selected_b_rad)),
            "ws_b_free": [r.ws for r in data.star],
            "ws_b_fixed": [[r.ws for r in row] for row in data.fixed],
        },
        "ws_free_percent": round(100.0 * data.free.ws, 4),
        "peak_wsa_phi_a_deg": _deg(float(m.a_grid_rad[int(np.argmax(m.wsa))])),
        "wsb_full_area_percent": round(100.0 * m.b_grid.area_of(m.wsb >= 1.0 - 1e-12), 4),
        "note": "panel letters follow the caption of Fig. 4; the text swaps (a) and (b)",
    }
