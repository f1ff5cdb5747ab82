"""Inverse kinematics: the planner's solver against scipy's trust-region method.

    .venv/bin/python bench/bench_ik.py [--problems chain8_k3_s1,...] [--expansions 8]

For the first expansions of each walk problem's search, every transition the search
prepares (contact, approach and their checks) is prepared twice on the same state:
with the planner's solver (``IkOptions()``: the first start with scipy's method, the
others with the damped iteration) and with ``scipy.optimize.least_squares``
(``method="trf"``) on every start, with the options the planner had with it (6 starts,
giving up after 3). Printed: per problem, the transitions prepared,
how many each solver found and its time, and the ratio of the times. The search goes
on with the planner's own result.
"""

from __future__ import annotations

import argparse
import contextlib
import sys
import time
from collections.abc import Callable
from dataclasses import replace
from pathlib import Path
from typing import Any

import numpy as np

ROOT = Path(__file__).resolve().parent.parent
sys.path.insert(0, str(ROOT))

import planner.ik as ik  # noqa: E402
import planner.reconfigure as reconfigure  # noqa: E402
from planner import PlanOptions, plan  # noqa: E402
from topology.convert import parse_configuration  # noqa: E402
from topology.errors import PlanningError  # noqa: E402

DEFAULT = "tree6_k2_s4,chain8_k3_s1,tree8_k5_s2,tree12_k5_s4,chain12_k5_s1"


def _trf(
    value: Callable[[np.ndarray], np.ndarray],
    jacobian: Callable[[np.ndarray], np.ndarray],
    x0: np.ndarray,
    lo: np.ndarray,
    hi: np.ndarray,
    max_nfev: int,
) -> np.ndarray:
    from scipy.optimize import least_squares

    x: np.ndarray = least_squares(
        value, x0, jac=jacobian, bounds=(lo, hi), method="trf", max_nfev=max_nfev, x_scale=1.0
    ).x
    return x


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--problems", default=DEFAULT)
    parser.add_argument("--expansions", type=int, default=8)
    args = parser.parse_args()
    damped = ik._levenberg_marquardt
    multistart = ik._multistart
    solvers: dict[str, tuple[Any, dict[str, int]]] = {
        "planner": (damped, {}),
        "scipy trf": (_trf, {"starts": 6, "give_up_after": 3, "spread_starts": 5}),
    }
    current = ["planner"]

    def chosen_multistart(*a: Any) -> Any:
        solver, options = solvers[current[0]]
        ik._levenberg_marquardt = solver
        *rest, opts, budget = a
        return multistart(*rest, replace(opts, **options), budget)

    ik._multistart = chosen_multistart  # type: ignore[assignment]
    prepare = reconfigure.prepare_transition
    totals: dict[str, list[float]] = {}

    def both(*a: Any, **k: Any) -> Any:
        out = None
        for name in ("scipy trf", "planner"):
            current[0] = name
            t0 = time.perf_counter()
            found = prepare(*a, **k)
            row = totals.setdefault(name, [0, 0, 0.0])
            row[0] += 1
            row[1] += found is not None
            row[2] += time.perf_counter() - t0
            out = found
        return out

    reconfigure.prepare_transition = both  # type: ignore[assignment]
    with open("/proc/loadavg") as f:
        print(f"load average before: {f.read().split()[:3]}")
    print(
        f"{'problem':16s} {'prepared':>8s} {'planner':>16s} {'scipy trf':>16s} {'time ratio':>10s}"
    )
    warm = ROOT / "examples/paper_transition"
    with contextlib.suppress(PlanningError):  # compiles the kernels
        plan(
            parse_configuration((warm / "start.json").read_bytes()),
            parse_configuration((warm / "goal.json").read_bytes()),
        )
    totals.clear()
    grand: dict[str, list[float]] = {}
    for name in args.problems.split(","):
        base = ROOT / "bench/walks" / name
        start = parse_configuration((base / "start.json").read_bytes())
        goal = parse_configuration((base / "goal.json").read_bytes())
        totals.clear()
        with contextlib.suppress(PlanningError):
            plan(start, goal, PlanOptions(seed=0, time_limit_s=600, max_expansions=args.expansions))
        d, s = totals["planner"], totals["scipy trf"]
        for key, row in totals.items():
            g = grand.setdefault(key, [0, 0, 0.0])
            for i in range(3):
                g[i] += row[i]
        print(
            f"{name:16s} {int(d[0]):8d} {int(d[1]):5d} in {d[2]:5.1f} s {int(s[1]):5d} in"
            f" {s[2]:5.1f} s {s[2] / max(d[2], 1e-9):9.2f}x"
        )
    d, s = grand["planner"], grand["scipy trf"]
    print(
        f"{'all':16s} {int(d[0]):8d} {int(d[1]):5d} in {d[2]:5.1f} s {int(s[1]):5d} in"
        f" {s[2]:5.1f} s {s[2] / max(d[2], 1e-9):9.2f}x"
    )
    with open("/proc/loadavg") as f:
        print(f"load average after: {f.read().split()[:3]}")


if __name__ == "__main__":
    main()
