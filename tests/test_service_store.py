"""The service's SQLite store: schema versions, plan and execution lifecycles, recovery."""

from __future__ import annotations

import sqlite3
from pathlib import Path

import pytest

from api.service.store import SCHEMA_VERSION, Store
from topology.errors import InputError


@pytest.fixture
def store(tmp_path: Path) -> Store:
    s = Store(tmp_path / "modur.sqlite3")
    yield s
    s.close()


def _request() -> dict[str, object]:
    return {"start": {"m": 1}, "goal": {"m": 2}, "options": {"time_limit_s": 5.0, "seed": 0}}


def test_new_file_is_wal_and_versioned(tmp_path: Path) -> None:
    path = tmp_path / "sub" / "db.sqlite3"
    store = Store(path)
    assert store.schema_version() == SCHEMA_VERSION
    store.close()
    conn = sqlite3.connect(path)
    assert conn.execute("PRAGMA journal_mode").fetchone()[0] == "wal"
    conn.close()


def test_newer_schema_is_refused(tmp_path: Path) -> None:
    path = tmp_path / "db.sqlite3"
    conn = sqlite3.connect(path)
    conn.execute(f"PRAGMA user_version={SCHEMA_VERSION + 1}")
    conn.close()
    with pytest.raises(InputError, match="newer than this software"):
        Store(path)


def test_not_a_database_is_refused(tmp_path: Path) -> None:
    path = tmp_path / "db.sqlite3"
    path.write_bytes(b"this is not sqlite" * 100)
    with pytest.raises(InputError, match="not a MODUR database"):
        Store(path)


def test_plan_lifecycle_and_events(store: Store) -> None:
    plan_id = store.create_plan(_request())
    assert store.queued_plans() == [plan_id]
    row = store.start_plan(plan_id)
    assert row is not None and row["status"] == "running" and row["attempts"] == 1
    assert row["request"] == _request()
    assert store.start_plan(plan_id) is None  # not queued any more
    store.plan_progress(plan_id, {"nodes": 3})
    assert store.get_plan(plan_id)["stats"] == {"nodes": 3}  # type: ignore[index]
    assert store.finish_plan(plan_id, "succeeded", plan={"steps": []}, stats={"time_s": 1})
    assert not store.finish_plan(plan_id, "failed")  # already final
    events = store.events_after(f"plan:{plan_id}", 0)
    assert [(e.event, e.data.get("status")) for e in events] == [
        ("status", "queued"),
        ("status", "running"),
        ("progress", None),
        ("status", "succeeded"),
    ]
    assert [e.id for e in store.events_after(f"plan:{plan_id}", events[1].id)] == [
        events[2].id,
        events[3].id,
    ]


def test_recovery_requeues_running_then_fails_it(store: Store) -> None:
    queued = store.create_plan(_request())
    running = store.create_plan(_request())
    store.start_plan(running)
    requeued, failed = store.recover_plans(max_attempts=2)
    assert requeued == [queued, running] and failed == []
    assert store.get_plan(running)["status"] == "queued"  # type: ignore[index]
    store.start_plan(running)  # second attempt, and the process dies again
    requeued, failed = store.recover_plans(max_attempts=2)
    assert failed == [running]
    row = store.get_plan(running)
    assert row is not None and row["status"] == "failed"
    assert row["error"]["code"] == "interrupted"
    assert "restart" in row["error"]["detail"]


def test_recovery_finishes_a_pending_cancel(store: Store) -> None:
    plan_id = store.create_plan(_request())
    store.start_plan(plan_id)
    store.request_cancel(plan_id)
    store.recover_plans(max_attempts=2)
    assert store.get_plan(plan_id)["status"] == "cancelled"  # type: ignore[index]


def test_a_cancel_requested_plan_is_not_started(store: Store) -> None:
    plan_id = store.create_plan(_request())
    store.request_cancel(plan_id)
    assert store.start_plan(plan_id) is None


def test_journal_counts_succeeded_steps(store: Store) -> None:
    plan_id = store.create_plan(_request())
    execution_id = store.create_execution(plan_id, ["m1"], steps_total=2)
    assert store.set_execution_status(execution_id, "running")
    assert store.journal_append(execution_id, {"event": "step_started", "step": 0}) == 0
    assert store.journal_append(execution_id, {"event": "step_succeeded", "step": 0}) == 1
    row = store.get_execution(execution_id)
    assert row is not None
    assert row["steps_done"] == 1 and row["last_confirmed_step"] == 0
    assert [e["event"] for e in row["journal"]] == ["step_started", "step_succeeded"]
    assert store.set_execution_status(execution_id, "succeeded")
    assert not store.set_execution_status(execution_id, "failed")
    assert store.active_executions() == []


def test_idempotency_records(store: Store) -> None:
    assert store.idempotency_begin("k1", "fp") is None
    pending = store.idempotency_begin("k1", "fp")
    assert pending is not None and pending.state == "pending"
    store.idempotency_finish("k1", 202, {"location": "/plans/x"}, b"{}")
    done = store.idempotency_begin("k1", "fp")
    assert done is not None and done.state == "done" and done.status == 202
    assert done.headers == {"location": "/plans/x"} and done.body == b"{}"
    assert store.idempotency_begin("k2", "fp") is None
    assert store.idempotency_clear_pending() == 1
    assert store.idempotency_begin("k2", "other") is None  # the stale claim is gone


def test_robot_values_survive_reopening(tmp_path: Path) -> None:
    path = tmp_path / "db.sqlite3"
    store = Store(path)
    store.set_robot_value("slg_deg", {"m1": [100.0] * 6})
    store.set_robot_value("slg_deg", {"m1": [101.0] * 6})
    store.close()
    again = Store(path)
    assert again.robot_value("slg_deg") == {"m1": [101.0] * 6}
    assert again.robot_value("missing") is None
    again.close()
