"""``modur experiment chain-helix``: the helix experiment on a chain's end connector."""

from __future__ import annotations

import argparse
from pathlib import Path
from typing import Any

from api.cli._common import print_json, save_plot
from topology.errors import InputError

__all__ = ["register_chain_helix"]


def register_chain_helix(exp_sub: Any) -> None:
    p = exp_sub.add_parser(
        "chain-helix",
        help="the end connector of a chain of 2-4 modules tracks a helix (simulated modules)",
    )
    p.add_argument("--modules", type=int, default=3, help="chain length, 2 to 4 (default 3)")
    p.add_argument("--goals", type=int, default=50, help="points on the helix (default 50)")
    p.add_argument("--json", action="store_true")
    p.add_argument("--plot", type=Path, metavar="FILE.png", help="write a figure")
    p.add_argument("--seed", type=int, default=0)
    p.set_defaults(func=_run)


def _plot(result: Any, path: Path) -> None:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig = plt.figure(figsize=(6, 5))
    ax = fig.add_subplot(projection="3d")
    d, a = result.design_mm, result.actual_mm
    ax.plot(d[:, 0], d[:, 1], d[:, 2], "o--", color="black", ms=3, lw=0.8, label="design")
    ax.plot(
        a[:, 0],
        a[:, 1],
        a[:, 2],
        ".-",
        ms=3,
        label=f"tracked: RMSE {result.rmse_position_mm:.2f} mm",
    )
    ax.set_xlabel("x (mm)")
    ax.set_ylabel("y (mm)")
    ax.set_zlabel("z (mm)")
    ax.set_title(f"End connector of a chain of {result.modules} on the helix (HAPID)")
    ax.legend(fontsize=8)
    fig.tight_layout()
    save_plot(fig, path)


def _run(args: argparse.Namespace) -> int:
    if not 2 <= args.modules <= 4:
        raise InputError(f"--modules {args.modules}: a chain of 2 to 4 modules")
    if not 2 <= args.goals <= 1000:
        raise InputError(f"--goals {args.goals}: 2 to 1000 points")
    if args.plot is not None and args.plot.suffix.lower() != ".png":
        raise InputError(f"--plot {args.plot}: the figure is written as PNG (FILE.png)")
    from api.chain_helix import chain_start, run_chain_helix

    result = run_chain_helix(chain_start(args.modules), goals=args.goals, seed=args.seed)
    if args.plot is not None:
        _plot(result, args.plot)
    if args.json:
        print_json(result.to_json())
    else:
        print(
            f"chain of {result.modules}, {result.goals} goals: end connector RMSE "
            f"{result.rmse_position_mm:.3f} mm (sensor-derived "
            f"{result.rmse_sensor_position_mm:.3f} mm), face axis {result.rmse_axis_deg:.3f} deg "
            f"off the plan\n  single module (C on its helix): RMSE {result.single_rmse_deg:.3f} "
            f"deg, {result.single_rmse_mm:.3f} mm at the face"
        )
    return 0
