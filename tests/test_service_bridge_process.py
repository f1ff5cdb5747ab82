"""The service's bridge runs in a process of its own: reads, executions with their
journal streamed back, an abort and an emergency stop cross the pipe, and a service
process that is busy (its interpreter held by other threads) does not slow it."""

from __future__ import annotations

import os
import threading
import time
from collections.abc import Iterator
from typing import Any

import pytest

from api.service.bridge_process import BridgeProcess
from api.service.bridge_robot import BridgeSpec

from .bridge_plans import POSE_A, rotation_plan, slg_deg

IDS = ("m1", "m2")


@pytest.fixture
def bridge() -> Iterator[BridgeProcess]:
    spec = BridgeSpec({}, IDS, {m: slg_deg(POSE_A) for m in IDS}, None, 3.0)
    process = BridgeProcess(spec)
    yield process
    process.close()


def test_the_bridge_is_another_process_and_answers_reads(bridge: BridgeProcess) -> None:
    assert bridge.pid is not None and bridge.pid != os.getpid()
    assert bridge.kind == "simulated" and bridge.module_ids == IDS
    readings = bridge.read()
    assert sorted(readings) == list(IDS)
    for reading in readings.values():
        assert reading.ok and reading.slg_deg is not None
        # calibrated where it starts: within noise and the 0.4 deg goal tolerance
        assert max(abs(a - b) for a, b in zip(reading.slg_deg, slg_deg(POSE_A), strict=True)) < 1.0  # type: ignore[operator]


def test_an_execution_is_not_slowed_by_a_busy_service_process(bridge: BridgeProcess) -> None:
    stop = threading.Event()

    def hog() -> None:  # pure Python: holds this process's interpreter lock
        while not stop.is_set():
            sum(range(10_000))

    hogs = [threading.Thread(target=hog) for _ in range(4)]
    for thread in hogs:
        thread.start()
    steps: list[dict[str, Any]] = []
    try:
        outcome = bridge.execute(
            rotation_plan(IDS), on_step=steps.append, should_abort=lambda: False
        )
    finally:
        stop.set()
        for thread in hogs:
            thread.join()
    assert outcome.status == "succeeded", outcome.error
    events = [entry["event"] for entry in steps]
    assert events[0] == "started" and events[-1] == "finished"
    assert events.count("step_succeeded") == 2


def test_abort_and_estop_reach_the_bridge_during_an_execution(bridge: BridgeProcess) -> None:
    started = time.monotonic()
    outcome = bridge.execute(
        rotation_plan(IDS),
        on_step=lambda entry: None,
        should_abort=lambda: time.monotonic() - started > 1.0,
    )
    assert outcome.status == "aborted" and outcome.error is not None
    stopped = bridge.estop()
    assert stopped == {"m1": None, "m2": None}
