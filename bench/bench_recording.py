"""Recording figures: what recording an execution costs, and how big the file grows.

The paper's transition plan (``tests/data/paper_transition_plan.json``) executed on
simulated modules (the Python device on pseudo-terminals, real time, as
``modur execute`` runs it), alternately without and with a recorder
(:class:`api.recording.ExecutionRecorder`). Per run: the execution's duration (the
journal's ``finished``), the host's poll period (median and 99th percentile of the
intervals between polls during the motion: what a slow recorder would stretch), the
CPU time of the recorder's thread, the time ``close`` waits for the queue, and the
file's size per second of execution.

    .venv/bin/python bench/bench_recording.py [--runs 3]
"""

from __future__ import annotations

import argparse
import statistics
import sys
import tempfile
import time
from pathlib import Path
from typing import Any

import numpy as np

ROOT = Path(__file__).resolve().parent.parent
sys.path.insert(0, str(ROOT))

from api.cli.cmd_execute import _sim_clients  # noqa: E402
from api.recording import ExecutionRecorder  # noqa: E402
from hw_bridge.execute import PlanExecutor  # noqa: E402
from hw_bridge.plan_input import load_plan  # noqa: E402
from hw_bridge.samples import ExecutionSample, StateSample  # noqa: E402

PLAN = ROOT / "tests" / "data" / "paper_transition_plan.json"


def _run(record: Path | None) -> dict[str, Any] | None:
    """One execution's figures; None when it did not succeed (a dead-man on a machine
    too busy to feed it: counted, not measured)."""
    plan = load_plan(PLAN)
    polls: list[float] = []
    with _sim_clients(plan) as clients:
        recorder = ExecutionRecorder(plan, record) if record is not None else None

        def on_sample(sample: ExecutionSample) -> None:
            if isinstance(sample, StateSample):
                polls.append(sample.t_s)
            if recorder is not None:
                recorder.on_sample(sample)

        executor = PlanExecutor(
            plan,
            clients,
            on_event=None if recorder is None else recorder.on_event,
            on_sample=on_sample,
        )
        result = executor.run()
        t = time.perf_counter()
        path = recorder.close() if recorder is not None else None
        closing = time.perf_counter() - t
    if result.status.value != "succeeded":
        print(f"  run {result.status.value}: {result.error}", flush=True)
        return None
    duration = result.journal[-1].t_s
    gaps = np.diff(polls)
    out = {
        "duration_s": duration,
        "poll_median_ms": float(np.median(gaps)) * 1e3,
        "poll_p99_ms": float(np.percentile(gaps, 99)) * 1e3,
    }
    if recorder is not None and path is not None:
        size = path.stat().st_size
        out.update(
            cpu_s=recorder.cpu_s,
            cpu_share=recorder.cpu_s / duration,
            close_s=closing,
            size_kb=size / 1024,
            kb_per_s=size / 1024 / duration,
        )
    return out


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__)
    parser.add_argument("--runs", type=int, default=3)
    args = parser.parse_args()
    rows: dict[str, list[dict[str, Any]]] = {"without": [], "with": []}
    failed = {"without": 0, "with": 0}
    with tempfile.TemporaryDirectory() as tmp:
        for k in range(args.runs):
            for name, path in (("without", None), ("with", Path(tmp) / f"run{k}.mcap")):
                row = _run(path)
                if row is None:
                    failed[name] += 1
                else:
                    rows[name].append(row)
                print(f"run {k + 1} {name} recording: {row}", flush=True)
    for name, runs in rows.items():
        print(f"{name} recording: {failed[name]} of {args.runs} runs did not succeed")
        if not runs:
            continue
        keys = runs[0].keys()
        medians = {key: round(statistics.median(r[key] for r in runs), 4) for key in keys}
        print(f"{name} recording, medians of {len(runs)}: {medians}")


if __name__ == "__main__":
    main()
