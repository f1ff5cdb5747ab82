"""Closed-loop figures: runs that a busy host cannot break, encoder faults, control rate.

- ``pause``: the paper's transition plan (``tests/data/paper_transition_plan.json``)
  run by ``modur execute`` in its own process against modules in other processes
  (the Python device, or the firmware image in simavr); the executing process is
  stopped (SIGSTOP) for 0.5 s at a random moment of every motion. Counts the runs
  that did not succeed.
- ``service``: ``modur serve`` (simulated modules, the bridge in its own process)
  executes the paper's plan forth and back while 8 clients POST configurations.
- ``stuck``: an SLG's encoder freezes at a random moment of a tracked move: time and
  blind travel until the module stops it (Python device: engine clock; firmware:
  simulated time of the harness).
- ``spikes``: the rotation plan with 30-deg spikes in 5 % of reads (Python device,
  virtual clock): commands that drove a motor away from its target.
- ``rate``: six firmware modules in simavr at once, each tracking: control passes per
  second of device time (STATE ``loops`` over ``uptime_ms``).

    .venv/bin/python bench/bench_closed_loop.py [--runs 10] [--only pause,stuck,...]
"""

from __future__ import annotations

import argparse
import json
import multiprocessing
import os
import random
import signal
import statistics
import subprocess
import sys
import tempfile
import threading
import time
from collections.abc import Callable, Iterator
from contextlib import contextmanager
from pathlib import Path
from typing import Any

import numpy as np

ROOT = Path(__file__).resolve().parent.parent
sys.path.insert(0, str(ROOT))

from hw_bridge.codes import Fault  # noqa: E402
from hw_bridge.firmware_sim import build_firmware, start_firmware_device  # noqa: E402
from hw_bridge.framing import FrameDecoder  # noqa: E402
from hw_bridge.link import Link  # noqa: E402
from hw_bridge.messages import (  # noqa: E402
    Open,
    ReadState,
    Segment,
    State,
    decode_message,
    encode_message,
)
from hw_bridge.sim.fleet import SimModuleSpec, make_engine  # noqa: E402
from hw_bridge.transport import SerialTransport  # noqa: E402

PLAN = ROOT / "tests" / "data" / "paper_transition_plan.json"
MODUR = [sys.executable, "-m", "api.cli.main"]
ENV = {**os.environ, "PYTHONPATH": str(ROOT)}


def _starts() -> dict[str, list[float]]:
    doc = json.loads(PLAN.read_text())
    return {m["id"]: [float(a) for a in m["slg_deg"]] for m in doc["start"]["modules"]}


# ------------------------------------------------------------------ devices
def _host_python_devices(conn: Any, starts: dict[str, list[float]]) -> None:
    from hw_bridge.sim.fleet import start_sim_server

    specs = [SimModuleSpec(m, np.radians(a)) for m, a in starts.items()]
    server = start_sim_server(specs, seed=random.randrange(1000))
    conn.send({m: server.modules[m].port for m in starts})
    conn.recv()
    server.stop()
    conn.send({"errors": server.errors[:5], "max_gap_s": round(server.max_gap_s, 3)})


@contextmanager
def python_devices(starts: dict[str, list[float]]) -> Iterator[dict[str, str]]:
    """The Python device in a process of its own, one pty per module."""
    ctx = multiprocessing.get_context("spawn")
    ours, theirs = ctx.Pipe()
    proc = ctx.Process(target=_host_python_devices, args=(theirs, starts), daemon=True)
    proc.start()
    try:
        yield ours.recv()
    finally:
        ours.send("stop")
        if ours.poll(10):
            report = ours.recv()
            if report["errors"] or report["max_gap_s"] > 0.5:
                print("simulated devices:", report, file=sys.stderr)
        proc.join(timeout=10)


@contextmanager
def firmware_devices(starts: dict[str, list[float]]) -> Iterator[dict[str, str]]:
    build = build_firmware()
    devices = []
    try:
        for mid, angles in starts.items():
            devices.append(
                start_firmware_device(
                    mid, start_slg_deg=angles, seed=random.randrange(1000), build=build
                )
            )
        yield {d.module_id: d.port for d in devices}
    finally:
        for device in devices:
            device.close()


