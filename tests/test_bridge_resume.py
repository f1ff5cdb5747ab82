"""Resuming an interrupted execution from its journal (in-process modules, virtual clock).

A run is cut short at a chosen journal entry (the caller cancels it there), then a
second executor on the same modules goes on from the journal's last confirmed state.
"""

from __future__ import annotations

from typing import Any

import numpy as np
import pytest

from hw_bridge.client import ModuleClient
from hw_bridge.codes import ConnectorAction
from hw_bridge.execute import ExecutionResult, ExecutionStatus, JournalEntry, PlanExecutor
from hw_bridge.plan_input import ExecutablePlan, parse_plan
from hw_bridge.resume import ResumePoint, load_journal, resume_point
from hw_bridge.sim.engine import SimEngine
from hw_bridge.sim.fleet import SimModuleSpec, virtual_clients
from hw_bridge.transport import VirtualClock
from topology.errors import ConfigurationFormatError, ExecutionError

from .bridge_plans import transition_plan

PLAN = parse_plan(transition_plan())


def _modules() -> tuple[dict[str, ModuleClient], dict[str, SimEngine], VirtualClock]:
    clock = VirtualClock()
    start = PLAN.start_slg_rad()
    clients, engines = virtual_clients(
        [SimModuleSpec(m, start[m]) for m in PLAN.module_ids], clock, reference=start
    )
    return clients, engines, clock


def _cut_at(
    clients: dict[str, ModuleClient], clock: VirtualClock, event: str, step: int
) -> ExecutionResult:
    """Run the plan and stop it right after the journal entry ``event`` of ``step``."""
    executor = PlanExecutor(PLAN, clients, clock=clock)

    def listener(entry: JournalEntry) -> None:
        if entry.event == event and entry.step == step:
            executor.cancel()

    executor.add_listener(listener)
    return executor.run()


def _resume(
    clients: dict[str, ModuleClient], clock: VirtualClock, journal: list[dict[str, Any]]
) -> ExecutionResult:
    point = resume_point(PLAN, journal, source="first run")
    return PlanExecutor(PLAN, clients, clock=clock).run(resume=point)


def _count_locks(client: ModuleClient) -> list[int]:
    """Every connector the host asks ``client`` to lock, from now on."""
    locks: list[int] = []
    command = client.connector

    def counting(connector: int, action: ConnectorAction, *args: Any, **kw: Any) -> None:
        if action == ConnectorAction.LOCK:
            locks.append(connector)
        command(connector, action, *args, **kw)

    client.connector = counting  # type: ignore[method-assign]
    return locks


def _entries(result: ExecutionResult) -> list[dict[str, Any]]:
    return [e.to_json() for e in result.journal]


def _events(result: ExecutionResult, step: int | None = 1) -> list[str]:
    return [e.event for e in result.journal if e.step == step]


def test_a_lock_confirmed_locked_is_not_locked_again() -> None:
    clients, engines, clock = _modules()
    locks = _count_locks(clients["m3"])
    first = _cut_at(clients, clock, "locked", 1)
    assert first.status == ExecutionStatus.ABORTED and first.steps_done == 1
    assert locks == [2]  # C
    second = _resume(clients, clock, _entries(first))
    assert second.status == ExecutionStatus.SUCCEEDED, second.error
    assert second.steps_done == 2
    assert _events(second) == [
        "step_started",
        "release_started",
        "released",
        "step_succeeded",
    ]
    resumed = next(e for e in second.journal if e.event == "resumed")
    assert resumed.detail["from_step"] == 1 and resumed.detail["locked"] is True
    assert resumed.detail["connectors"]["m3"]["C"] == "locked"
    assert locks == [2]  # never locked again
    hooks = {m: e.mechanics.hooks for m, e in engines.items()}
    assert hooks["m3"][2] == 1.0 and hooks["m3"][3] == 0.0


def test_a_lock_begun_but_not_confirmed_is_done_again() -> None:
    clients, engines, clock = _modules()
    first = _cut_at(clients, clock, "lock_started", 1)
    assert first.status == ExecutionStatus.ABORTED
    assert first.journal[-1].detail["connectors"]["m3"]["C"] == "aborted"
    second = _resume(clients, clock, _entries(first))
    assert second.status == ExecutionStatus.SUCCEEDED, second.error
    assert _events(second) == [
        "step_started",
        "lock_started",
        "locked",
        "connected",
        "release_started",
        "released",
        "step_succeeded",
    ]  # the motion was confirmed: it is not run again
    assert engines["m3"].mechanics.hooks[2] == 1.0


