"""``modur batch PROBLEMS -o OUT``: plan every problem of a folder or a problem list.

One plan file per solved problem under OUT (``NAME.plan.json``), a summary
(``OUT/summary.json`` and a table on stdout: solved, time, length, replay verdict, where it
ran). Local processes by default, a Dask cluster with ``--dask ADDRESS``. Exit 0 when every
problem was solved and every plan replayed valid, 1 otherwise (the table says which), 2
when PROBLEMS cannot be read.
"""

from __future__ import annotations

import argparse
import json
import sys
from pathlib import Path
from typing import Any

from topology.errors import InputError

__all__ = ["register", "run"]


def _seeds(text: str) -> list[int]:
    """``"3"``, ``"0-4"`` or ``"0,2,5"``: the seeds to plan each problem with."""
    try:
        if "-" in text.strip("-"):
            lo, hi = (int(v) for v in text.split("-", 1))
            if hi < lo:
                raise ValueError
            return list(range(lo, hi + 1))
        return [int(v) for v in text.split(",")]
    except ValueError:
        raise argparse.ArgumentTypeError(
            f"--seeds wants N, A-B or N,M,.. (non-negative), got {text!r}"
        ) from None


def register(sub: Any) -> None:
    parser = sub.add_parser(
        "batch",
        help="plan every start/goal pair of a folder or a problem list",
        description=(
            "Plan every problem of PROBLEMS (a folder whose sub-folders hold start.json and "
            "goal.json, or a problem list such as bench/problems/problems.json), replay each "
            "plan, and write the plans and a summary under OUT."
        ),
    )
    parser.add_argument("problems", metavar="PROBLEMS", help="folder or problem list (JSON)")
    parser.add_argument("-o", "--output", metavar="OUT", required=True, help="folder to write")
    parser.add_argument("--dask", metavar="ADDRESS", help="Dask scheduler, e.g. tcp://h:8786")
    parser.add_argument(
        "--workers", type=int, metavar="N", help="local processes (default: one per core)"
    )
    parser.add_argument(
        "--seeds",
        type=_seeds,
        metavar="N|A-B|N,M",
        help="plan each problem with each of these seeds (default: --seed alone)",
    )
    parser.add_argument("--seed", type=int, default=0, metavar="N", help="random seed (default 0)")
    parser.add_argument(
        "--time-limit",
        type=float,
        default=60.0,
        metavar="S",
        help="seconds per problem (default %(default)g)",
    )
    parser.add_argument(
        "--max-expansions", type=int, default=1000, metavar="N", help="per problem (default 1000)"
    )
    parser.add_argument(
        "--match",
        choices=("renaming", "exact"),
        default="renaming",
        help="match each goal up to renaming modules (default) or by module id",
    )
    parser.add_argument("--json", action="store_true", help="print the summary as JSON")
    parser.set_defaults(func=run)


def _row(r: dict[str, Any]) -> list[str]:
    def num(v: Any, fmt: str) -> str:
        return "-" if v is None else format(v, fmt)

    return [
        r["name"],
        r["status"],
        num(r["time_s"], ".2f"),
        num(r["steps"], "d"),
        num(r["motion_s"], ".1f"),
        r["replay"] or "-",
        r["worker"] or "-",
    ]


def _table(results: list[dict[str, Any]]) -> str:
    head = ["problem", "status", "time (s)", "steps", "motion (s)", "replay", "worker"]
    rows = [head, *(_row(r) for r in results)]
    widths = [max(len(row[i]) for row in rows) for i in range(len(head))]
    lines = ["  ".join(c.ljust(w) for c, w in zip(row, widths, strict=True)) for row in rows]
    for r in results:
        if r["error"]:
            lines.append(f"  {r['name']}: {r['error']}")
    return "\n".join(lines)


def run(args: argparse.Namespace) -> int:
    from api.batch import Job, load_problems, run_batch
    from planner import PlanOptions

    problems = load_problems(args.problems)
    options = PlanOptions(
        time_limit_s=args.time_limit,
        seed=args.seed,
        max_expansions=args.max_expansions,
        match=args.match,
    )
    seeds = args.seeds or [-1]  # -1: the options' own seed, the job named after the problem
    jobs = [Job(p, s) for p in problems for s in seeds]
    out = Path(args.output)
    try:
        out.mkdir(parents=True, exist_ok=True)
    except OSError as exc:
        raise InputError(f"{out}: cannot create the output folder ({exc.strerror or exc})") from exc

    def write(result: dict[str, Any]) -> None:
        if result["plan"] is not None:
            text = json.dumps(result["plan"], indent=1, allow_nan=False) + "\n"
            (out / f"{result['name']}.plan.json").write_text(text, encoding="utf-8")

    with _Progress(len(jobs)) as bar:

        def arrived(result: dict[str, Any]) -> None:
            write(result)
            bar.advance(result)

        results = run_batch(
            jobs, options, dask_address=args.dask, workers=args.workers, on_result=arrived
        )
    summary = [{k: v for k, v in r.items() if k != "plan"} for r in results]
    (out / "summary.json").write_text(json.dumps(summary, indent=1) + "\n", encoding="utf-8")
    print(json.dumps(summary, indent=1) if args.json else _table(summary))
    ok = all(r["status"] == "solved" and r["replay"] == "valid" for r in results)
    return 0 if ok else 1


class _Progress:
    """A progress bar on stderr when it is a terminal (stdout stays clean for --json)."""

    def __init__(self, total: int) -> None:
        self._total = total
        self._bar: Any = None

    def __enter__(self) -> _Progress:
        if sys.stderr.isatty():
            from rich.console import Console
            from rich.progress import Progress

            self._bar = Progress(console=Console(stderr=True), transient=True)
            self._bar.start()
            self._task = self._bar.add_task("planning", total=self._total)
        return self

    def advance(self, result: dict[str, Any]) -> None:
        if self._bar is not None:
            self._bar.update(self._task, advance=1, description=f"{result['name']}")

    def __exit__(self, *exc: object) -> None:
        if self._bar is not None:
            self._bar.stop()
