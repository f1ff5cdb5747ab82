"""``modur experiment helix``: the paper's tracking experiment on a simulated module.

Prints the RMSE of connector C against the designed helix with all six SLG motors
and with SLG_BC's motor removed (``--no-redundant``: only without it).
"""

from __future__ import annotations

import argparse
from pathlib import Path
from typing import Any

import numpy as np

from api.cli._chain_helix import register_chain_helix
from api.cli._common import print_json, save_plot
from hw_bridge.helix import HelixResult, run_helix
from kinematics.module import pose_to_vectors
from topology.errors import InputError

__all__ = ["register", "run_helix_command"]


def register(sub: Any) -> None:
    exp = sub.add_parser("experiment", help="the paper's experiments on simulated modules")
    exp_sub = exp.add_subparsers(dest="experiment", metavar="NAME", required=True)
    helix = exp_sub.add_parser("helix", help="track connector C along the helix of Sec. V-A")
    helix.add_argument(
        "--no-redundant", action="store_true", help="only the run with SLG_BC's motor removed"
    )
    helix.add_argument("--json", action="store_true")
    helix.add_argument("--plot", type=Path, metavar="FILE.png", help="write a figure")
    helix.add_argument("--seed", type=int, default=0)
    helix.set_defaults(func=run_helix_command)
    register_chain_helix(exp_sub)


def _spherical_deg(v: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    phi = np.degrees(np.arcsin(np.clip(v[:, 2], -1, 1)))
    theta = np.degrees(np.mod(np.arctan2(v[:, 1], v[:, 0]), 2 * np.pi))
    return phi, theta


def _plot(results: list[HelixResult], path: Path) -> None:
    if path.suffix.lower() != ".png":
        raise InputError(f"--plot {path}: the figure is written as PNG (FILE.png)")
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, ax = plt.subplots(figsize=(6, 5))
    design = pose_to_vectors(results[0].goals_rad)[:, 2]
    phi, theta = _spherical_deg(design)
    ax.plot(theta, phi, "o--", color="black", ms=3, lw=0.8, label="design")
    for result in results:
        phi, theta = _spherical_deg(result.actual_c)
        label = "six SLG motors" if result.redundant else "SLG_BC motor removed"
        ax.plot(theta, phi, ".-", ms=3, label=f"{label}: RMSE {result.rmse_actual_deg:.2f} deg")
    ax.set_xlabel("theta_C (deg)")
    ax.set_ylabel("phi_C (deg)")
    ax.set_title("Connector C on the helix (HAPID, simulated module)")
    ax.legend(fontsize=8)
    fig.tight_layout()
    save_plot(fig, path)


def run_helix_command(args: argparse.Namespace) -> int:
    modes = [False] if args.no_redundant else [True, False]
    results = [run_helix(redundant=mode, seed=args.seed) for mode in modes]
    if args.plot is not None:
        _plot(results, args.plot)
    if args.json:
        print_json({"runs": [r.to_json() for r in results]})
    else:
        for r in results:
            what = "six SLG motors       " if r.redundant else "SLG_BC motor removed "
            print(
                f"{what} RMSE {r.rmse_actual_deg:.3f} deg (sensor-derived "
                f"{r.rmse_sensed_deg:.3f} deg) over {len(r.goals_rad)} goals"
            )
    return 0
