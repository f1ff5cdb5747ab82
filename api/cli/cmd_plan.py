"""``modur plan START GOAL -o PLAN``: plan a reconfiguration and write the plan document.

Exit 0 with the plan written; 1 with the reason when the start or the goal is invalid
or no plan exists within the limits; 2 when an input cannot be read or parsed.
"""

from __future__ import annotations

import argparse
import json
import sys
from pathlib import Path
from typing import Any

from topology.configuration import Configuration
from topology.convert import parse_configuration
from topology.errors import InputError

__all__ = ["read_configuration", "register", "run"]


def register(sub: Any) -> None:
    parser = sub.add_parser(
        "plan",
        help="plan a reconfiguration from a start to a goal configuration",
        description=(
            "Search for a sequence of rotations and transitions from START to GOAL "
            "(configuration files) and write the plan document to PLAN."
        ),
    )
    parser.add_argument("start", metavar="START", help="the start configuration (JSON)")
    parser.add_argument("goal", metavar="GOAL", help="the goal configuration (JSON)")
    parser.add_argument("-o", "--output", metavar="PLAN", required=True, help="plan file to write")
    parser.add_argument(
        "--planner",
        choices=("astar", "bfs"),
        default="astar",
        help="search: A* (default) or breadth-first",
    )
    parser.add_argument(
        "--ompl-planner",
        default="RRTConnect",
        metavar="NAME",
        help="OMPL planner of every motion, e.g. RRTConnect (default), RRT, KPIECE1, BITstar",
    )
    parser.add_argument(
        "--time-limit", type=float, default=60.0, metavar="S", help="seconds (default %(default)g)"
    )
    parser.add_argument("--seed", type=int, default=0, metavar="N", help="random seed (default 0)")
    parser.add_argument(
        "--max-expansions",
        type=int,
        default=1000,
        metavar="N",
        help="search nodes to expand at most (default %(default)s)",
    )
    parser.add_argument(
        "--heuristic",
        choices=("matching", "counts"),
        default="matching",
        help="A*'s heuristic: modules out of place under a start-to-goal matching "
        "(default) or the connections the topology lacks",
    )
    parser.add_argument(
        "--weight",
        type=float,
        default=2.0,
        metavar="W",
        help="weighted A*: plans at most W times the fewest transitions found feasible; "
        "1 for the fewest (default %(default)g)",
    )
    parser.add_argument(
        "--match",
        choices=("renaming", "exact"),
        default="renaming",
        help="match the goal up to renaming modules (default) or by module id",
    )
    parser.add_argument(
        "--goal-joints",
        metavar="none|all|ID,...",
        default="none",
        help="goal modules whose joint states (from GOAL) the plan must also reach: none "
        "(default: the topology alone), all, or a comma-separated list of goal module ids",
    )
    parser.set_defaults(func=run)


def read_configuration(path: str, *, what: str) -> Configuration:
    """Read and parse a configuration file.

    Raises:
        InputError: the file cannot be read, or is not a configuration document.
        StructureError: it is one, with structural problems.
    """
    try:
        text = Path(path).read_bytes()
    except OSError as exc:
        raise InputError(f"{what} {path}: cannot read ({exc.strerror or exc})") from exc
    try:
        return parse_configuration(text)
    except InputError as exc:
        raise type(exc)(f"{what} {path}: {exc}") from exc


def run(args: argparse.Namespace) -> int:
    from api.cli.cmd_replay import describe_goal, goal_joints_arg
    from planner import PlanOptions, plan  # OMPL and the search load only to plan

    start = read_configuration(args.start, what="start")
    goal = read_configuration(args.goal, what="goal")
    options = PlanOptions(
        planner=args.planner,
        ompl_planner=args.ompl_planner,
        time_limit_s=args.time_limit,
        seed=args.seed,
        max_expansions=args.max_expansions,
        match=args.match,
        heuristic=args.heuristic,
        weight=args.weight,
        goal_joint_states=goal_joints_arg(args.goal_joints) or (),
    )
    document = plan(start, goal, options)
    text = json.dumps(document.model_dump(mode="json"), indent=1, allow_nan=False) + "\n"
    try:
        Path(args.output).write_text(text, encoding="utf-8")
    except OSError as exc:
        raise InputError(f"plan {args.output}: cannot write ({exc.strerror or exc})") from exc
    stats = document.stats
    end = document.steps[-1].waypoints[-1].t_s if document.steps else 0.0
    print(
        f"plan: {len(document.steps)} step(s), {end:.1f} s of motion, found in "
        f"{stats['time_s']:.2f} s ({stats['nodes_expanded']} expanded); wrote {args.output}\n"
        f"  it reaches {describe_goal(options.match, options.goal_joint_states)}",
        file=sys.stdout,
    )
    return 0
