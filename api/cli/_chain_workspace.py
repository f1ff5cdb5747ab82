"""``modur workspace --chain CONFIG --end MODULE.CONNECTOR [--plot FILE.png]``: the
reachable workspace of a chain's end connector (docs/reach.md)."""

from __future__ import annotations

import argparse
import math
from pathlib import Path

from api.chain_workspace_report import (
    chain_workspace_json,
    chain_workspace_summary,
    plot_chain_workspace,
)
from api.cli._common import limits_from_args, print_json
from api.cli.configfile import read_configuration
from api.motions import parse_end
from kinematics.constraints import DEFAULT_LIMITS
from topology.errors import InputError

__all__ = ["run_chain"]

DEFAULT_CELL_MM = 50.0
DEFAULT_TOLERANCE_PERCENT = 2.0
DEFAULT_MAX_SAMPLES = 65_536


def _check(args: argparse.Namespace) -> None:
    if args.chain is None or args.end is None:
        raise InputError("--chain CONFIG and --end MODULE.CONNECTOR go together")
    for flag in ("fix_a", "fix_b", "fix_c", "figures"):
        if getattr(args, flag) is not None:
            raise InputError(f"--{flag.replace('_', '-')}: not used with --chain")
    given, default = limits_from_args(args), DEFAULT_LIMITS
    if given.require_centre_inside != default.require_centre_inside or not all(
        math.isclose(getattr(given, f), getattr(default, f), abs_tol=1e-12)
        for f in ("delta_min_rad", "delta_max_rad", "gap_min_rad")
    ):
        raise InputError("limit flags: with --chain the planner's limits apply (docs/reach.md)")
    if args.cell is not None and not (math.isfinite(args.cell) and 1.0 <= args.cell <= 1000.0):
        raise InputError(f"--cell {args.cell:g}: a cell side in [1, 1000] mm")
    if args.seed < 0:
        raise InputError(f"--seed {args.seed}: must be an integer >= 0")
    tol = args.tolerance
    if tol is not None and not (math.isfinite(tol) and 0 < tol < 100):
        raise InputError(f"--tolerance {tol:g}: must be in (0, 100) percent")
    if args.max_samples is not None and args.max_samples < 1:
        raise InputError(f"--max-samples {args.max_samples}: must be a positive integer")
    if args.max_modules is not None and args.max_modules < 1:
        raise InputError(f"--max-modules {args.max_modules}: must be >= 1")
    if args.plot is not None:
        plot = Path(args.plot)
        if plot.suffix.lower() != ".png":
            raise InputError(f"--plot {plot}: the file name must end in .png")
        if not plot.parent.is_dir():
            raise InputError(f"--plot {plot}: the directory {plot.parent} does not exist")


def run_chain(args: argparse.Namespace) -> int:
    _check(args)
    module, connector = parse_end(args.end)
    from planner.reach import ReachProblem
    from planner.reach_limits import top_module
    from planner.reach_sampling import chain_workspace

    problem = ReachProblem.of(read_configuration(args.chain), module, connector, args.max_modules)
    space = problem.space()
    max_samples = args.max_samples if args.max_samples is not None else DEFAULT_MAX_SAMPLES
    ws = chain_workspace(
        space,
        problem.end,
        cell_mm=args.cell if args.cell is not None else DEFAULT_CELL_MM,
        tolerance=(args.tolerance if args.tolerance is not None else DEFAULT_TOLERANCE_PERCENT)
        / 100.0,
        first_samples=min(4096, max_samples),
        max_samples=max_samples,
        seed=args.seed,
    )
    ids = problem.state.topology.module_ids
    centres, _ = problem.state.model.frames(problem.state.poses)
    chain = problem.modules[::-1]  # from the dock to the end
    data = chain_workspace_json(
        ws,
        end=args.end,
        moving=[ids[m] for m in space.moving],
        centre_mm=centres[top_module(space)],
    )
    if args.plot is not None:
        plot = Path(args.plot)
        try:
            plot_chain_workspace(
                ws, plot, title=f"{args.end} of {Path(args.chain).name}", chain_mm=centres[chain]
            )
        except OSError as exc:
            raise InputError(f"--plot {plot}: cannot write ({exc.strerror or exc})") from exc
        data["plot"] = str(plot)
    if args.json:
        print_json(data)
    else:
        print(chain_workspace_summary(data))
    return 0
