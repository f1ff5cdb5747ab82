"""``modur replay PLAN``: replay a plan in the kinematic simulator and report."""

from __future__ import annotations

import argparse
import math
from typing import Any

from api.cli._common import add_limit_flags, limits_from_args, print_json
from api.cli._plans import console, print_report, read_plan
from kinematics.motion import DEFAULT_MOTION, MotionModel
from kinematics.replay import DEFAULT_MAX_STEP_RAD, replay
from kinematics.replay.report import ReplayReport
from topology.errors import InputError
from topology.plan import PlanDocument
from topology.units import deg_to_rad, rad_to_deg

__all__ = [
    "add_replay_flags",
    "describe_goal",
    "goal_joints_arg",
    "register",
    "replay_from_args",
    "run",
]


def register(sub: Any) -> None:
    parser = sub.add_parser(
        "replay",
        help="replay a plan in the kinematic simulator",
        description="Replay PLAN, checking every sample for module constraints, collisions, "
        "closed loops, SLG rates, connector alignment and the goal. Exit 0 when the plan is "
        "valid, 1 when something is violated (the report says what, when and where), 2 when "
        "the plan cannot be read.",
    )
    parser.add_argument("plan", metavar="PLAN", help="plan document (JSON)")
    parser.add_argument("--json", action="store_true", help="print the report as JSON")
    add_replay_flags(parser)
    parser.set_defaults(func=run)


def add_replay_flags(parser: argparse.ArgumentParser) -> None:
    """The simulator's flags (shared with ``modur preview``)."""
    parser.add_argument(
        "--max-step",
        type=float,
        metavar="DEG",
        default=rad_to_deg(DEFAULT_MAX_STEP_RAD),
        help="largest SLG change between two samples (default %(default)g)",
    )
    parser.add_argument(
        "--slg-rate",
        type=float,
        metavar="DEG_S",
        default=rad_to_deg(DEFAULT_MOTION.slg_rate_rad_s),
        help="SLG speed of the motion model (default %(default)g deg/s)",
    )
    parser.add_argument(
        "--exact-names",
        action="store_true",
        default=None,
        help="compare the final state with the goal by module id, not up to renaming "
        "(default: as the plan's goal_match says, else up to renaming)",
    )
    parser.add_argument(
        "--goal-joints",
        metavar="all|none|ID,...",
        default=None,
        help="goal modules whose joint states the plan must reach: all, none (the "
        "topology alone), or a comma-separated list of goal module ids (default: what "
        "the plan's goal_match claims; all when it claims nothing)",
    )
    add_limit_flags(parser)


def describe_goal(match: str, joint_states: tuple[str, ...]) -> str:
    """What a goal claim holds a plan to, in words."""
    held = "every" if joint_states == ("*",) else (", ".join(joint_states) or "no")
    names = "up to renaming" if match == "renaming" else "by module id"
    return f"the topology {names} and {held} goal joint state(s)"


def goal_joints_arg(value: str | None) -> tuple[str, ...] | None:
    """``all`` -> ("*",), ``none`` -> (), ``m1,m2`` -> ids; None stays None."""
    if value is None:
        return None
    if value == "all":
        return ("*",)
    if value == "none":
        return ()
    ids = tuple(x.strip() for x in value.split(",") if x.strip())
    if not ids:
        raise InputError(f"--goal-joints {value!r}: expected all, none or module ids")
    return ids


def replay_from_args(plan: PlanDocument, args: argparse.Namespace) -> ReplayReport:
    """Run the simulator with the flags of :func:`add_replay_flags`."""
    for flag, value in (("--max-step", args.max_step), ("--slg-rate", args.slg_rate)):
        if not (math.isfinite(value) and value > 0):
            raise InputError(f"{flag} {value:g}: must be a positive number")
    motion = MotionModel(slg_rate_rad_s=deg_to_rad(args.slg_rate))
    return replay(
        plan,
        motion=motion,
        limits=limits_from_args(args),
        max_step_rad=deg_to_rad(args.max_step),
        up_to_renaming=None if args.exact_names is None else not args.exact_names,
        goal_joint_states=goal_joints_arg(args.goal_joints),
    )


def run(args: argparse.Namespace) -> int:
    plan = read_plan(args.plan)
    report = replay_from_args(plan, args)
    if args.json:
        print_json(report.to_json())
    else:
        out = console()
        print_report(out, plan, report, title=f"replay of {args.plan}")
        verdict = "[green]valid[/green]" if report.ok else "[red]violated[/red]"
        out.print(f"plan {verdict}: {len(report.steps)} steps, {report.duration_s:.2f} s")
        out.print("goal: " + describe_goal(report.goal_match, report.goal_joint_states))
    return 0 if report.ok else 1
