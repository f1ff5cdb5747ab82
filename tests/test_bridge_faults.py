"""The fault suite over real pseudo-terminals: in every case no motor command runs twice
or unasked, nothing keeps moving, and the journal says truthfully how far it got."""

from __future__ import annotations

import threading
import time
from collections.abc import Callable

import numpy as np
import pytest

from hw_bridge.client import ModuleClient
from hw_bridge.codes import Direction, Fault, MsgType, ResetCause
from hw_bridge.execute import ExecutionResult, ExecutionStatus, PlanExecutor
from hw_bridge.framing import Frame, encode_frame
from hw_bridge.link import Link
from hw_bridge.messages import Drive, Nack, Ping
from hw_bridge.plan_input import parse_plan
from hw_bridge.sim.fleet import SimModuleSpec
from hw_bridge.sim.server import SimServer
from hw_bridge.transport import SerialTransport

from .bridge_helpers import FAST, assert_nothing_ran_twice_or_unasked, clients_for, sim_server
from .bridge_plans import rotation_plan

IDS = ("m1", "m2")
PLAN = parse_plan(rotation_plan(IDS))
BC = 3


def _specs() -> list[SimModuleSpec]:
    start = PLAN.start_slg_rad()
    return [SimModuleSpec(m, start[m]) for m in IDS]


def _calibrate(clients: dict[str, ModuleClient]) -> None:
    from hw_bridge.calibration import calibrate

    for mid, client in clients.items():
        calibrate(client, PLAN.start_slg_rad()[mid], samples=5)


def _execute(
    server: SimServer,
    clients: dict[str, ModuleClient],
    during: Callable[[PlanExecutor], None] | None = None,
) -> ExecutionResult:
    executor = PlanExecutor(PLAN, clients)
    result: list[ExecutionResult] = []
    worker = threading.Thread(target=lambda: result.append(executor.run()))
    worker.start()
    if during is not None:
        during(executor)
    worker.join(timeout=60)
    assert not worker.is_alive()
    return result[0]


def _check_truthful(
    server: SimServer, clients: dict[str, ModuleClient], result: ExecutionResult
) -> None:
    events = [e.event for e in result.journal]
    assert events[0] == "started" and events[-1] == "finished"
    assert events.count("step_succeeded") == result.steps_done
    assert result.journal[-1].detail["status"] == result.status.value
    if result.status != ExecutionStatus.SUCCEEDED:
        assert result.error
    time.sleep(0.3)  # longer than the dead-man: whatever happened, nothing moves now
    with server.locked():
        for mid, client in clients.items():
            engine = server.modules[mid].engine
            assert engine.energised() == [0] * 10, mid
            assert_nothing_ran_twice_or_unasked(engine, list(client.link.stats.sent))


def _run_case(
    setup: Callable[[SimServer, dict[str, ModuleClient]], None] | None = None,
    during: Callable[[SimServer, PlanExecutor], None] | None = None,
) -> tuple[ExecutionResult, dict[str, ModuleClient]]:
    with sim_server(_specs(), seed=3) as server, clients_for(server, IDS) as clients:
        _calibrate(clients)
        if setup is not None:
            setup(server, clients)
        hook = None if during is None else (lambda ex: during(server, ex))
        result = _execute(server, clients, hook)
        _check_truthful(server, clients, result)
        return result, clients


def test_clean_run_succeeds_and_ends_at_the_goal() -> None:
    result, _ = _run_case()
    assert result.status == ExecutionStatus.SUCCEEDED and result.steps_done == 2, result.error
    goal = np.array(PLAN.steps[-1].waypoints[-1].slg_deg["m1"])
    # goal tolerance 0.4 deg, plus sensor noise and what a loaded machine adds
    assert np.abs(np.degrees(result.final_slg_rad["m1"]) - goal).max() < 1.0


class _ByteByByte(SerialTransport):
    def write(self, data: bytes) -> None:
        for i in range(len(data)):
            super().write(data[i : i + 1])


def test_one_byte_at_a_time() -> None:
    def setup(server: SimServer, clients: dict[str, ModuleClient]) -> None:
        with server.locked():
            for mid in IDS:
                server.modules[mid].trickle = True
        for client in clients.values():
            client.link.close()
        time.sleep(0.05)  # let the device see the port close, so the open resets it
        for mid, client in clients.items():
            port = server.modules[mid].port
            assert port is not None
            link = Link(_ByteByByte(port), settings=FAST, expect_id=mid)
            link.open()
            link.start_keepalive()
            client.link = link
            with server.locked():
                server.modules[mid].engine.executed.clear()  # the audit starts with this link
        _calibrate(clients)

    result, _ = _run_case(setup)
    assert result.status == ExecutionStatus.SUCCEEDED, result.error


