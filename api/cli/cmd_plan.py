"""``modur plan START GOAL -o PLAN``: plan a reconfiguration and write the plan document.

GOAL may be a topology alone (no joint states, or the notation): it is then reached
by its topology (see :mod:`planner.goals`).

Exit 0 with the plan written; 1 with the reason when the start or the goal is invalid
or no plan exists within the limits; 2 when an input cannot be read or parsed.
"""

from __future__ import annotations

import argparse
import sys
from typing import Any

from api.cli._plans import write_plan
from api.cli.configfile import read_document
from api.cli.progress import StatusLine, plan_status
from topology.configuration import Configuration
from topology.convert import configuration_from_document
from topology.document import ConfigurationDocument
from topology.errors import ConfigurationError, InputError
from topology.plan import GoalMatch

__all__ = ["read_configuration", "read_goal", "register", "run"]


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
    # Every default is planner.PlanOptions' (resolved when planning, so that building
    # the command line does not load the planner): the library, this command and the
    # service's POST /plans share one set.
    parser.add_argument(
        "--planner",
        choices=("astar", "bfs"),
        help="search: A* (default) or breadth-first",
    )
    parser.add_argument(
        "--ompl-planner",
        metavar="NAME",
        help="OMPL planner of every motion, e.g. RRTConnect (default), RRT, KPIECE1, BITstar",
    )
    parser.add_argument("--time-limit", type=float, metavar="S", help="seconds (default 60)")
    parser.add_argument("--seed", type=int, metavar="N", help="random seed (default 0)")
    parser.add_argument(
        "--max-expansions",
        type=int,
        metavar="N",
        help="search nodes to expand at most (default 1000)",
    )
    parser.add_argument(
        "--heuristic",
        choices=("matching", "counts"),
        help="A*'s heuristic: modules out of place under a start-to-goal matching "
        "(default) or the connections the topology lacks",
    )
    parser.add_argument(
        "--weight",
        type=float,
        metavar="W",
        help="weighted A*: plans at most W times the fewest transitions found feasible; "
        "1 for the fewest (default 2)",
    )
    parser.add_argument(
        "--no-shorten",
        dest="shorten",
        action="store_false",
        default=None,
        help="return the first plan found, without looking for a shorter one in which a "
        "module moved more than once moves fewer times (by default up to as long as the search "
        "took, within the time limit)",
    )
    parser.add_argument(
        "--no-reverse",
        dest="reverse",
        action="store_false",
        default=None,
        help="do not also plan from the goal back to the start when the plan found may not "
        "be the shortest (by default a plan back that has fewer transitions is turned round "
        "and kept when it replays without a violation)",
    )
    parser.add_argument(
        "--match",
        choices=("renaming", "exact"),
        help="match the goal up to renaming modules (default) or by module id",
    )
    parser.add_argument(
        "--goal-joints",
        metavar="none|all|ID,...",
        help="goal modules whose joint states (from GOAL) the plan must also reach: none "
        "(default: the topology alone), all, or a comma-separated list of goal module ids",
    )
    parser.set_defaults(func=run)


def read_configuration(path: str, *, what: str) -> Configuration:
    """Read and parse a configuration file (JSON or the notation).

    Raises:
        InputError: the file cannot be read, or is not a configuration document.
        StructureError: it is one, with structural problems.
        ConfigurationError: it has no joint states (topology only).
    """
    try:
        return configuration_from_document(read_document(path))
    except InputError as exc:
        raise type(exc)(f"{what} {exc}") from exc
    except ConfigurationError as exc:
        raise type(exc)(f"{what} {path}: {exc}", exc.problems) from exc


def read_goal(path: str) -> ConfigurationDocument:
    """Read a goal file: a configuration, or a topology alone (JSON or the notation).

    Raises:
        InputError: the file cannot be read or parsed.
        StructureError: structural problems, every one with its place.
    """
    try:
        return read_document(path)
    except InputError as exc:
        raise type(exc)(f"goal {exc}") from exc
    except ConfigurationError as exc:
        raise type(exc)(f"goal {exc}", exc.problems) from exc


def run(args: argparse.Namespace) -> int:
    from api.cli.cmd_replay import describe_goal, goal_joints_arg
    from planner import PlanOptions, plan_to_goal  # OMPL and the search load only to plan

    start = read_configuration(args.start, what="start")
    goal = read_goal(args.goal)
    given = {
        "planner": args.planner,
        "ompl_planner": args.ompl_planner,
        "time_limit_s": args.time_limit,
        "seed": args.seed,
        "max_expansions": args.max_expansions,
        "match": args.match,
        "heuristic": args.heuristic,
        "weight": args.weight,
        "shorten": args.shorten,
        "reverse": args.reverse,
        "goal_joint_states": goal_joints_arg(args.goal_joints),
    }
    options = PlanOptions(**{name: value for name, value in given.items() if value is not None})
    with StatusLine("planning") as status:  # on stderr, only on a terminal
        document = plan_to_goal(
            start, goal, options, progress=lambda report: status.update(plan_status(report))
        )
    write_plan(args.output, document)
    stats = document.stats
    claim = document.goal_match or GoalMatch(
        match=options.match, joint_states=list(options.goal_joint_states)
    )
    end = document.steps[-1].waypoints[-1].t_s if document.steps else 0.0
    print(
        f"plan: {len(document.steps)} step(s), {end:.1f} s of motion, found in "
        f"{stats['time_s']:.2f} s ({stats['nodes_expanded']} expanded"
        + (
            f"; {stats['shortened_by']} transition(s) fewer than first found"
            if stats.get("shortened_by")
            else ""
        )
        + f"); wrote {args.output}\n"
        f"  it reaches {describe_goal(claim.match, tuple(claim.joint_states))}"
        + (" (the goal was given as a topology)" if stats.get("goal") == "topology" else "")
        + _against_bound(stats),
        file=sys.stdout,
    )
    return 0


def _against_bound(stats: dict[str, Any]) -> str:
    """A line saying how far the plan may be from the fewest transitions, when it may."""
    have, least = stats.get("transitions"), stats.get("transitions_lower_bound")
    if not isinstance(have, int) or not isinstance(least, int) or have <= least:
        return ""
    return (
        f"\n  {have} transition(s); every plan needs at least {least} "
        f"(the fewest may lie between; --weight 1 searches for it)"
    )