# -------------------------------------------------------------------- pause
def _pause_each_motion(proc: subprocess.Popen[str], journal: Path, log: list[float]) -> None:
    seen = 0
    while proc.poll() is None:
        lines = journal.read_text().splitlines() if journal.exists() else []
        starts = [line for line in lines if '"step_started"' in line]
        if len(starts) > seen:
            seen = len(starts)
            time.sleep(random.uniform(0.1, 2.0))  # a random moment of the motion
            if proc.poll() is not None:
                return
            os.kill(proc.pid, signal.SIGSTOP)
            time.sleep(0.5)
            os.kill(proc.pid, signal.SIGCONT)
            log.append(time.monotonic())
        time.sleep(0.01)


def _calibrate(ports: dict[str, str], starts: dict[str, list[float]], path: Path) -> None:
    """Calibrate each module where it starts, as a lab does before a run."""
    from hw_bridge.calibration import calibrate, save_calibrations
    from hw_bridge.client import ModuleClient
    from hw_bridge.discovery import open_link

    found = {}
    for mid, port in ports.items():
        client = ModuleClient(open_link(port, expect_id=mid))
        try:
            found[mid] = calibrate(client, np.radians(starts[mid]))
        finally:
            client.link.close()
    save_calibrations(path, found)


def pause_runs(kind: str, runs: int) -> dict[str, Any]:
    devices = python_devices if kind == "python" else firmware_devices
    statuses: list[str] = []
    errors: list[str] = []
    pauses = 0
    for _ in range(runs):
        with tempfile.TemporaryDirectory() as tmp, devices(_starts()) as ports:
            journal = Path(tmp) / "journal.jsonl"
            _calibrate(ports, _starts(), Path(tmp) / "calibration.json")
            cmd = [*MODUR, "execute", str(PLAN), "--json", "--journal", str(journal)]
            cmd += ["--calibration", str(Path(tmp) / "calibration.json")]
            cmd += ["--ports", ",".join(f"{m}={p}" for m, p in ports.items())]
            proc = subprocess.Popen(
                cmd, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True, env=ENV, cwd=ROOT
            )
            log: list[float] = []
            pauser = threading.Thread(target=_pause_each_motion, args=(proc, journal, log))
            pauser.start()
            out, _ = proc.communicate(timeout=300)
            pauser.join()
            pauses += len(log)
            doc = json.loads(out)
            statuses.append(doc["status"])
            if doc["error"]:
                errors.append(doc["error"])
    failed = sum(s != "succeeded" for s in statuses)
    return {"runs": runs, "pauses": pauses, "not_succeeded": failed, "errors": errors[:3]}


# ------------------------------------------------------------------ service
def service_runs(runs: int, clients: int = 8) -> dict[str, Any]:
    """One fresh service per run (the robot then starts where the plan starts)."""
    sys.path.insert(0, str(ROOT / "bench"))
    from bench_service import Client, start_server

    examples = ROOT / "examples" / "paper_transition"
    start = json.loads((examples / "start.json").read_text())
    goal = json.loads((examples / "goal.json").read_text())
    statuses: list[str] = []
    errors: list[Any] = []
    posts = [0]
    for _ in range(runs):
        with tempfile.TemporaryDirectory() as tmp:
            proc, host, port = start_server(Path(tmp) / "bench.sqlite3")
            stop = threading.Event()

            def post_configurations(
                host: str = host, port: int = port, stop: threading.Event = stop
            ) -> None:
                mine = Client(host, port)
                while not stop.is_set():
                    mine.request("POST", "/configurations", start)
                    posts[0] += 1

            load = [threading.Thread(target=post_configurations) for _ in range(clients)]
            try:
                client = Client(host, port)
                plan = client.json("POST", "/plans", {"start": start, "goal": goal})
                while (body := client.json("GET", f"/plans/{plan['id']}"))["status"] in (
                    "queued",
                    "running",
                ):
                    time.sleep(0.2)
                if body["status"] != "succeeded":
                    raise SystemExit(f"planning failed: {body.get('error')}")
                for thread in load:
                    thread.start()
                created = client.json("POST", "/executions", {"plan_id": plan["id"]})
                if "id" not in created:
                    raise SystemExit(f"POST /executions refused: {created}")
                while (body := client.json("GET", f"/executions/{created['id']}"))["status"] in (
                    "queued",
                    "running",
                ):
                    time.sleep(0.2)
                statuses.append(body["status"])
                if body["error"]:
                    errors.append(body["error"].get("detail"))
            finally:
                stop.set()
                for thread in load:
                    if thread.is_alive():
                        thread.join()
                proc.terminate()
                proc.wait(timeout=60)
    failed = sum(s != "succeeded" for s in statuses)
    return {
        "runs": len(statuses),
        "not_succeeded": failed,
        "configuration_posts": posts[0],
        "errors": errors[:3],
    }


