"""Closed-loop figures: runs that a busy host cannot break, encoder faults, control rate.

- ``pause``: the paper's transition plan (``tests/data/paper_transition_plan.json``)
  run by ``modur execute`` in its own process against modules in other processes
  (the Python device, or the firmware image in simavr); the executing process is
  stopped (SIGSTOP) for 0.5 s at a random moment of every motion. Counts the runs
  that did not succeed.
- ``service``: ``modur serve`` (the bridge in its own process) executes the paper's
  plan while 8 clients POST configurations, on its own simulated modules
  (``service_python``) or on the firmware image in simavr (``service_firmware``).
- ``stuck``: an SLG's encoder freezes at a random moment of a tracked move: time and
  blind travel until the module stops it (Python device: engine clock; firmware:
  simulated time of the harness).
- ``spikes``: the rotation plan with 30-deg spikes in 5 % of reads (Python device,
  virtual clock): commands that drove a motor away from its target.
- ``rate``: six firmware modules in simavr at once, each tracking all six SLGs for 10 s
  (segments streamed about 1 s ahead): control passes per second of device time, the
  slope of STATE ``loops`` against ``uptime_ms`` over readings every 0.1 s.

    .venv/bin/python bench/bench_closed_loop.py [--runs 10] [--only pause,stuck,...]

``--only`` takes pause, pause_python, pause_firmware, service, service_python,
service_firmware, stuck, spikes, rate.
"""

from __future__ import annotations

import argparse
import asyncio
import contextlib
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
from hw_bridge.firmware_sim import (  # noqa: E402
    FirmwareDevice,
    build_firmware,
    start_firmware_device,
)
from hw_bridge.framing import FrameDecoder  # noqa: E402
from hw_bridge.link import Link  # noqa: E402
from hw_bridge.messages import (  # noqa: E402
    Nack,
    Open,
    ReadState,
    Segment,
    State,
    decode_message,
    encode_message,
)
from hw_bridge.sim.fleet import SimModuleSpec, make_engine  # noqa: E402
from hw_bridge.transport import SerialTransport  # noqa: E402
from topology.errors import LinkError  # noqa: E402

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
def python_devices(
    starts: dict[str, list[float]], stats: dict[str, Any]
) -> Iterator[dict[str, str]]:
    """The Python device in a process of its own, one pty per module; ``stats`` gets
    the longest gap between two polls of its server (``device_gap_s``)."""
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
            stats["device_gap_s"] = report["max_gap_s"]
            if report["errors"]:
                print("simulated devices:", report, file=sys.stderr)
        proc.join(timeout=10)


_BOOT_DELAY_S = 0.1  # start_firmware_device's default: the chip stands still this long per open


def _watch_clocks(
    devices: list[FirmwareDevice], stop: threading.Event, stats: dict[str, Any]
) -> None:
    """How a harness starved of CPU time failed its chip, asked every 0.2 s with a
    ``state`` knob: ``device_unanswered_s``, the longest wait for the answer (it looks
    at its input every 0.1 ms of simulated time: the chip answered nothing meanwhile);
    ``device_lag_s``, the most the simulated clock fell behind the wall clock (beyond
    the boot delay of each reset; it catches up unpaced at most 0.1 s of it);
    ``device_starved_s``, the simulated time a harness did not catch up (its clock
    stood still for it), the most of any harness."""
    first: dict[str, tuple[float, float, int]] = {}
    unanswered = lag = starved = 0.0
    while not stop.wait(0.2):
        for device in devices:
            asked = time.monotonic()
            try:
                event = device.state(timeout_s=5.0)
            except LinkError:
                continue
            now = time.monotonic()
            unanswered = max(unanswered, now - asked)
            starved = max(starved, event.get("starved_ns", 0) / 1e9)
            resets = sum(e.get("event") == "reset" for e in list(device.events))
            wall0, sim0, resets0 = first.setdefault(
                device.module_id, (now, event["t_ns"] / 1e9, resets)
            )
            behind = (now - wall0) - (event["t_ns"] / 1e9 - sim0)
            lag = max(lag, behind - _BOOT_DELAY_S * (resets - resets0))
    stats["device_unanswered_s"] = round(unanswered, 3)
    stats["device_lag_s"] = round(lag, 3)
    stats["device_starved_s"] = round(starved, 3)


@contextmanager
def firmware_devices(
    starts: dict[str, list[float]], stats: dict[str, Any]
) -> Iterator[dict[str, str]]:
    """One simavr harness per module, the image built once; ``stats`` gets how far
    their harnesses were starved (:func:`_watch_clocks`)."""
    build = build_firmware()
    devices: list[FirmwareDevice] = []
    stop = threading.Event()
    watcher = threading.Thread(target=_watch_clocks, args=(devices, stop, stats))
    try:
        for mid, angles in starts.items():
            devices.append(
                start_firmware_device(
                    mid, start_slg_deg=angles, seed=random.randrange(1000), build=build
                )
            )
        watcher.start()
        yield {d.module_id: d.port for d in devices}
    finally:
        stop.set()
        if watcher.is_alive():
            watcher.join()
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


