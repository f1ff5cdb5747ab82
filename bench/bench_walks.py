"""The planner on random walks (bench/walks/walks.json), variants side by side.

    .venv/bin/python bench/bench_walks.py [--variants today,counts,matching,matching-w2]
        [--time-limit 60] [--time-limit-large 120] [--only NAME,...] [--json FILE]
        [--plot FILE.png] [--backwards]

Every variant plans in a process of its own (seed 0); the problems go one after
another, each to every variant in turn, so that the variants see the same load on a
shared machine. The first plan of each process (the paper's transition, compiled kernels
loading) is not counted. Every plan is replayed by the simulator (``kinematics.replay``,
the goal topology). ``today`` is the planner of another revision (``--today-rev``,
default ``main``), unpacked from git into a temporary folder and run with its defaults;
the others are this tree's planner with ``PlanOptions`` overrides:

* ``counts``: A* on the counting heuristic, nodes keyed up to renaming (today's search
  with re-locking and the invariants);
* ``matching``: A* on the modules out of place under a start-to-goal matching;
* ``matching-w2``: the same, weighted A* with weight 2.

Problems of 20 modules get ``--time-limit-large``. The table gives, per cell (shape,
n, k), each variant's outcome, time and plan length against the walk's.
``--backwards`` plans every walk undone: from its goal (with its joint states) back to
its start's topology, a problem of as many transitions that the walks were not made from.
"""

from __future__ import annotations

import argparse
import json
import os
import statistics
import subprocess
import sys
import tempfile
import time
from pathlib import Path
from typing import Any

ROOT = Path(__file__).resolve().parent.parent

VARIANTS: dict[str, dict[str, Any]] = {
    "today": {},
    "counts": {"heuristic": "counts"},
    "matching": {"heuristic": "matching"},
    "matching-w2": {"heuristic": "matching", "weight": 2.0},
}


def _worker(root: Path, overrides: dict[str, Any]) -> None:
    """Plan each problem read from stdin (one JSON line each) with the planner under
    ``root``; one JSON line per problem on stdout."""
    os.environ["NUMBA_NUM_THREADS"] = "1"
    sys.path.insert(0, str(root))
    from kinematics.replay import replay
    from planner import PlanOptions, plan
    from topology.convert import parse_configuration
    from topology.errors import PlanningError

    def load(rel: str, base: Path) -> Any:
        return parse_configuration((base / rel).read_bytes())

    warm_start = load("examples/paper_transition/start.json", ROOT)
    warm_goal = load("examples/paper_transition/goal.json", ROOT)
    t0 = time.perf_counter()
    try:  # compiles the kernels when their cache is cold (a fresh checkout: minutes)
        plan(warm_start, warm_goal, PlanOptions(time_limit_s=1800.0))
    except PlanningError as exc:
        print(f"warm-up plan failed: {exc}", file=sys.stderr)
    print(json.dumps({"warm_up_s": time.perf_counter() - t0}), flush=True)
    for line in sys.stdin:
        entry = json.loads(line)
        start, goal = load(entry["start"], ROOT), load(entry["goal"], ROOT)
        options = PlanOptions(seed=0, time_limit_s=entry["time_limit_s"], **overrides)
        t0 = time.perf_counter()
        out: dict[str, Any] = {"name": entry["name"]}
        try:
            doc = plan(start, goal, options)
        except PlanningError as exc:
            out.update(solved=False, time_s=time.perf_counter() - t0, reason=str(exc)[:300])
        else:
            report = replay(doc)
            transitions = sum(s.kind == "transition" for s in doc.steps)
            out.update(
                solved=True,
                time_s=float(doc.stats["time_s"]),
                transitions=transitions,
                expanded=doc.stats["nodes_expanded"],
                ik_calls=doc.stats["ik_calls"],
                replay_ok=report.ok,
                reversed=bool(doc.stats.get("reversed", False)),
                reverse_outcome=str(doc.stats.get("reverse_outcome", "")),
            )
        print(json.dumps(out), flush=True)


def _today(rev: str, into: Path) -> Path:
    """Unpack revision ``rev`` of the project into ``into``."""
    archive = subprocess.run(
        ["git", "-C", str(ROOT), "archive", rev], check=True, capture_output=True
    ).stdout
    subprocess.run(["tar", "-x", "-C", str(into)], input=archive, check=True)
    return into


class _Variant:
    """A worker process planning with one variant, fed one problem at a time."""

    def __init__(self, name: str, root: Path, overrides: dict[str, Any]) -> None:
        self.name = name
        self.proc = subprocess.Popen(
            [sys.executable, __file__, "--worker"],
            stdin=subprocess.PIPE,
            stdout=subprocess.PIPE,
            text=True,
        )
        assert self.proc.stdin is not None
        self.proc.stdin.write(json.dumps({"root": str(root), "overrides": overrides}) + "\n")
        self.proc.stdin.flush()

    def _line(self) -> dict[str, Any] | None:
        assert self.proc.stdout is not None
        for line in self.proc.stdout:
            if line.startswith("{"):
                row: dict[str, Any] = json.loads(line)
                if "warm_up_s" in row:
                    print(f"{self.name}: first plan of the process {row['warm_up_s']:.2f} s")
                    continue
                return row
        return None

    def plan(self, entry: dict[str, Any]) -> dict[str, Any] | None:
        assert self.proc.stdin is not None
        self.proc.stdin.write(json.dumps(entry) + "\n")
        self.proc.stdin.flush()
        return self._line()

    def close(self) -> None:
        assert self.proc.stdin is not None
        self.proc.stdin.close()
        self.proc.wait()