# -------------------------------------------------------------------- stuck
def _python_stuck_once(rng: random.Random) -> tuple[float, float]:
    engine = make_engine(SimModuleSpec("m1"), seed=rng.randrange(1000))
    decoder = FrameDecoder()
    t = 0.1
    engine.poll(t)

    def command(seq: int, message: Any) -> Any:
        nonlocal t
        t += 0.001
        frames = decoder.feed(engine.feed(encode_message(seq, message), t))
        return [decode_message(f) for f in frames if f.seq == seq][-1]

    command(1, Open())
    state = command(2, ReadState())
    target = tuple((s.raw + (170 if i == 3 else 0)) % 4096 for i, s in enumerate(state.sensors))
    for k in range(5):
        t0 = state.uptime_ms + 250 * k
        command(3 + k, Segment(k, t0, t0 + 250, 1 << 3, target))
    t += rng.uniform(0.1, 0.8)
    engine.poll(t)
    stuck_at, drive = t, float(engine.mechanics.s[3])  # type: ignore[attr-defined]
    engine.stick_sensor(3)
    while engine.latched == Fault.NONE and t < stuck_at + 2:
        t += 0.001
        engine.poll(t)
    travel = float(np.degrees(engine.mechanics.s[3] - drive))  # type: ignore[attr-defined]
    return 1000 * (t - stuck_at), travel


def _firmware_stuck_once(rng: random.Random) -> tuple[float, float]:
    device = start_firmware_device("m1", seed=rng.randrange(1000), build=build_firmware())
    try:
        link = Link(SerialTransport(device.port), expect_id="m1")
        link.open()
        state = link.request(ReadState())
        assert isinstance(state, State)
        target = tuple((s.raw + (170 if i == 3 else 0)) % 4096 for i, s in enumerate(state.sensors))
        for k in range(6):
            t0 = state.uptime_ms + 50 + 200 * k
            link.request(Segment(k + 1, t0, t0 + 200, 1 << 3, target))
        time.sleep(rng.uniform(0.2, 0.6))
        before = device.state()
        device.knob("stuck 3")
        off = device.wait_for(
            lambda e: e.get("event") == "relays" and e["t_ns"] > before["t_ns"] and e["on"] == 0,
            timeout_s=5,
        )
        after = device.state()
        link.close()
        assert off is not None
        return (off["t_ns"] - before["t_ns"]) / 1e6, after["drive_deg"][3] - before["drive_deg"][3]
    finally:
        device.close()


def stuck_trials(kind: str, trials: int) -> dict[str, Any]:
    rng = random.Random(1)
    once: Callable[[random.Random], tuple[float, float]] = (
        _python_stuck_once if kind == "python" else _firmware_stuck_once
    )
    results = [once(rng) for _ in range(trials)]
    caught, travel = [r[0] for r in results], [r[1] for r in results]
    return {
        "trials": trials,
        "caught_ms_median": round(statistics.median(caught), 1),
        "caught_ms_max": round(max(caught), 1),
        "travel_deg_median": round(statistics.median(travel), 2),
        "travel_deg_max": round(max(travel), 2),
    }


