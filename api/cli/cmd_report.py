"""``modur report EXECUTION_OR_RECORDING -o DIR``: tracking plots and a summary table."""

from __future__ import annotations

import argparse
from pathlib import Path
from typing import Any

__all__ = ["register", "run"]


def register(sub: Any) -> None:
    p = sub.add_parser(
        "report",
        help="plots and a summary of how an execution tracked its plan",
        description="Read an execution's recording (.mcap) or journal (JSON: a list of "
        "entries, JSON lines from 'modur execute --journal', or an execution from the "
        "service) and write into DIR one PNG per module (each SLG's planned, commanded "
        "and measured angle against time, and the tracking error) and summary.md / "
        "summary.json (RMSE and peak error per SLG, time in each phase).",
    )
    p.add_argument("source", type=Path, metavar="EXECUTION_OR_RECORDING")
    p.add_argument("-o", "--output", type=Path, required=True, metavar="DIR")
    p.add_argument("--plan", metavar="PLAN", help="the plan, for the planned angles of a journal")
    p.add_argument("--json", action="store_true", help="print the summary as JSON")
    p.set_defaults(func=run)


def run(args: argparse.Namespace) -> int:
    from api.cli._plans import read_plan
    from api.recording.report import load_run, write_report

    plan = read_plan(args.plan) if args.plan else None
    summary = write_report(load_run(args.source, plan), args.output)
    if args.json:
        from api.cli._common import print_json

        print_json(summary)
        return 0
    print(f"report of {args.source} ({summary['kind']}, {summary['status'] or 'no status'}):")
    for mid, row in summary["modules"].items():
        worst = max(
            (c["peak_deg"] for c in row.values() if c["peak_deg"] is not None), default=None
        )
        print(f"  {mid}: peak tracking error {'-' if worst is None else f'{worst:.3f}'} deg")
    print(f"written: {args.output / 'summary.md'} and {len(summary['figures'])} PNG(s)")
    return 0
