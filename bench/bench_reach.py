"""Speed and success of reach (inverse kinematics + OMPL path) for a chain of 4.

    .venv/bin/python bench/bench_reach.py [--targets 100] [--seed 0] [--chain 4] [--x-axis]

Targets (docs/benchmarks.md, "Reach"): the end connector m4.C of
``examples/chains/chain_4.json`` moved to 100 random reachable targets in <= 1 s median,
>= 99 % solved. A target is reachable by construction: the face of m4.C at a random
valid joint state of the four modules (:func:`planner.reach_sampling.reachable_targets`,
recorded seed), position and axis (``--x-axis``: the x axis too). Each target is one
``reach`` call from the example's start, seeded with its index. Printed: solved, the
median / 90th percentile / largest time of the solved ones, the IK and OMPL shares,
each failure's message, and the load average before and after (the machine is shared).
"""

from __future__ import annotations

import argparse
import json
import os
import platform
import statistics
import time
from pathlib import Path

import numpy as np

from bench._common import timed
from planner.reach import ReachOptions, ReachProblem, reach
from planner.reach_sampling import reachable_targets
from planner.reach_target import ReachTarget
from topology.convert import configuration_from_document
from topology.document import parse_document
from topology.errors import PlanningError
from topology.plan import PlanDocument

ROOT = Path(__file__).resolve().parent.parent


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__)
    parser.add_argument("--targets", type=int, default=100)
    parser.add_argument("--seed", type=int, default=0, help="seed of the targets")
    parser.add_argument("--chain", type=int, default=4, help="examples/chains/chain_N.json")
    parser.add_argument("--x-axis", action="store_true", help="targets with their x axis")
    args = parser.parse_args()
    path = ROOT / "examples" / "chains" / f"chain_{args.chain}.json"
    start = configuration_from_document(parse_document(path.read_bytes()))
    end = f"m{args.chain}"
    problem = ReachProblem.of(start, end, "C")
    targets = reachable_targets(
        problem.space(),
        problem.end,
        args.targets,
        np.random.default_rng(args.seed),
        with_x_axis=args.x_axis,
    )
    reach(start, end, "C", targets[:1])  # warm-up: compiled kernels, OMPL loaded
    load_before = os.getloadavg()
    times, ik, ompl, failures = [], [], [], []
    for i, target in enumerate(targets):

        def one(t: ReachTarget = target, k: int = i) -> PlanDocument:
            return reach(start, end, "C", [t], ReachOptions(seed=k))

        try:
            dt, doc = timed(one)
        except PlanningError as exc:
            failures.append({"target": i, "error": str(exc)})
            continue
        times.append(dt)
        ik.append(doc.stats["ik_time_s"])
        ompl.append(doc.stats["ompl_time_s"])
    load_after = os.getloadavg()
    ordered = sorted(times)
    out = {
        "chain": args.chain,
        "targets": len(targets),
        "seed": args.seed,
        "x_axis": args.x_axis,
        "solved": len(times),
        "success_percent": round(100.0 * len(times) / len(targets), 2),
        "median_s": round(statistics.median(times), 3) if times else None,
        "p90_s": round(ordered[int(0.9 * (len(ordered) - 1))], 3) if times else None,
        "max_s": round(max(times), 3) if times else None,
        "median_ik_s": round(statistics.median(ik), 3) if ik else None,
        "median_ompl_s": round(statistics.median(ompl), 3) if ompl else None,
        "failures": failures,
        "load_average_before": [round(x, 2) for x in load_before],
        "load_average_after": [round(x, 2) for x in load_after],
        "machine": platform.processor() or platform.machine(),
        "date": time.strftime("%Y-%m-%d", time.gmtime()),
    }
    print(json.dumps(out, indent=1))


if __name__ == "__main__":
    main()
