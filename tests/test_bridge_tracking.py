"""The module closes its own SLG loop (protocol version 2) on the Python device: the
setpoint queue, its windows, plausible readings, stall detection, and a host that
pauses or whose link is slow. Device-side times are the engine's clock."""

from __future__ import annotations

import json
import os
import signal
import subprocess
import sys
import threading
import time
from pathlib import Path

import numpy as np

from hw_bridge.codes import Fault, NackReason, SensorStatus
from hw_bridge.execute import ExecutionStatus, PlanExecutor
from hw_bridge.messages import Ack, Halt, Nack, Open, ReadState, Segment, State
from hw_bridge.plan_input import parse_plan
from hw_bridge.sim.fleet import SimModuleSpec, virtual_clients
from hw_bridge.sim.tracker import wrap_counts
from hw_bridge.transport import VirtualClock

from .bridge_helpers import clients_for, sim_server
from .bridge_plans import POSE_A, rotation_plan, slg_deg
from .test_bridge_device import Device

IDS = ("m1", "m2")
PLAN = parse_plan(rotation_plan(IDS))
REPO = Path(__file__).resolve().parents[1]
MODUR = [sys.executable, "-m", "api.cli.main"]


def _state(dev: Device, seq: int) -> State:
    state = dev.one(seq, ReadState())
    assert isinstance(state, State)
    return state


def _towards(state: State, counts: int, slgs: tuple[int, ...] = (0,)) -> tuple[int, ...]:
    return tuple(
        (s.raw + counts) % 4096 if i in slgs else s.raw for i, s in enumerate(state.sensors)
    )


def test_a_motor_runs_only_inside_a_valid_window_and_stops_when_the_queue_runs_dry() -> None:
    dev = Device()
    dev.one(1, Open())
    state = _state(dev, 2)
    now = state.uptime_ms
    target = _towards(state, 200)  # 17.6 deg: more than the window allows
    ack = dev.one(3, Segment(1, now + 200, now + 600, 0b1, target))
    assert isinstance(ack, Ack)
    dev.at((now + 180) / 1000)
    assert dev.engine.energised()[0] == 0  # before its window: no motion
    dev.at((now + 400) / 1000)
    assert dev.engine.energised()[0] == 1  # inside it: towards the target
    dev.at((now + 600 + 50) / 1000)  # the window closed; nothing queued after it
    assert dev.engine.energised() == [0] * 10
    after = _state(dev, 4)
    assert after.queued == 0 and after.active_id == 0xFFFF and after.faults == Fault.NONE
    moved = wrap_counts(after.sensors[0].raw - state.sensors[0].raw)
    assert 30 < moved < 80  # ~0.4 s at 12 deg/s = 55 counts, with noise and the start


def test_segments_are_refused_late_past_the_horizon_or_out_of_order() -> None:
    dev = Device()
    dev.at(1.0)
    dev.one(1, Open())
    state = _state(dev, 2)
    now, target = state.uptime_ms, _towards(state, 10)
    late = dev.one(3, Segment(1, now - 100, now - 1, 1, target))
    assert isinstance(late, Nack) and late.reason == NackReason.LATE
    far = dev.one(4, Segment(2, now, now + 1600, 1, target))
    assert isinstance(far, Nack) and far.reason == NackReason.BAD_VALUE
    assert isinstance(dev.one(5, Segment(3, now + 100, now + 500, 1, target)), Ack)
    overlap = dev.one(6, Segment(4, now + 400, now + 700, 1, target))
    assert isinstance(overlap, Nack) and overlap.reason == NackReason.BAD_VALUE
    assert isinstance(dev.one(7, Halt()), Ack)
    assert _state(dev, 8).queued == 0


def test_a_stuck_encoder_is_caught_within_200_ms_and_2_5_degrees() -> None:
    dev = Device()
    dev.one(1, Open())
    state = _state(dev, 2)
    now = state.uptime_ms
    target = _towards(state, 170, slgs=(3,))  # 15 deg of SLG_BC
    for k in range(5):  # 1.25 s of setpoints, the way the host streams them
        assert isinstance(
            dev.one(3 + k, Segment(k, now + 250 * k, now + 250 * (k + 1), 1 << 3, target)), Ack
        )
    dev.at(dev.t + 0.3)
    assert dev.engine.energised()[3] == 1
    stuck_at, drive_at = dev.t, float(dev.engine.mechanics.s[3])  # type: ignore[attr-defined]
    dev.engine.stick_sensor(3)
    while dev.engine.latched == Fault.NONE and dev.t < stuck_at + 1.0:
        dev.at(dev.t + 0.005)
    assert dev.engine.latched == Fault.STALL
    caught_s = dev.t - stuck_at
    travel_deg = np.degrees(float(dev.engine.mechanics.s[3]) - drive_at)  # type: ignore[attr-defined]
    assert caught_s <= 0.200 and travel_deg <= 2.5, (caught_s, travel_deg)
    assert dev.engine.energised() == [0] * 10
    after = _state(dev, 10)
    assert after.fault_slg == 3 and after.queued == 0