def _one_pause_run(kind: str, stats: dict[str, Any]) -> tuple[dict[str, Any], int]:
    devices = python_devices if kind == "python" else firmware_devices
    with tempfile.TemporaryDirectory() as tmp, devices(_starts(), stats) as ports:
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
        doc: dict[str, Any] = json.loads(out)
        if doc["status"] != "succeeded":
            doc["journal_tail"] = journal.read_text().splitlines()[-3:]
        return doc, len(log)


def pause_runs(kind: str, runs: int) -> dict[str, Any]:
    """``runs`` runs of the paper's plan, each motion paused once. A run whose set-up
    (calibration) failed is not a run of the executor: counted apart, with its error."""
    statuses: list[str] = []
    errors: list[Any] = []
    setup_failed: list[str] = []
    lags: list[float] = []
    pauses = 0
    while len(statuses) < runs:
        stats: dict[str, Any] = {}
        try:
            doc, paused = _one_pause_run(kind, stats)
        except LinkError as exc:  # calibrating before the run: the rig, not the run
            setup_failed.append(f"{exc} (device lag {stats})")
            print(f"  {kind} set-up failed: {exc} {stats}", file=sys.stderr, flush=True)
            if len(setup_failed) > runs // 5:
                break
            continue
        pauses += paused
        statuses.append(doc["status"])
        lag = stats.get("device_lag_s", stats.get("device_gap_s", 0.0))
        lags.append(lag)
        line = f"  {kind} run {len(statuses)}: {doc['status']}, {stats}"
        if doc["error"]:
            errors.append({"error": doc["error"], **stats, "journal": doc["journal_tail"]})
            line += f": {json.dumps(errors[-1])}"
        print(line, file=sys.stderr, flush=True)
    return {
        "runs": len(statuses),
        "pauses": pauses,
        "not_succeeded": sum(s != "succeeded" for s in statuses),
        "device_lag_s_max": max(lags, default=0.0),
        "device_lag_s_median": statistics.median(lags) if lags else 0.0,
        "setup_failed": len(setup_failed),
        "errors": errors[:5],
        "setup_errors": setup_failed[:3],
    }


# ------------------------------------------------------------------ service
async def _service_run(port: int, clients: int) -> tuple[str, Any, int, int]:
    """Plan the paper's transition, then execute it while ``clients`` connections POST
    the start configuration back to back: status, error, configurations stored, and
    POSTs refused."""
    sys.path.insert(0, str(ROOT / "bench"))
    from bench_service import EXAMPLES, Connection

    start = json.loads((EXAMPLES / "start.json").read_text())
    goal = json.loads((EXAMPLES / "goal.json").read_text())
    main = Connection(port)
    plan = await main.json("POST", "/plans", {"start": start, "goal": goal})
    while plan["status"] in ("queued", "running"):
        await asyncio.sleep(0.2)
        plan = await main.json("GET", f"/plans/{plan['id']}")
    if plan["status"] != "succeeded":
        raise SystemExit(f"planning failed: {plan.get('error')}")
    stop = asyncio.Event()
    counts = {"stored": 0, "refused": 0}

    async def post_configurations() -> None:
        mine = Connection(port)
        while not stop.is_set():
            status, _, _ = await mine.request("POST", "/configurations", start)
            counts["stored" if status == 201 else "refused"] += 1
        mine.close()

    load = [asyncio.create_task(post_configurations()) for _ in range(clients)]
    try:
        execution = await main.json("POST", "/executions", {"plan_id": plan["id"]})
        if "id" not in execution:
            raise SystemExit(f"POST /executions refused: {execution}")
        last, gap = time.monotonic(), 0.0
        while execution["status"] in ("queued", "running"):
            await asyncio.sleep(0.2)
            execution = await main.json("GET", f"/executions/{execution['id']}")
            gap, last = max(gap, time.monotonic() - last), time.monotonic()
    finally:
        stop.set()
        await asyncio.gather(*load)
        main.close()
    error = execution.get("error")
    if error:  # what the journal said last, and how starved this process was meanwhile
        error = {
            "detail": error.get("detail"),
            "journal": execution["journal"][-3:],
            "longest_poll_s": round(gap, 2),
        }
    return execution["status"], error, counts["stored"], counts["refused"]


