"""Planning a batch on a Dask cluster against the local process pool.

    .venv/bin/python bench/bench_batch.py [--seeds 8] [--runs 3]

The batch: the five smaller benchmark problems (bench/problems/problems.json) with
``--seeds`` seeds each (40 jobs by default), each planned and replayed (:func:`api.batch.solve`).
Measured on warmed workers (every worker has loaded the planner first), medians of
``--runs`` runs:

- wall time on a Dask cluster (a scheduler and worker processes of one thread each, on
  loopback) with 1 worker and with 2 workers, and their ratio;
- the overhead per job of Dask against the local pool: (Dask wall - local wall) / jobs,
  both with one worker process.
"""

from __future__ import annotations

import argparse
import json
import os
import platform
import statistics
import sys
import time
from concurrent.futures import ProcessPoolExecutor, wait
from multiprocessing import get_context
from pathlib import Path
from typing import Any

import _common  # noqa: F401  (one core for numba, set before it loads)

ROOT = Path(__file__).resolve().parent.parent
sys.path.insert(0, str(ROOT))

from api.batch import Job, load_problems, solve  # noqa: E402
from planner import PlanOptions  # noqa: E402

SMALL = [
    "paper_transition",
    "chain3_sibling",
    "chain4_tree",
    "chain6_two_moves",
    "chain8_two_moves",
]


def _jobs(seeds: int) -> list[Job]:
    os.chdir(ROOT)  # the list names its files relative to the checkout
    problems = [p for p in load_problems(ROOT / "bench/problems/problems.json") if p.name in SMALL]
    return [Job(p, s) for p in problems for s in range(seeds)]


def _args(job: Job) -> tuple[Any, ...]:
    return (job.name, job.problem.start, job.problem.goal, PlanOptions(seed=job.seed))


def _warm() -> str:
    import kinematics.replay  # noqa: F401
    import planner  # noqa: F401

    return str(os.getpid())


def local_wall(jobs: list[Job]) -> float:
    with ProcessPoolExecutor(max_workers=1, mp_context=get_context("spawn")) as pool:
        pool.submit(solve, *_args(jobs[0])).result()  # loads and compiles
        t0 = time.perf_counter()
        futures = [pool.submit(solve, *_args(j)) for j in jobs]
        wait(futures)
        wall = time.perf_counter() - t0
        assert all(f.result()["status"] == "solved" for f in futures)
    return wall


def dask_wall(jobs: list[Job], workers: int) -> float:
    from distributed import Client, LocalCluster

    with (
        LocalCluster(
            n_workers=workers,
            threads_per_worker=1,
            processes=True,
            dashboard_address=None,
            host="127.0.0.1",
        ) as cluster,
        Client(cluster) as client,
    ):
        client.run(_warm)
        client.gather(client.map(solve, *zip(*(_args(j) for j in jobs[:workers]), strict=True)))
        t0 = time.perf_counter()
        futures = [client.submit(solve, *_args(j), pure=False) for j in jobs]
        results = client.gather(futures)
        wall = time.perf_counter() - t0
        assert all(r["status"] == "solved" for r in results)
    return wall


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--seeds", type=int, default=8)
    parser.add_argument("--runs", type=int, default=3)
    args = parser.parse_args()
    jobs = _jobs(args.seeds)
    n = len(jobs)
    local, one, two = [], [], []
    for _ in range(args.runs):
        local.append(local_wall(jobs))
        one.append(dask_wall(jobs, 1))
        two.append(dask_wall(jobs, 2))
    med = {k: statistics.median(v) for k, v in (("local", local), ("one", one), ("two", two))}
    figures = {
        "machine": platform.processor() or platform.machine(),
        "jobs": n,
        "runs": args.runs,
        "load_average": os.getloadavg(),
        "local_1_worker_s": med["local"],
        "dask_1_worker_s": med["one"],
        "dask_2_workers_s": med["two"],
        "speed_up_2_over_1": med["one"] / med["two"],
        "dask_overhead_per_job_ms": 1000 * (med["one"] - med["local"]) / n,
        "all_s": {"local": local, "dask_1": one, "dask_2": two},
    }
    print(json.dumps(figures, indent=1))
    print(
        f"{n} jobs: local pool {med['local']:.1f} s, Dask 1 worker {med['one']:.1f} s, "
        f"2 workers {med['two']:.1f} s (x{figures['speed_up_2_over_1']:.2f}); Dask overhead "
        f"{figures['dask_overhead_per_job_ms']:.0f} ms per job"
    )


if __name__ == "__main__":
    main()
