"""Bridge figures: command round trip over a pty, and the control-loop rate for 6 modules.

The simulated modules run in a separate ``modur hw sim`` process (like real devices,
they do not share the host's interpreter). Prints medians of several runs.

    .venv/bin/python bench/bench_bridge.py
"""

from __future__ import annotations

import contextlib
import itertools
import json
import statistics
import subprocess
import sys
import time

import numpy as np

from hw_bridge.client import ModuleClient
from hw_bridge.control import LoopStats, StopRequested, run_loop
from hw_bridge.discovery import open_link
from hw_bridge.hapid import HapidRun, HapidSettings
from hw_bridge.messages import Ping, ReadState
from hw_bridge.transport import RealClock
from kinematics.module import pose_to_slg

RUNS = 5
ROUND_TRIPS = 400
LOOP_TICKS = 250
POSE_A = np.radians([30.0, 10.0, 240.0, 30.0, 120.0])
POSE_B = np.radians([36.0, 14.0, 236.0, 38.0, 126.0])
ENDLESS = HapidSettings(goal_tol_rad=0.0, time_limit_s=1e9)


def _start_sims(n: int) -> tuple[subprocess.Popen[str], dict[str, str]]:
    ids = ",".join(f"m{i + 1}" for i in range(n))
    start = ",".join(f"{x:.4f}" for x in np.degrees(pose_to_slg(POSE_A)))
    proc = subprocess.Popen(
        [
            sys.executable,
            "-m",
            "api.cli.main",
            "hw",
            "sim",
            "--modules",
            ids,
            "--json",
            "--start-deg",
            start,
        ],
        stdout=subprocess.PIPE,
        stderr=subprocess.DEVNULL,
        text=True,
    )
    assert proc.stdout is not None
    return proc, json.loads(proc.stdout.readline())["ports"]


def bench_round_trip() -> None:
    proc, ports = _start_sims(1)
    try:
        link = open_link(ports["m1"], expect_id="m1", keepalive=False)
        for name, message in (("PING", Ping()), ("READ_STATE", ReadState())):
            medians = []
            for _ in range(RUNS):
                times = []
                for _ in range(ROUND_TRIPS):
                    t0 = time.perf_counter()
                    link.request(message)
                    times.append(time.perf_counter() - t0)
                medians.append(statistics.median(times) * 1000)
            print(
                f"round trip {name:10s} over a pty: median {statistics.median(medians):.3f} ms"
                f" (runs: {', '.join(f'{m:.3f}' for m in medians)}; target <= 5 ms)"
            )
        link.close()
    finally:
        proc.terminate()
        proc.wait()


def bench_control_loop(n: int = 6) -> None:
    proc, ports = _start_sims(n)
    clock = RealClock()
    try:
        clients = {mid: ModuleClient(open_link(port, expect_id=mid)) for mid, port in ports.items()}
        results = [_loop_rate(clients, clock, 0.02, k) for k in range(RUNS)]
        rates = [r for r, _ in results]
        busy = [b * 1000 for _, b in results]
        print(
            f"control loop, {n} modules, 50 Hz tick: median {statistics.median(rates):.1f} Hz"
            f" (runs: {', '.join(f'{r:.1f}' for r in rates)}; target >= 50 Hz)"
        )
        print(
            f"  busy time per tick (6 reads, 6 HAPID decisions, 6 drives): median "
            f"{statistics.median(busy):.2f} ms (runs: {', '.join(f'{b:.2f}' for b in busy)})"
            f" -> up to {1000 / statistics.median(busy):.0f} Hz"
        )
        for client in clients.values():
            client.all_off()
            client.link.close()
    finally:
        proc.terminate()
        proc.wait()


def _loop_rate(
    clients: dict[str, ModuleClient], clock: RealClock, tick_s: float, run_index: int
) -> tuple[float, float]:
    """Ticks per second of HAPID on every module for LOOP_TICKS ticks, and the
    median busy time of a tick (s)."""
    goal = np.asarray(pose_to_slg(POSE_B if run_index % 2 == 0 else POSE_A))
    # goal tolerance 0: the runs never finish; the loop runs LOOP_TICKS ticks
    runs = {
        mid: HapidRun(mid, c.read().slg_rad, goal, settings=ENDLESS) for mid, c in clients.items()
    }
    stats = LoopStats()
    counter = itertools.count(1)

    def enough() -> str | None:
        return "enough" if next(counter) > LOOP_TICKS else None

    with contextlib.suppress(StopRequested):
        run_loop(clients, runs, clock=clock, tick_s=tick_s, stats=stats, should_stop=enough)
    return stats.rate_hz, statistics.median(stats.busy_s)


if __name__ == "__main__":
    bench_round_trip()
    bench_control_loop()