def service_runs(kind: str, runs: int, clients: int = 8) -> dict[str, Any]:
    """One fresh service per run (the robot then starts where the plan starts): its own
    simulated modules (``python``), or the firmware image in simavr on the ports it is
    given (``firmware``, with their calibration file)."""
    sys.path.insert(0, str(ROOT / "bench"))
    from bench_service import MODUR as SERVE
    from bench_service import start

    statuses: list[str] = []
    errors: list[Any] = []
    stored = refused = 0
    starts = json.loads((ROOT / "examples" / "paper_transition" / "start.json").read_text())
    angles = {m["id"]: [float(a) for a in m["slg_deg"]] for m in starts["modules"]}
    for _ in range(runs):
        with tempfile.TemporaryDirectory() as tmp, contextlib.ExitStack() as stack:
            cmd = [str(SERVE), "serve", "--port", "0", "--db", f"{tmp}/b.sqlite3"]
            stats: dict[str, Any] = {}
            if kind == "firmware":  # calibrated where they start, as a lab does
                ports = stack.enter_context(firmware_devices(angles, stats))
                _calibrate(ports, angles, Path(tmp) / "calibration.json")
                cmd += ["--ports", ",".join(f"{m}={p}" for m, p in ports.items())]
                cmd += ["--calibration", str(Path(tmp) / "calibration.json")]
            proc, port = start(cmd)
            try:
                status, error, n, bad = asyncio.run(_service_run(port, clients))
            finally:
                proc.terminate()
                proc.wait(timeout=60)
        statuses.append(status)
        stored, refused = stored + n, refused + bad
        line = f"  service ({kind}) run {len(statuses)}: {status}, {n} stored {stats}"
        if error:
            errors.append({**error, **stats})
            line += f": {json.dumps(errors[-1])}"
        print(line, file=sys.stderr, flush=True)
    return {
        "runs": len(statuses),
        "not_succeeded": sum(s != "succeeded" for s in statuses),
        "configurations_stored": stored,
        "configuration_posts_refused": refused,
        "errors": errors[:5],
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
_SEGMENT_MS = 200


def _stream(link: Link, state: State, seconds: float) -> tuple[list[tuple[int, int]], int]:
    """Keep ``link``'s module tracking all six SLGs for ``seconds`` (segments streamed
    about 1 s ahead, as the host does), reading STATE every 0.1 s: the (uptime_ms,
    passes so far) of every reading and the number of segments refused."""
    target = tuple((s.raw + 5) % 4096 for s in state.sensors)
    t_next, k, refused = state.uptime_ms + 20, 0, 0
    end_ms = state.uptime_ms + round(1000 * seconds)
    points, passes, last = [(state.uptime_ms, 0)], 0, state
    while last.uptime_ms < end_ms:
        while t_next < min(last.uptime_ms + 1000, end_ms):
            k += 1
            reply = link.request(Segment(k, t_next, t_next + _SEGMENT_MS, 0x3F, target))
            refused += isinstance(reply, Nack)
            t_next += _SEGMENT_MS
        time.sleep(0.1)
        reply = link.request(ReadState())
        assert isinstance(reply, State)
        passes += (reply.loops - last.loops) & 0xFFFF
        points.append((reply.uptime_ms, passes))
        last = reply
    return points, refused


def control_rate(modules: int = 6, seconds: float = 10.0) -> dict[str, Any]:
    """Control passes per second of device time while each module tracks all six SLGs
    for ``seconds``. STATE counts the passes (``loops``) and carries the module's clock
    in whole ms; the rate is the slope of a straight line through the ~100 readings
    (the count between just two readings is one pass more or less, depending on where
    they fall between two passes: +-0.1 Hz over 10 s, +-0.4 Hz over 2.5 s)."""
    build = build_firmware()
    devices = [start_firmware_device(f"r{k}", seed=k, build=build) for k in range(modules)]
    links: list[Link] = []
    try:
        for device in devices:
            link = Link(SerialTransport(device.port), expect_id=device.module_id)
            link.open()
            links.append(link)
        first = [link.request(ReadState()) for link in links]
        wall0 = time.monotonic()
        results: list[tuple[list[tuple[int, int]], int] | None] = [None] * modules

        def run(i: int) -> None:
            state = first[i]
            assert isinstance(state, State)
            results[i] = _stream(links[i], state, seconds)

        threads = [threading.Thread(target=run, args=(i,)) for i in range(modules)]
        for thread in threads:
            thread.start()
        for thread in threads:
            thread.join()
        wall = time.monotonic() - wall0
        rates, ends, speed, refused = [], [], [], 0
        for got in results:
            assert got is not None
            points, n = got
            refused += n
            t_ms, count = np.array(points, dtype=float).T
            rates.append(1000 * float(np.polyfit(t_ms, count, 1)[0]))
            ends.append(1000 * count[-1] / (t_ms[-1] - t_ms[0]))
            speed.append((t_ms[-1] - t_ms[0]) / 1000 / wall)
    finally:
        for link in links:
            link.close()
        for device in devices:
            device.close()
    return {
        "modules": modules,
        "window_s": seconds,
        "rate_hz_min": round(min(rates), 2),
        "rate_hz_median": round(statistics.median(rates), 2),
        "rate_hz_max": round(max(rates), 2),
        "two_reading_rate_hz_min": round(min(ends), 2),
        "segments_refused": refused,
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
    kinds = [k for k in ("python", "firmware") if {"pause", f"pause_{k}"} & only]
    if kinds:
        for kind in kinds:
            figures[f"pause_{kind}"] = pause_runs(kind, args.runs)
            print(f"pause_{kind}", json.dumps(figures[f"pause_{kind}"]), flush=True)
    for kind in [k for k in ("python", "firmware") if {"service", f"service_{k}"} & only]:
        figures[f"service_{kind}"] = service_runs(kind, args.runs)
        print(f"service_{kind}", json.dumps(figures[f"service_{kind}"]), flush=True)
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