def _cell(row: dict[str, Any] | None, walk: int) -> str:
    if row is None:
        return "-"
    if not row["solved"]:
        return f"no ({row['time_s']:.0f} s)"
    extra = row["transitions"] - walk
    replayed = "" if row["replay_ok"] else ", replay FAILED"
    return f"{row['time_s']:.1f} s, {row['transitions']} ({extra:+d}){replayed}"


def main() -> None:
    parser = argparse.ArgumentParser(description=(__doc__ or "").splitlines()[0])
    parser.add_argument("--worker", action="store_true", help=argparse.SUPPRESS)
    parser.add_argument("--variants", default=",".join(VARIANTS))
    parser.add_argument("--today-rev", default="main", help="revision of 'today'")
    parser.add_argument(
        "--today-root", default="", help="an unpacked checkout to run as 'today' instead"
    )
    parser.add_argument("--time-limit", type=float, default=60.0, help="s per problem")
    parser.add_argument("--time-limit-large", type=float, default=120.0, help="s, n = 20")
    parser.add_argument("--only", default="", help="comma-separated problem names")
    parser.add_argument("--json", default="", help="write every run to this file")
    parser.add_argument("--plot", default="", help="write the figure to this PNG")
    parser.add_argument("--from-json", default="", help="print the tables of a saved run")
    parser.add_argument(
        "--backwards",
        action="store_true",
        help="plan each walk from its goal back to its start (the start's topology as goal)",
    )
    args = parser.parse_args()
    if args.worker:
        job = json.loads(sys.stdin.readline())
        _worker(Path(job["root"]), job["overrides"])
        return
    if args.from_json:
        saved = json.loads(Path(args.from_json).read_text())
        args.json = ""
        _report(saved["entries"], saved["runs"], args)
        return
    index = json.loads((ROOT / "bench/walks/walks.json").read_text())
    wanted = set(filter(None, args.only.split(",")))
    entries = [
        {**e, "time_limit_s": args.time_limit_large if e["modules"] >= 20 else args.time_limit}
        for e in index
        if not wanted or e["name"] in wanted
    ]
    if args.backwards:  # the walk undone: as many transitions, reversed and in reverse order
        entries = [
            {**e, "start": e["goal"], "goal": e["start"], "backwards": True} for e in entries
        ]
    with open("/proc/loadavg") as f:
        print(f"load average before: {f.read().split()[:3]}", flush=True)
    runs: dict[str, dict[str, dict[str, Any]]] = {}
    with tempfile.TemporaryDirectory() as tmp:
        workers = []
        for name in filter(None, args.variants.split(",")):
            root = ROOT
            if name == "today":
                root = (
                    Path(args.today_root) if args.today_root else _today(args.today_rev, Path(tmp))
                )
            workers.append(_Variant(name, root, VARIANTS[name]))
            runs[name] = {}
        # problem by problem, every variant in turn: the variants see the same load
        for e in entries:
            for w in workers:
                row = w.plan(e)
                if row is None:
                    print(f"{w.name}: the worker stopped at {e['name']}", flush=True)
                    continue
                runs[w.name][e["name"]] = row
                print(f"{e['name']} {w.name}: {_cell(row, len(e['walk_moves']))}", flush=True)
            if args.json:  # kept up to date, so that a stopped run keeps what it measured
                Path(args.json).write_text(json.dumps({"entries": entries, "runs": runs}, indent=1))
        for w in workers:
            w.close()
    with open("/proc/loadavg") as f:
        print(f"load average after: {f.read().split()[:3]}", flush=True)
    _report(entries, runs, args)


def _report(
    entries: list[dict[str, Any]],
    runs: dict[str, dict[str, dict[str, Any]]],
    args: argparse.Namespace,
) -> None:
    """The tables (per problem, per cell), the JSON and the figure."""
    names = list(runs)
    print("| problem | n | k | " + " | ".join(names) + " |")
    print("|---|---|---|" + "---|" * len(names))
    for e in entries:
        k = len(e["walk_moves"])
        cells = [_cell(runs[v].get(e["name"]), k) for v in names]
        print(f"| {e['name']} | {e['modules']} | {k} | " + " | ".join(cells) + " |")
    print()
    print("| n | k | " + " | ".join(names) + " |")
    print("|---|---|" + "---|" * len(names))
    for n, k in sorted({(e["modules"], len(e["walk_moves"])) for e in entries}):
        here = [e for e in entries if (e["modules"], len(e["walk_moves"])) == (n, k)]
        cells = []
        for v in names:
            rows = [runs[v][e["name"]] for e in here if e["name"] in runs[v]]
            good = [r for r in rows if r["solved"] and r.get("replay_ok", False)]
            median = statistics.median(r["time_s"] for r in rows) if rows else float("nan")
            cells.append(f"{len(good)}/{len(rows)}, {median:.1f}")
        print(f"| {n} | {k} | " + " | ".join(cells) + " |")
    if args.json:
        Path(args.json).write_text(json.dumps({"entries": entries, "runs": runs}, indent=1))
    if args.plot:
        from bench_walks_plot import plot

        plot(entries, runs, Path(args.plot))


if __name__ == "__main__":
    main()
