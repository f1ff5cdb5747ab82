"""``modur demo``: the offline tour. Plans the paper's transition experiment, replays
the plan in the simulator and writes its preview, printing where the files are."""

from __future__ import annotations

import argparse
import time
from pathlib import Path
from typing import Any

from api.cli._plans import console, print_report
from api.cli.cmd_preview import write_preview
from kinematics.replay import replay
from topology.convert import parse_configuration
from topology.errors import InputError

__all__ = ["EXAMPLES", "register", "run"]

#: The example configurations of the checkout this package runs from.
EXAMPLES = Path(__file__).resolve().parents[2] / "examples" / "paper_transition"


def register(sub: Any) -> None:
    parser = sub.add_parser(
        "demo",
        help="offline tour: plan the paper's transition, replay it, write its preview",
        description="Plan the paper's transition experiment (M_C moves from M_P to M_R), "
        "replay the plan in the kinematic simulator and write the plan and an HTML preview "
        "into DIR. Exit 0 when the planned plan replays valid.",
    )
    parser.add_argument(
        "--out",
        metavar="DIR",
        default="modur-demo",
        help="where to write plan.json and preview.html (default %(default)s)",
    )
    parser.add_argument(
        "--start",
        metavar="FILE",
        default=str(EXAMPLES / "start.json"),
        help="start configuration (default: the paper's transition example)",
    )
    parser.add_argument(
        "--goal",
        metavar="FILE",
        default=str(EXAMPLES / "goal.json"),
        help="goal configuration (default: the paper's transition example)",
    )
    parser.add_argument("--seed", type=int, default=0, help="planner seed (default 0)")
    parser.add_argument(
        "--time-limit",
        type=float,
        default=120.0,
        metavar="S",
        help="planning time limit in seconds (default %(default)g)",
    )
    parser.set_defaults(func=run)


def _read(path: str, what: str) -> Any:
    try:
        text = Path(path).read_text(encoding="utf-8")
    except OSError as exc:
        raise InputError(f"{what} {path}: cannot read it ({exc}); pass --{what} FILE") from exc
    return parse_configuration(text)


def run(args: argparse.Namespace) -> int:
    from planner import ALL_MODULES, PlanOptions, plan

    start, goal = _read(args.start, "start"), _read(args.goal, "goal")
    out = console()
    out.print(f"planning {Path(args.start).name} -> {Path(args.goal).name} (seed {args.seed})")
    began = time.perf_counter()
    document = plan(
        start,
        goal,
        PlanOptions(seed=args.seed, time_limit_s=args.time_limit, goal_joint_states=ALL_MODULES),
    )
    out.print(f"planned {len(document.steps)} steps in {time.perf_counter() - began:.1f} s")
    report = replay(document)
    print_report(out, document, report, title="replay of the planned plan")
    directory = Path(args.out)
    try:
        directory.mkdir(parents=True, exist_ok=True)
        plan_path = directory / "plan.json"
        plan_path.write_text(document.model_dump_json(indent=1) + "\n", encoding="utf-8")
        html = write_preview(
            document, report, directory / "preview.html", title="MODUR demo: the paper's transition"
        )[0]
    except OSError as exc:
        raise InputError(f"--out {directory}: cannot write there ({exc})") from exc
    verdict = "[green]valid[/green]" if report.ok else "[red]violated[/red]"
    out.print(f"replay: {verdict}", soft_wrap=True)
    out.print(f"plan:    {plan_path.resolve()}", soft_wrap=True)
    out.print(f"preview: {html.resolve()}  (open it in a browser; works offline)", soft_wrap=True)
    return 0 if report.ok else 1
