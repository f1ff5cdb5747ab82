"""How ``GET /robot`` reads the devices: one reading shared by the requests that want
it, a new one made in the background while the latest is still young enough to
answer with, and never a reading begun before a fault clearing.

The robot here is a stand-in whose readings block until the test lets them finish,
so every check follows the order of events, not the clock.
"""

from __future__ import annotations

import asyncio
import threading
from pathlib import Path
from types import SimpleNamespace
from typing import Any, cast

import pytest

from api.service.context import Service
from api.service.events import EventHub
from api.service.executions import ExecutionManager
from api.service.robot import ExecutionOutcome, ModuleReading, RobotKind
from api.service.routes import system
from api.service.store import Store

WAIT_S = 30.0  # generous: the machine may be busy, the events come in order anyway


class GatedRobot:
    """Two modules whose every reading waits for :attr:`gate`; ``fault`` latched until
    :meth:`clear_faults`. Counts the readings begun."""

    def __init__(self) -> None:
        self.gate = threading.Event()
        self.gate.set()
        self.begun = threading.Semaphore(0)
        self.reads = 0
        self.faults: tuple[str, ...] = ("STALL",)

    @property
    def kind(self) -> RobotKind:
        return "simulated"

    @property
    def module_ids(self) -> tuple[str, ...]:
        return ("M_A", "M_B")

    def read(self) -> dict[str, ModuleReading]:
        self.reads += 1
        faults = self.faults  # what the devices report when the reading begins
        self.begun.release()
        assert self.gate.wait(WAIT_S), "the test never let the reading finish"
        angles = (90.0 + self.reads,) * 6
        return {m: ModuleReading(slg_deg=angles, ok=True, faults=faults) for m in self.module_ids}

    def execute(self, plan: dict[str, Any], **_: Any) -> ExecutionOutcome:
        raise AssertionError("not used")

    def clear_faults(self, modules: list[str] | None = None) -> dict[str, dict[str, Any]]:
        cleared, self.faults = list(self.faults), ()
        names = modules or list(self.module_ids)
        return {m: {"cleared": cleared, "remaining": [], "error": None} for m in names}

    def estop(self) -> dict[str, str | None]:
        return dict.fromkeys(self.module_ids)

    def close(self) -> None:
        pass


@pytest.fixture
def parts(tmp_path: Path) -> tuple[GatedRobot, ExecutionManager, Service]:
    robot = GatedRobot()
    store = Store(tmp_path / "service.sqlite3")
    manager = ExecutionManager(store, EventHub(), robot, start_tolerance_deg=3.0)
    service = cast(Service, SimpleNamespace(executions=manager, robot_reading=None))
    return robot, manager, service


def _begun(robot: GatedRobot) -> None:
    assert robot.begun.acquire(timeout=WAIT_S), "no reading began"


def test_requests_at_the_same_time_share_one_reading(
    parts: tuple[GatedRobot, ExecutionManager, Service],
) -> None:
    robot, manager, service = parts
    robot.gate.clear()

    async def scenario() -> list[tuple[float, dict[str, ModuleReading]]]:
        requests = [asyncio.ensure_future(system._recent_reading(service)) for _ in range(20)]
        await asyncio.to_thread(_begun, robot)
        await asyncio.sleep(0.05)  # every request has run up to its wait
        assert not any(r.done() for r in requests)  # no reading yet: they all wait
        robot.gate.set()
        return await asyncio.gather(*requests)

    answers = asyncio.run(scenario())
    assert robot.reads == 1
    assert all(a is answers[0] for a in answers)
    assert answers[0] == manager.latest_reading()


def test_a_young_reading_is_answered_while_the_next_is_made(
    parts: tuple[GatedRobot, ExecutionManager, Service], monkeypatch: pytest.MonkeyPatch
) -> None:
    robot, _, service = parts
    monkeypatch.setattr(system, "REFRESH_AFTER_S", 0.0)  # every reading is due again
    monkeypatch.setattr(system, "READING_MAX_AGE_S", 3600.0)  # and still young enough

    async def scenario() -> None:
        first = await system._recent_reading(service)  # none yet: waits for one
        assert robot.reads == 1
        robot.gate.clear()
        again = await system._recent_reading(service)  # answered at once...
        assert again is first
        await asyncio.to_thread(_begun, robot)  # ...and a new reading began
        assert await system._recent_reading(service) is first  # one at a time
        robot.gate.set()
        pending = service.robot_reading
        assert pending is not None
        newer = await pending
        assert newer[0] > first[0] and newer[1]["M_A"].slg_deg != first[1]["M_A"].slg_deg

        monkeypatch.setattr(system, "READING_MAX_AGE_S", 0.0)  # too old to answer with
        robot.gate.clear()
        waiting = asyncio.ensure_future(system._recent_reading(service))
        await asyncio.to_thread(_begun, robot)
        assert not waiting.done()
        robot.gate.set()
        assert (await waiting)[0] > newer[0]

    asyncio.run(scenario())
    assert robot.reads == 3


def test_a_reading_begun_before_a_fault_clearing_is_made_again(
    parts: tuple[GatedRobot, ExecutionManager, Service],
) -> None:
    robot, manager, service = parts
    robot.gate.clear()
    reader = threading.Thread(target=manager.remember_measured)
    reader.start()
    _begun(robot)  # the devices still report the stall
    manager.clear_faults(None)
    robot.gate.set()
    reader.join(WAIT_S)
    assert robot.reads == 2  # the first reading was not kept: it was made again
    latest = manager.latest_reading()
    assert latest is not None
    assert all(r.faults == () for r in latest[1].values())

    async def request() -> tuple[float, dict[str, ModuleReading]]:
        return await system._recent_reading(service)

    assert asyncio.run(request()) == latest
