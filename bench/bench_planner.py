"""Speed of the planner on its benchmark set (bench/problems/problems.json).

    .venv/bin/python bench/bench_planner.py [--runs 3] [--time-limit 120] [--only a,b]

For each problem: several seeds, each a full ``plan()`` (A*, RRTConnect) replayed by
the simulator (``kinematics.replay``, the goal's topology); medians of the time, the
nodes expanded and generated, the plan length, the plan's motion time (robot seconds)
and the IK and OMPL shares of the time.
The first plan of the process (compiled kernels loading from the cache) is timed
apart and not counted. Targets (docs/benchmarks.md, "Planner"): the paper's
transition <= 2 s, 6 modules <= 30 s.
"""

from __future__ import annotations

import argparse
import json
import platform
import statistics
import sys
import time
from pathlib import Path
from typing import Any

import _common  # noqa: F401  (one core for numba, set before it loads)

ROOT = Path(__file__).resolve().parent.parent
sys.path.insert(0, str(ROOT))

import numpy as np  # noqa: E402

from kinematics.replay import replay  # noqa: E402
from planner import PlanOptions, plan  # noqa: E402
from topology.convert import parse_configuration  # noqa: E402
from topology.errors import PlanningError  # noqa: E402


def _load(entry: dict[str, Any]) -> tuple[Any, Any]:
    start = parse_configuration((ROOT / entry["start"]).read_bytes())
    goal = parse_configuration((ROOT / entry["goal"]).read_bytes())
    return start, goal


def run_one(entry: dict[str, Any], seed: int, time_limit_s: float) -> dict[str, Any]:
    start, goal = _load(entry)
    t0 = time.perf_counter()
    try:
        doc = plan(start, goal, PlanOptions(seed=seed, time_limit_s=time_limit_s))
    except PlanningError as exc:
        return {"solved": False, "time_s": time.perf_counter() - t0, "reason": str(exc)}
    stats = doc.stats
    report = replay(doc)  # as the plan claims: the goal topology
    return {
        "solved": True,
        "time_s": stats["time_s"],
        "nodes_expanded": stats["nodes_expanded"],
        "nodes_generated": stats["nodes_generated"],
        "plan_length": stats["plan_length"],
        "ik_share": stats["ik_time_s"] / stats["time_s"],
        "ompl_share": stats["ompl_time_s"] / stats["time_s"],
        "ik_calls": stats["ik_calls"],
        "ompl_calls": stats["ompl_calls"],
        "motion_s": doc.steps[-1].waypoints[-1].t_s if doc.steps else 0.0,
        "replay_ok": report.ok,
    }


def summarize(entry: dict[str, Any], runs: list[dict[str, Any]]) -> dict[str, Any]:
    solved = [r for r in runs if r["solved"]]
    out: dict[str, Any] = {
        "problem": entry["name"],
        "modules": entry["modules"],
        "known": len(entry["known_transitions"]),
        "solved": f"{len(solved)}/{len(runs)}",
        "replay_ok": all(r["replay_ok"] for r in solved) if solved else None,
        "median_time_s": statistics.median(r["time_s"] for r in runs),
    }
    for key in (
        "nodes_expanded",
        "nodes_generated",
        "plan_length",
        "motion_s",
        "ik_share",
        "ompl_share",
    ):
        out[key] = statistics.median(r[key] for r in solved) if solved else None
    return out


def _cell(value: Any) -> str:
    if value is None:
        return "-"
    if isinstance(value, float):
        return f"{value:.2f}"
    return str(value)


def main() -> None:
    parser = argparse.ArgumentParser(description=(__doc__ or "").splitlines()[0])
    parser.add_argument("--runs", type=int, default=3, help="seeds per problem")
    parser.add_argument("--time-limit", type=float, default=120.0, help="seconds per plan")
    parser.add_argument("--only", default="", help="comma-separated problem names")
    parser.add_argument("--json", action="store_true", help="print the runs as JSON too")
    args = parser.parse_args()
    index = json.loads((ROOT / "bench/problems/problems.json").read_text())
    wanted = set(filter(None, args.only.split(",")))
    entries = [e for e in index if not wanted or e["name"] in wanted]
    print(f"python {platform.python_version()}, numpy {np.__version__}, {args.runs} seeds each")
    cold = run_one(index[0], 0, args.time_limit)
    print(f"first plan of the process ({index[0]['name']}): {cold['time_s']:.2f} s")
    header = [
        "problem",
        "modules",
        "known",
        "solved",
        "median_time_s",
        "nodes_expanded",
        "nodes_generated",
        "plan_length",
        "motion_s",
        "ik_share",
        "ompl_share",
        "replay_ok",
    ]
    print("| " + " | ".join(header) + " |")
    print("|" + "---|" * len(header))
    every: dict[str, list[dict[str, Any]]] = {}
    for entry in entries:
        runs = [run_one(entry, seed, args.time_limit) for seed in range(args.runs)]
        every[entry["name"]] = runs
        row = summarize(entry, runs)
        print("| " + " | ".join(_cell(row[h]) for h in header) + " |", flush=True)
    for name, runs in every.items():
        for seed, run in enumerate(runs):
            if not run["solved"]:
                print(f"unsolved: {name} seed {seed} after {run['time_s']:.1f} s: {run['reason']}")
    if args.json:
        print(json.dumps(every, indent=1))


if __name__ == "__main__":
    main()
