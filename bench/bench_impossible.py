"""How quickly ``modur plan`` names the invariant that makes a goal impossible.

    .venv/bin/python bench/bench_impossible.py [--runs 5]

Each problem is written to a temporary folder as the configuration files a user would
write, and ``modur plan START GOAL -o plan.json`` is run as a user runs it (a new
process: interpreter start, imports and the check before the search). The figure is
the median wall time over ``--runs`` runs; every run must exit 1, name its invariant
and write no plan. Target: within 2 s.
"""

from __future__ import annotations

import argparse
import copy
import itertools
import json
import statistics
import subprocess
import sys
import tempfile
import time
from pathlib import Path
from typing import Any

ROOT = Path(__file__).resolve().parent.parent
MODUR = [sys.executable, "-m", "api.cli.main"]
CHAIN = json.loads((ROOT / "examples/chains/chain_3.json").read_text())


def _chain(n: int, prefix: str, dock: str) -> tuple[list[dict[str, Any]], list[dict[str, Any]]]:
    """Modules and connections of a chain of ``n`` modules on ``dock``."""
    slg = CHAIN["modules"][0]["slg_deg"]
    ids = [f"{prefix}{k + 1}" for k in range(n)]
    modules = [{"id": m, "slg_deg": list(slg)} for m in ids]
    ends: list[tuple[dict[str, str], dict[str, str]]] = [
        ({"dock": dock}, {"module": ids[0], "connector": "D"})
    ]
    ends += [
        ({"module": p, "connector": "C"}, {"module": c, "connector": "D"})
        for p, c in itertools.pairwise(ids)
    ]
    conns = [{"a": a, "b": b, "deflection_deg": 0, "locked": True} for a, b in ends]
    return modules, conns


def _configuration(name: str, groups: list[tuple[int, float]]) -> dict[str, Any]:
    """Chains of the given sizes on docks at the given x (mm)."""
    doc: dict[str, Any] = {k: copy.deepcopy(CHAIN[k]) for k in ("format", "version")}
    doc.update(name=name, docks=[], modules=[], connections=[])
    for g, (n, x_mm) in enumerate(groups):
        dock = f"dock{g + 1}"
        doc["docks"].append(
            {"id": dock, "position_mm": [x_mm, 0.0, 0.0], "z_axis": [0, 0, 1], "x_axis": [1, 0, 0]}
        )
        modules, conns = _chain(n, "abcdefgh"[g], dock)
        doc["modules"] += modules
        doc["connections"] += conns
    return doc


#: (name, start, goal, the invariant the error must name)
PROBLEMS = [
    (
        "two groups of 3 on docks 1000 mm apart, the goal 2 + 4",
        _configuration("start", [(3, 0.0), (3, 1000.0)]),
        _configuration("goal", [(2, 0.0), (4, 1000.0)]),
        "reach between groups",
    ),
    (
        "a chain of 6 to a chain of 7",
        _configuration("start", [(6, 0.0)]),
        _configuration("goal", [(7, 0.0)]),
        "module count",
    ),
    (
        "a chain of 4 on one dock to two chains of 2 on two",
        _configuration("start", [(4, 0.0)]),
        _configuration("goal", [(2, 0.0), (2, 500.0)]),
        "docks",
    ),
]


def main() -> None:
    parser = argparse.ArgumentParser(description=(__doc__ or "").splitlines()[0])
    parser.add_argument("--runs", type=int, default=5)
    args = parser.parse_args()
    print("| problem | invariant named | exit | median time (s) | slowest (s) |")
    print("|---|---|---|---|---|")
    with tempfile.TemporaryDirectory() as tmp:
        folder = Path(tmp)
        for name, start, goal, invariant in PROBLEMS:
            (folder / "s.json").write_text(json.dumps(start))
            (folder / "g.json").write_text(json.dumps(goal))
            times = []
            for _ in range(args.runs):
                t0 = time.perf_counter()
                out = subprocess.run(
                    [*MODUR, "plan", "s.json", "g.json", "-o", "plan.json"],
                    capture_output=True,
                    text=True,
                    cwd=folder,
                    check=False,
                )
                times.append(time.perf_counter() - t0)
                said = out.stdout + out.stderr
                if out.returncode != 1 or invariant not in said or (folder / "plan.json").exists():
                    sys.exit(
                        f"{name}: exit {out.returncode}, expected 1 naming {invariant!r}:\n{said}"
                    )
            print(
                f"| {name} | {invariant} | 1 | {statistics.median(times):.2f} | {max(times):.2f} |",
                flush=True,
            )


if __name__ == "__main__":
    main()