def test_twenty_percent_byte_loss_is_reported_truthfully() -> None:
    def setup(server: SimServer, clients: dict[str, ModuleClient]) -> None:
        with server.locked():
            for mid in IDS:
                server.modules[mid].engine.faults.drop_rx = 0.2
                server.modules[mid].engine.faults.drop_tx = 0.2

    result, clients = _run_case(setup)
    # A 38-byte STATE frame survives 20% loss once in 5000 tries: the link gives up.
    assert result.status == ExecutionStatus.INTERRUPTED, result.error
    assert "no reply" in (result.error or "")
    assert sum(c.link.stats.retransmissions for c in clients.values()) > 0


def test_bit_flips_are_caught_by_the_crc_and_retransmitted() -> None:
    def setup(server: SimServer, clients: dict[str, ModuleClient]) -> None:
        with server.locked():
            for mid in IDS:
                server.modules[mid].engine.faults.corrupt_rx = 0.005
                server.modules[mid].engine.faults.corrupt_tx = 0.005

    result, clients = _run_case(setup)
    assert result.status == ExecutionStatus.SUCCEEDED, result.error
    assert sum(c.link.stats.retransmissions for c in clients.values()) > 0


def test_64_kilobytes_of_garbage_then_normal_operation() -> None:
    def setup(server: SimServer, clients: dict[str, ModuleClient]) -> None:
        rng = np.random.default_rng(7)
        with server.locked():
            for mid in IDS:
                server.modules[mid].engine.inject_garbage(64 * 1024)
        for client in clients.values():
            client.link.transport.write(rng.integers(0, 256, 64 * 1024, dtype=np.uint8).tobytes())
        for client in clients.values():
            client.link.request(Ping())  # resynchronised on both sides

    result, _ = _run_case(setup)
    assert result.status == ExecutionStatus.SUCCEEDED, result.error


def test_duplicate_and_out_of_order_sequence_numbers() -> None:
    with sim_server(_specs()) as server, clients_for(server, ["m1"]) as clients:
        link = clients["m1"].link
        seq = link.send(Ping())
        link.collect(seq)
        drive = Drive(((Direction.EXTEND, 150),) + ((Direction.OFF, 0),) * 5)
        wire = encode_frame(
            Frame(seq=(seq + 1) & 0xFF, type=int(MsgType.DRIVE), payload=drive.pack())
        )
        stale = encode_frame(
            Frame(seq=(seq - 5) & 0xFF, type=int(MsgType.DRIVE), payload=drive.pack())
        )
        for frame in (wire, wire, stale, wire):
            link.transport.write(frame)
        time.sleep(0.1)
        with server.locked():
            executed = [s for s, t in server.modules["m1"].engine.executed if t == MsgType.DRIVE]
        assert executed == [(seq + 1) & 0xFF]
        link._seq = (seq + 1) & 0xFF  # the raw DRIVE used the link's next number
        assert not isinstance(link.request(Ping()), Nack)


def test_a_host_that_lost_count_resynchronises_without_running_anything_twice() -> None:
    with sim_server(_specs()) as server, clients_for(server, ["m1"]) as clients:
        link = clients["m1"].link
        link._seq = (link._seq - 10) & 0xFF  # e.g. after a corrupted frame moved the window
        drive = Drive(((Direction.EXTEND, 100),) + ((Direction.OFF, 0),) * 5)
        assert not isinstance(link.request(drive), Nack)  # STALE_SEQ, OPEN, then again
        assert link.stats.resyncs == 1
        with server.locked():
            executed = [t for _, t in server.modules["m1"].engine.executed if t == MsgType.DRIVE]
        assert executed == [MsgType.DRIVE]


def _after(delay_s: float, action: Callable[[], None]) -> None:
    time.sleep(delay_s)
    action()


def test_reboot_mid_trajectory_interrupts_truthfully() -> None:
    def during(server: SimServer, _: PlanExecutor) -> None:
        engine = server.modules["m2"].engine
        _after(0.6, lambda: server.call(lambda: engine.reset(ResetCause.WATCHDOG, server.now())))

    result, _ = _run_case(during=during)
    assert result.status == ExecutionStatus.INTERRUPTED, result.error
    assert "rebooted" in (result.error or "")
    assert result.steps_done == 0


def test_port_vanishing_mid_trajectory_interrupts() -> None:
    def during(server: SimServer, _: PlanExecutor) -> None:
        _after(0.6, lambda: server.vanish("m1"))

    with sim_server(_specs()) as server, clients_for(server, IDS) as clients:
        _calibrate(clients)
        result = _execute(server, clients, lambda ex: during(server, ex))
    assert result.status == ExecutionStatus.INTERRUPTED, result.error
    assert result.steps_done == 0
    assert result.journal[-1].detail["status"] == "interrupted"


