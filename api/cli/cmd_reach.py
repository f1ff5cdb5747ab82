"""``modur reach CONFIG MODULE.CONNECTOR --position X,Y,Z --axis X,Y,Z -o PLAN``:
move one free connector of a docked chain to a target pose (or along a trajectory of
targets, ``--targets FILE.json``) and write the plan.

Exit 0 with the plan written; 1 when the configuration is invalid, the module or
connector cannot reach (unknown, connected) or a target is unreachable (how near the
best state came, in mm and deg, and which limit bound it); 2 when an input cannot be
read or an argument is malformed.
"""

from __future__ import annotations

import argparse
import math
import sys
from pathlib import Path
from typing import Any

from api.cli._common import read_json_text
from api.cli._plans import write_plan
from api.cli.cmd_plan import read_configuration
from api.motions import parse_end, run_reach, target_from_data, targets_from_data
from topology.errors import InputError

__all__ = ["register", "run"]


def register(sub: Any) -> None:
    parser = sub.add_parser(
        "reach",
        help="move a connector of a docked chain to a target pose",
        description=(
            "Inverse kinematics over the modules between MODULE.CONNECTOR and its dock, "
            "then a collision-free motion to it: writes a plan of rotation steps (the "
            "plan document of `modur plan`) to PLAN. Positions in mm (world frame), "
            "directions as vectors, tolerances in mm and degrees."
        ),
    )
    parser.add_argument("config", metavar="CONFIG", help="the start configuration (JSON)")
    parser.add_argument("end", metavar="MODULE.CONNECTOR", help="the connector that reaches")
    parser.add_argument("--position", metavar="X,Y,Z", help="target face centre (mm)")
    parser.add_argument(
        "--axis", metavar="X,Y,Z", help="target outward axis z of the face (default: any)"
    )
    parser.add_argument(
        "--x-axis", metavar="X,Y,Z", help="target x axis of the face (default: any turn)"
    )
    parser.add_argument(
        "--targets",
        metavar="FILE.json",
        help="a trajectory instead: a JSON array of targets (docs/reach.md)",
    )
    parser.add_argument(
        "--position-tol", type=float, metavar="MM", help="position tolerance (default 1)"
    )
    parser.add_argument(
        "--angle-tol", type=float, metavar="DEG", help="axis and x-axis tolerance (default 1)"
    )
    parser.add_argument("--max-modules", type=int, metavar="N", help="modules nearest it that move")
    parser.add_argument("--seed", type=int, metavar="N", help="random seed (default 0)")
    parser.add_argument("--time-limit", type=float, metavar="S", help="seconds (default 30)")
    parser.add_argument("--ompl-planner", metavar="NAME", help="OMPL planner (RRTConnect)")
    parser.add_argument("-o", "--output", metavar="PLAN", required=True, help="plan file to write")
    parser.set_defaults(func=run)


def _triple(flag: str, text: str | None) -> list[float] | None:
    if text is None:
        return None
    parts = text.split(",")
    try:
        values = [float(p) for p in parts]
    except ValueError:
        values = []
    if len(values) != 3 or not all(math.isfinite(v) for v in values):
        raise InputError(f"{flag} {text!r}: three numbers X,Y,Z expected")
    return values


def _targets(args: argparse.Namespace) -> list[Any]:
    tols: dict[str, float] = {}
    if args.position_tol is not None:
        tols["position_tol_mm"] = args.position_tol
    if args.angle_tol is not None:
        tols["axis_tol_deg"] = tols["x_tol_deg"] = args.angle_tol
    if args.targets is not None:
        if args.position is not None or args.axis is not None:
            raise InputError("--targets replaces --position and --axis: give one or the other")
        try:
            text = Path(args.targets).read_text(encoding="utf-8")
        except (OSError, UnicodeDecodeError) as exc:
            raise InputError(f"{args.targets}: cannot read ({exc})") from exc
        data = read_json_text(text, where=args.targets)
        if tols and isinstance(data, list):
            data = [{**tols, **t} if isinstance(t, dict) else t for t in data]
        return targets_from_data(data, where=args.targets)
    if args.position is None:
        raise InputError("a target needs --position (and --axis), or --targets FILE")
    data = {
        "position_mm": _triple("--position", args.position),
        "axis": _triple("--axis", args.axis),
        "x_axis": _triple("--x-axis", args.x_axis),
        **tols,
    }
    return [target_from_data(data, where="target")]


def run(args: argparse.Namespace) -> int:
    parse_end(args.end)
    targets = _targets(args)
    start = read_configuration(args.config, what="configuration")
    options = {
        "seed": args.seed,
        "time_limit_s": args.time_limit,
        "max_modules": args.max_modules,
        "ompl_planner": args.ompl_planner,
    }
    document = run_reach(start, args.end, targets, options)
    write_plan(args.output, document)
    stats = document.stats
    end = document.steps[-1].waypoints[-1].t_s if document.steps else 0.0
    far_mm = max(r["position_mm"] for r in stats["reach"])
    far_deg = max(max(r["axis_deg"], r["x_deg"]) for r in stats["reach"])
    print(
        f"reach: {len(targets)} target(s), {len(document.steps)} step(s), {end:.1f} s of "
        f"motion, found in {stats['time_s']:.2f} s; wrote {args.output}\n"
        f"  {args.end} within {far_mm:.3f} mm and {far_deg:.3f} deg of its target(s); "
        "moving " + ", ".join(stats["moving"]),
        file=sys.stdout,
    )
    return 0