def test_a_motion_cut_short_goes_on_from_the_nearest_waypoint() -> None:
    clients, _, clock = _modules()
    executor = PlanExecutor(PLAN, clients, clock=clock)
    executor.on_progress = lambda step, w, of: executor.cancel() if step == 1 and w >= 2 else None
    first = executor.run()
    assert first.status == ExecutionStatus.ABORTED and first.steps_done == 1
    second = _resume(clients, clock, _entries(first))
    assert second.status == ExecutionStatus.SUCCEEDED, second.error
    motion = next(e for e in second.journal if e.event == "motion_done")
    assert motion.step == 1 and motion.detail["from_waypoint"] >= 1
    goal = np.array(PLAN.steps[1].waypoints[-1].slg_deg["m3"])
    final = np.array(second.journal[-1].detail["slg_deg"]["m3"])
    assert np.abs(final - goal).max() < 1.5  # the goal tolerance of the stream (deg)


def test_a_robot_that_is_not_where_the_journal_left_it_is_refused() -> None:
    clients, _, clock = _modules()
    locks = _count_locks(clients["m3"])
    first = _cut_at(clients, clock, "motion_done", 0)
    # the journal claims more than happened: step 1's motion done too
    claimed = ResumePoint(1, motion_done=True, source="edited journal")
    second = PlanExecutor(PLAN, clients, clock=clock).run(resume=claimed)
    assert first.steps_done == 1 and second.status == ExecutionStatus.FAILED
    error = second.error or ""
    assert "not where the journal left it (step 1)" in error
    assert "m3: SLG_" in error and "deg from the plan at step 1" in error
    assert locks == []  # nothing locked
    assert [e.event for e in second.journal] == ["started", "finished"]  # nothing moved


def test_a_device_reporting_another_lock_state_is_refused() -> None:
    doc = transition_plan()
    doc["start"]["connections"] = [
        {"a": {"module": "m1", "connector": "C"}, "b": {"module": "m3", "connector": "D"}}
    ]
    plan = parse_plan(doc)
    clients, _, clock = _modules()
    done = PlanExecutor(plan, clients, clock=clock).run()
    assert done.status == ExecutionStatus.SUCCEEDED, done.error
    # a journal that ends before step 1's release was confirmed: m3.D was locked
    journal = _entries(done)[: [e.event for e in done.journal].index("release_started")]
    point = resume_point(plan, journal)
    assert point == ResumePoint(1, motion_done=True, locked=True, released=False)
    result = PlanExecutor(plan, clients, clock=clock).run(resume=point)
    assert result.status == ExecutionStatus.FAILED
    error = result.error or ""
    assert "m3.D: the device reports it released, the plan has it locked" in error
    assert "m1.C: the device reports it released" in error


def test_the_journal_must_be_of_this_plan_and_not_finished(tmp_path: Any) -> None:
    clients, _, clock = _modules()
    done = PlanExecutor(PLAN, clients, clock=clock).run()
    with pytest.raises(ExecutionError, match="nothing to resume"):
        resume_point(PLAN, _entries(done))
    other: ExecutablePlan = parse_plan(
        {**transition_plan(), "steps": transition_plan()["steps"][:1]}
    )
    with pytest.raises(ExecutionError, match="not this plan"):
        resume_point(other, _entries(done))
    bad = tmp_path / "journal.jsonl"
    bad.write_text('{"event": "started"}\nnot json\n')
    with pytest.raises(ConfigurationFormatError, match="line 2"):
        load_journal(bad)


def test_latched_faults_refuse_a_run_until_they_are_cleared() -> None:
    clients, _, clock = _modules()
    clients["m2"].estop()  # latches ESTOP: only an explicit CLEAR_FAULTS clears it
    refused = PlanExecutor(PLAN, clients, clock=clock).run()
    assert refused.status == ExecutionStatus.FAILED and refused.steps_done == 0
    assert "latched faults: m2: <Fault.ESTOP: 2>" in (refused.error or "")
    assert [e.event for e in refused.journal] == ["started", "finished"]  # nothing moved
    clients["m2"].clear_faults()
    assert PlanExecutor(PLAN, clients, clock=clock).run().status == ExecutionStatus.SUCCEEDED
