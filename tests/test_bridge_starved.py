"""A simulated module whose process is starved of CPU while the host keeps talking: its
clock stands still with it, so it never lives through a silence that did not happen
(its dead-man stays quiet), and the host follows the step of its clock."""

from __future__ import annotations

import threading
import time

import numpy as np

from hw_bridge.calibration import calibrate
from hw_bridge.client import ModuleClient
from hw_bridge.codes import Fault
from hw_bridge.execute import ExecutionResult, ExecutionStatus, PlanExecutor
from hw_bridge.link import Link, LinkSettings
from hw_bridge.plan_input import parse_plan
from hw_bridge.sim.fleet import SimModuleSpec, make_engine
from hw_bridge.transport import LoopbackTransport, VirtualClock

from .bridge_helpers import assert_nothing_ran_twice_or_unasked, clients_for, sim_server
from .bridge_plans import rotation_plan

STARVED_S = 1.8  # longer than the 1.5 s horizon
# The host retransmits for 2.5 s: it keeps talking through the whole starvation.
PATIENT = LinkSettings(ack_timeout_s=0.05, retries=49, boot_timeout_s=1.0)


def test_a_starved_simulator_does_not_trip_the_deadman_of_a_run() -> None:
    plan = parse_plan(rotation_plan(("m1",)))
    start = plan.start_slg_rad()
    with (
        sim_server([SimModuleSpec("m1", start["m1"])], seed=2) as server,
        clients_for(server, ["m1"], settings=PATIENT) as clients,
    ):
        calibrate(clients["m1"], start["m1"], samples=5)
        moving = threading.Event()
        executor = PlanExecutor(
            plan, clients, on_event=lambda e: moving.set() if e.event == "step_started" else None
        )
        result: list[ExecutionResult] = []
        worker = threading.Thread(target=lambda: result.append(executor.run()))
        worker.start()
        assert moving.wait(20.0)
        time.sleep(0.4)  # segments queued, motors running
        with server.locked():  # the simulator's thread gets no CPU; the host goes on
            time.sleep(STARVED_S)
        worker.join(timeout=60)
        assert not worker.is_alive()
        run = result[0]
        assert run.status == ExecutionStatus.SUCCEEDED, run.error
        assert server.starved_s >= STARVED_S - 0.2
        engine = server.modules["m1"].engine
        with server.locked():
            assert engine.deadman_trips == [] and engine.latched == Fault.NONE
            assert_nothing_ran_twice_or_unasked(engine, list(clients["m1"].link.stats.sent))
        events = [e.event for e in run.journal]
        assert events[0] == "started" and events[-1] == "finished"
        assert events.count("step_succeeded") == run.steps_done == 2


def test_the_clock_estimate_follows_a_step_of_the_module_clock() -> None:
    clock = VirtualClock()
    engine = make_engine(SimModuleSpec("m1", np.radians([90.0] * 6)), now=clock.now())
    client = ModuleClient(Link(LoopbackTransport(engine, clock), clock=clock))
    for _ in range(8):  # steady samples, round trips of 2 ms
        client.add_clock_sample(0.002, 10.0)
    assert client.device_ms(1.0) == 11_000
    client.add_clock_sample(0.020, 9.6)  # the clock stood still 0.4 s
    assert client.device_ms(1.0) == 10_600 and client.clock_steps == 1
    client.add_clock_sample(0.004, 10.0005)  # back: the step sample is contradicted
    client.add_clock_sample(0.002, 10.0)
    assert client.clock_steps == 2
    assert client.device_ms(1.0) == 11_000


def test_the_keepalive_outlives_a_ping_that_got_no_reply() -> None:
    quick = LinkSettings(ack_timeout_s=0.05, retries=9, boot_timeout_s=1.0)  # gives up in 0.5 s
    with (
        sim_server([SimModuleSpec("m1")]) as server,
        clients_for(server, ["m1"], settings=quick) as clients,
    ):
        with server.locked():  # no reply for 1 s: the keep-alive's PING fails
            time.sleep(1.0)
        time.sleep(2.0)  # idle, longer than the horizon: the keep-alive alone feeds it
        with server.locked():
            assert server.modules["m1"].engine.deadman_trips == []
        assert clients["m1"].read().faults == Fault.NONE