def test_slow_device_still_works() -> None:
    def setup(server: SimServer, clients: dict[str, ModuleClient]) -> None:
        with server.locked():
            server.modules["m1"].engine.faults.delay_s = 0.03

    result, _ = _run_case(setup)
    assert result.status == ExecutionStatus.SUCCEEDED, result.error


def test_stuck_sensor_fails_the_execution_and_stops_the_motors() -> None:
    def during(server: SimServer, _: PlanExecutor) -> None:
        _after(0.3, lambda: server.call(lambda: server.modules["m1"].engine.stick_sensor(BC)))

    result, _ = _run_case(during=during)
    assert result.status == ExecutionStatus.FAILED, result.error
    assert "SLG_BC" in (result.error or "") and "stuck" in (result.error or "")


def test_stalled_motor_fails_the_execution() -> None:
    def setup(server: SimServer, clients: dict[str, ModuleClient]) -> None:
        with server.locked():
            server.modules["m2"].engine.faults.stalled.add(BC)

    result, _ = _run_case(setup)
    assert result.status == ExecutionStatus.FAILED, result.error
    assert "m2: SLG_BC" in (result.error or "")


def test_deadman_opens_every_relay_after_the_horizon_of_silence() -> None:
    with sim_server(_specs()) as server, clients_for(server, ["m1"]) as clients:
        client = clients["m1"]
        client.link.stop_keepalive()  # the host goes quiet entirely
        client.drive([(Direction.EXTEND, 2000)] * 6)
        time.sleep(0.1)
        with server.locked():
            assert server.modules["m1"].engine.energised()[:6] == [1] * 6
        deadline = time.monotonic() + 3.0
        while time.monotonic() < deadline:
            with server.locked():
                engine = server.modules["m1"].engine
                if engine.latched == Fault.DEADMAN:
                    break
            time.sleep(0.01)
        with server.locked():
            assert engine.energised() == [0] * 10
            ((tripped, last_valid),) = engine.deadman_trips
        # on the device's clock: between the horizon (1.5 s) and one 5 ms tick later
        assert 1.500 - 1e-6 <= tripped - last_valid <= 1.5051
        assert client.read().faults == Fault.DEADMAN


def test_cancel_aborts_with_motors_off() -> None:
    def during(server: SimServer, executor: PlanExecutor) -> None:
        _after(0.5, executor.cancel)

    result, _ = _run_case(during=during)
    assert result.status == ExecutionStatus.ABORTED, result.error
    assert result.error == "cancelled by the caller"


def test_emergency_stop_opens_every_relay_and_latches() -> None:
    def during(server: SimServer, executor: PlanExecutor) -> None:
        _after(0.5, executor.estop)
        # From the STOP's arrival on, nothing runs (later DRIVEs are refused): poll
        # for the arrival rather than guess how long the frames take under load.
        deadline = time.monotonic() + 1.0
        while time.monotonic() < deadline:
            with server.locked():
                engines = [server.modules[mid].engine for mid in IDS]
                if all(e.latched & Fault.ESTOP for e in engines):
                    assert all(e.energised() == [0] * 10 for e in engines)
                    return
            time.sleep(0.002)
        raise AssertionError("the STOP did not reach every device within 1 s")

    result, _ = _run_case(during=during)
    assert result.status == ExecutionStatus.ABORTED, result.error
    assert result.journal[-2].event == "estop"
    assert sorted(result.journal[-2].detail["confirmed"]) == list(IDS), result.journal[-2]


@pytest.mark.parametrize("module", IDS)
def test_start_state_mismatch_fails_before_anything_moves(module: str) -> None:
    start = PLAN.start_slg_rad()
    specs = [SimModuleSpec(m, start[m] + (np.radians(5.0) if m == module else 0.0)) for m in IDS]
    with sim_server(specs) as server, clients_for(server, IDS) as clients:
        for mid, client in clients.items():
            from hw_bridge.calibration import calibrate

            calibrate(client, specs[IDS.index(mid)].start_slg_rad, samples=3)
        result = _execute(server, clients)
        with server.locked():
            moved = [t for _, t in server.modules[module].engine.executed if t == MsgType.DRIVE]
    assert result.status == ExecutionStatus.FAILED, result.error
    assert f"{module}: SLG_AB measures" in (result.error or "")
    assert moved == [MsgType.DRIVE] * len(moved) and len(moved) <= 1  # only the all-off
