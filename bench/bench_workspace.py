"""Time to a converged WS of C with A and B free, on one core.

    .venv/bin/python bench/bench_workspace.py [--runs 5]

Runs ``workspace("C")`` (2-deg cells, the default convergence rule: double until a
doubling adds < 0.1 pp) for several seeds, with the refinement (default) and with
uniform samples only (the plain estimator), and compares each result with the
exact value for 2-deg cells: the cells that meet the band phi >= -30 deg,
w/L <= theta <= 180 deg, which tests/test_workspace.py shows is what C reaches
(60 rows x 88 columns = 36.667 %). Prints medians and the ratio.
"""

from __future__ import annotations

import argparse
import math
import statistics

import _common  # noqa: F401  (one core: NUMBA_NUM_THREADS=1 before numba loads)
from _common import timed

from kinematics.workspace import workspace

EXACT = 0.75 * 88 / 180  # 2-deg cells of the band beyond the gap at D


def _series(refine: bool, seeds: range) -> list[tuple[float, float, int, bool]]:
    rows = []
    for seed in seeds:
        seconds, r = timed(lambda s=seed: workspace("C", seed=s, refine=refine))
        rows.append((seconds, r.ws, r.samples, r.converged))
    return rows


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--runs", type=int, default=5, help="seeds per estimator")
    args = parser.parse_args()
    workspace("C", resolution_rad=math.radians(10))  # load the compiled kernels
    print(f"WS of C, A and B free, 2-deg cells, one core; exact {100 * EXACT:.3f} %")
    medians = {}
    for name, refine in (("refined (default)", True), ("uniform only", False)):
        rows = _series(refine, range(args.runs))
        t = statistics.median(r[0] for r in rows)
        worst = max(abs(r[1] - EXACT) for r in rows)
        medians[name] = t
        print(
            f"  {name}: median {t:.2f} s over {args.runs} seeds, "
            f"median {statistics.median(r[2] for r in rows) / 1e6:.1f} M poses checked, "
            f"WS {min(r[1] for r in rows) * 100:.3f}..{max(r[1] for r in rows) * 100:.3f} %, "
            f"worst error {100 * worst:.3f} pp, all converged: {all(r[3] for r in rows)}"
        )
        ok = t <= 10.0 and worst <= 0.005
        print(f"    target <= 10 s and +-0.5 pp: {'met' if ok else 'NOT met'}")
    ratio = medians["uniform only"] / medians["refined (default)"]
    print(f"  time ratio uniform only / refined: {ratio:.1f}x")


if __name__ == "__main__":
    main()
