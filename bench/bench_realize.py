"""Speed of realisation: random trees of up to 20 modules and the paper's triangle.

    .venv/bin/python bench/bench_realize.py [--trees 10] [--runs 5]

Targets (docs/benchmarks.md, "Realisation"): a random tree of up to 20 modules realised
in <= 1 s, the paper's loop of three in <= 1 s. Each tree is one topology
(``topology.builder.random_tree_document``, seeds 0 ..); reported per size: how many
were realised, and the median and largest time of those (a failure costs up to the
time limit and is counted apart).
"""

from __future__ import annotations

import argparse
import json
import platform
import statistics
import time

from bench._common import median_time, timed
from planner.realize import RealizeOptions, realize
from topology.builder import chain_document, random_tree_document
from topology.convert import topology_from_document
from topology.errors import GeometryError
from topology.notation import parse_notation

TRIANGLE = (
    "dock_P>M_P.D dock_R=(196.52,0,0)x(-1,0,0) dock_R>M_R.D M_P.A>M_R.A M_P.C>M_C.D M_C.C>M_R.B@180"
)


def _trees(sizes: list[int], count: int, time_limit_s: float) -> dict[str, object]:
    out: dict[str, object] = {}
    options = RealizeOptions(time_limit_s=time_limit_s)
    for n in sizes:
        times, failed = [], 0
        for seed in range(count):
            topology = topology_from_document(random_tree_document(n, seed=seed))
            t0 = time.perf_counter()
            try:
                realize(topology, options=options)
            except GeometryError:
                failed += 1
                continue
            times.append(time.perf_counter() - t0)
        out[str(n)] = {
            "realised": f"{len(times)}/{count}",
            "median_s": round(statistics.median(times), 3) if times else None,
            "max_s": round(max(times), 3) if times else None,
            "failed": failed,
        }
    return out


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__)
    parser.add_argument("--trees", type=int, default=10, help="random trees per size")
    parser.add_argument("--runs", type=int, default=5, help="runs of the triangle")
    parser.add_argument("--time-limit", type=float, default=10.0)
    args = parser.parse_args()
    realize(topology_from_document(chain_document(3)))  # compile the kernels first
    triangle = topology_from_document(parse_notation(TRIANGLE))
    seconds, _ = timed(lambda: realize(triangle))
    result = {
        "machine": platform.processor() or platform.machine(),
        "triangle_median_s": round(median_time(lambda: realize(triangle), args.runs), 3),
        "triangle_first_s": round(seconds, 3),
        "chain_20_s": round(
            timed(lambda: realize(topology_from_document(chain_document(20))))[0], 3
        ),
        "random_trees": _trees([5, 10, 15, 20], args.trees, args.time_limit),
    }
    print(json.dumps(result, indent=1))


if __name__ == "__main__":
    main()