# ------------------------------------------------------------------- spikes
def spike_runs(runs: int) -> dict[str, Any]:
    from hw_bridge.execute import PlanExecutor
    from hw_bridge.plan_input import parse_plan
    from hw_bridge.sim.fleet import virtual_clients
    from hw_bridge.transport import VirtualClock

    sys.path.insert(0, str(ROOT))
    from tests.bridge_plans import rotation_plan

    plan = parse_plan(rotation_plan(("m1", "m2")))
    wrong, rejected, ok = 0, 0, 0
    for seed in range(runs):
        clock = VirtualClock()
        start = plan.start_slg_rad()
        specs = [SimModuleSpec(m, start[m]) for m in plan.module_ids]
        clients, engines = virtual_clients(specs, clock, seed=seed, reference=start)
        for engine in engines.values():
            engine.faults.spike = 0.05
        result = PlanExecutor(plan, clients, clock=clock).run()
        ok += result.status.value == "succeeded"
        wrong += sum(e.wrong_way for e in engines.values())
        rejected += sum(e.tracker.rejected for e in engines.values())
    return {"runs": runs, "succeeded": ok, "wrong_way_commands": wrong, "rejected_reads": rejected}


# --------------------------------------------------------------------- rate
def control_rate(modules: int = 6, seconds: float = 3.0) -> dict[str, Any]:
    build = build_firmware()
    devices = [start_firmware_device(f"r{k}", seed=k, build=build) for k in range(modules)]
    links = []
    try:
        for device in devices:
            link = Link(SerialTransport(device.port), expect_id=device.module_id)
            link.open()
            links.append(link)
        first = [link.request(ReadState()) for link in links]
        wall0 = time.monotonic()
        for link, state in zip(links, first, strict=True):
            assert isinstance(state, State)
            target = tuple((s.raw + 5) % 4096 for s in state.sensors)
            t0 = state.uptime_ms + 20
            for k in range(int(seconds / 0.2) + 2):  # queued in time; 16 slots
                if k < 15:
                    link.request(Segment(k + 1, t0 + 200 * k, t0 + 200 * (k + 1), 0x3F, target))
        time.sleep(min(seconds, 2.5))
        last = [link.request(ReadState()) for link in links]
        wall = time.monotonic() - wall0
        rates, speed = [], []
        for a, b in zip(first, last, strict=True):
            assert isinstance(a, State) and isinstance(b, State)
            dt = (b.uptime_ms - a.uptime_ms) / 1000
            rates.append(((b.loops - a.loops) & 0xFFFF) / dt)
            speed.append(dt / wall)
    finally:
        for link in links:
            link.close()
        for device in devices:
            device.close()
    return {
        "modules": modules,
        "rate_hz_min": round(min(rates), 1),
        "rate_hz_median": round(statistics.median(rates), 1),
        "simulated_per_wall_s": round(statistics.median(speed), 2),
    }


def _cpu() -> str:
    for line in Path("/proc/cpuinfo").read_text().splitlines():
        if line.startswith("model name"):
            return line.split(":", 1)[1].strip()
    return "unknown CPU"


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--runs", type=int, default=10, help="runs per pause figure")
    parser.add_argument("--only", default="pause,service,stuck,spikes,rate")
    args = parser.parse_args()
    only = set(args.only.split(","))
    load = " ".join(f"{x:.2f}" for x in os.getloadavg())
    print(f"machine: {_cpu()}, {os.cpu_count()} cores; load before {load}")
    figures: dict[str, Any] = {}
    if "pause" in only or "pause_python" in only:
        for kind in ("python", "firmware") if "pause" in only else ("python",):
            figures[f"pause_{kind}"] = pause_runs(kind, args.runs)
            print(f"pause_{kind}", json.dumps(figures[f"pause_{kind}"]), flush=True)
    if "service" in only:
        figures["service"] = service_runs(args.runs)
        print("service", json.dumps(figures["service"]), flush=True)
    if "stuck" in only:
        for kind, trials in (("python", 20), ("firmware", 5)):
            figures[f"stuck_{kind}"] = stuck_trials(kind, trials)
            print(f"stuck_{kind}", json.dumps(figures[f"stuck_{kind}"]), flush=True)
    if "spikes" in only:
        figures["spikes"] = spike_runs(5)
        print("spikes", json.dumps(figures["spikes"]), flush=True)
    if "rate" in only:
        figures["rate"] = control_rate()
        print("rate", json.dumps(figures["rate"]), flush=True)
    load = " ".join(f"{x:.2f}" for x in os.getloadavg())
    print(f"load after {load}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