def test_spikes_are_rejected_and_never_drive_a_motor_the_wrong_way() -> None:
    clock = VirtualClock()
    start = PLAN.start_slg_rad()
    clients, engines = virtual_clients(
        [SimModuleSpec(m, start[m]) for m in IDS], clock, reference=start
    )
    for engine in engines.values():
        engine.faults.spike = 0.05
    result = PlanExecutor(PLAN, clients, clock=clock).run()
    assert result.status == ExecutionStatus.SUCCEEDED, result.error
    assert [e.wrong_way for e in engines.values()] == [0, 0]
    assert all(e.tracker.rejected > 0 for e in engines.values())
    readings = [c.read() for c in clients.values()]
    assert all(r.status == (SensorStatus.OK,) * 6 for r in readings)


def test_a_slow_link_is_reported_as_that_modules_link() -> None:
    start = PLAN.start_slg_rad()
    with (
        sim_server([SimModuleSpec(m, start[m]) for m in IDS], seed=5) as server,
        clients_for(server, IDS) as clients,
    ):
        from hw_bridge.calibration import calibrate

        for mid, client in clients.items():
            calibrate(client, start[mid], samples=3)
        with server.locked():
            server.modules["m2"].engine.faults.delay_s = 0.3
        result = PlanExecutor(PLAN, clients).run()
    assert result.status == ExecutionStatus.INTERRUPTED, result.error
    error = result.error or ""
    assert error.startswith("m2: ") and "slow" in error and " ms" in error, error
    assert "m1" not in error and "SLG" not in error


def test_pausing_the_executing_process_for_500_ms_does_not_interrupt_the_run(
    tmp_path: Path,
) -> None:
    """``modur execute`` in its own process, the modules in another; SIGSTOP for 0.5 s
    in the middle of the first motion."""
    plan = tmp_path / "plan.json"
    plan.write_text(json.dumps(rotation_plan(IDS)))
    journal = tmp_path / "journal.jsonl"
    start = ",".join(str(x) for x in slg_deg(POSE_A))
    env = {**os.environ, "PYTHONPATH": str(REPO)}
    sim = subprocess.Popen(
        [*MODUR, "hw", "sim", "--modules", ",".join(IDS), "--json", "--start-deg", start],
        stdout=subprocess.PIPE,
        stderr=subprocess.DEVNULL,
        text=True,
        env=env,
        cwd=REPO,
    )
    try:
        assert sim.stdout is not None
        ports = json.loads(sim.stdout.readline())["ports"]
        run = [*MODUR, "execute", str(plan), "--json"]
        run += ["--ports", ",".join(f"{m}={p}" for m, p in ports.items())]
        run += ["--journal", str(journal)]
        executor = subprocess.Popen(
            run, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True, env=env, cwd=REPO
        )
        paused = threading.Event()

        def pause_in_the_first_motion() -> None:
            deadline = time.monotonic() + 60
            while time.monotonic() < deadline and executor.poll() is None:
                text = journal.read_text() if journal.exists() else ""
                if '"step_started"' in text:
                    time.sleep(0.4)  # into the motion
                    os.kill(executor.pid, signal.SIGSTOP)
                    time.sleep(0.5)
                    os.kill(executor.pid, signal.SIGCONT)
                    paused.set()
                    return
                time.sleep(0.02)

        pauser = threading.Thread(target=pause_in_the_first_motion)
        pauser.start()
        out, err = executor.communicate(timeout=120)
        pauser.join()
    finally:
        sim.terminate()
        sim.wait(timeout=10)
    assert paused.is_set()
    doc = json.loads(out)
    assert doc["status"] == "succeeded" and doc["steps_done"] == 2, (doc, err)
    events = [json.loads(line)["event"] for line in journal.read_text().splitlines()]
    first_motion = events.index("motion_done")
    assert events[: first_motion + 1] == ["started", "start_checked", "step_started", "motion_done"]
