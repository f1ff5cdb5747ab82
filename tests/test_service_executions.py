"""Executions over the HTTP API on simulated modules (real ptys, the bridge's executor)."""

from __future__ import annotations

import threading
import time
from collections.abc import Iterator
from pathlib import Path
from typing import Any

import pytest
from fastapi.testclient import TestClient

from tests.service_doubles import golden_plan, paper_start
from tests.service_fixtures import JSON, moved_goal, service_client, wait_final, wait_status

TOKEN = "test-token-0123"
AUTH = {"Authorization": f"Bearer {TOKEN}", **JSON}


@pytest.fixture
def client(tmp_path: Path) -> Iterator[TestClient]:
    with service_client(tmp_path / "db.sqlite3", token=TOKEN) as c:
        yield c


def _plan(client: TestClient, start: dict[str, Any], goal: dict[str, Any]) -> str:
    r = client.post("/plans", json={"start": start, "goal": goal})
    done = wait_final(client, r.headers["location"])
    assert done["status"] == "succeeded", done
    return str(done["id"])


def _execute(client: TestClient, plan_id: str) -> str:
    r = client.post("/executions", json={"plan_id": plan_id}, headers=AUTH)
    assert r.status_code == 202, r.text
    assert r.headers["location"] == f"/executions/{r.json()['id']}"
    return str(r.headers["location"])


def _stored_plan(client: TestClient, plan: dict[str, Any]) -> str:
    """A succeeded plan put straight into the store (a hand-built, replay-checked plan)."""
    store = client.app.state.service.store  # type: ignore[attr-defined]
    plan_id = store.create_plan({"start": plan["start"], "goal": plan["goal"], "options": {}})
    store.start_plan(plan_id)
    store.finish_plan(plan_id, "succeeded", plan=plan, stats=plan["stats"])
    return str(plan_id)


def test_execution_moves_the_robot_and_journals_every_step(client: TestClient) -> None:
    goal = moved_goal(3.0)
    location = _execute(client, _plan(client, paper_start(), goal))
    done = wait_final(client, location)
    assert done["status"] == "succeeded" and done["error"] is None
    assert done["steps_total"] == 1 and done["steps_done"] == 1 and done["last_confirmed_step"] == 0
    events = [e["event"] for e in done["journal"]]
    assert events[:2] == ["started", "start_checked"] and events[-1] == "finished"
    assert "step_succeeded" in events
    robot = client.get("/robot").json()
    measured = robot["modules"]["M_C"]["slg_deg"]
    want = next(m["slg_deg"] for m in goal["modules"] if m["id"] == "M_C")
    assert max(abs(a - b) for a, b in zip(measured, want, strict=True)) < 1.5
    assert robot["last_execution"] == done["id"]
    # the configuration's joint states: the plan's state the measurement is within
    # the start tolerance of (its goal here), not the noisy measurement itself
    shown = robot["configuration"]["modules"][2]["slg_deg"]
    assert max(abs(a - b) for a, b in zip(shown, want, strict=True)) < 1e-3


@pytest.mark.slow
def test_a_transition_changes_the_robots_topology(client: TestClient) -> None:
    plan = golden_plan()
    done = wait_final(client, _execute(client, _stored_plan(client, plan)), timeout_s=60.0)
    assert done["status"] == "succeeded", done["error"]
    assert [e["event"] for e in done["journal"] if e["event"] in ("connected", "released")] == [
        "connected",
        "released",
    ]
    connections = client.get("/robot").json()["configuration"]["connections"]
    state = {
        frozenset(f"{e['module']}.{e['connector']}" for e in (c["a"], c["b"]) if "module" in e): c[
            "locked"
        ]
        for c in connections
    }
    assert state[frozenset({"M_C.C", "M_R.B"})] is True
    assert state.get(frozenset({"M_P.C", "M_C.D"})) is not True
    # the old start no longer matches the robot: executing it again is refused
    again = client.post("/executions", json={"plan_id": _stored_plan(client, plan)}, headers=AUTH)
    assert again.status_code == 409 and again.json()["code"] == "start_state_mismatch"


def test_start_state_mismatch_moves_nothing(client: TestClient) -> None:
    # a valid start, but not where the robot is: M_C's connector C 10 deg higher
    start, goal = moved_goal(10.0), moved_goal(12.0)
    before = client.get("/robot").json()["modules"]["M_C"]["slg_deg"]
    r = client.post("/executions", json={"plan_id": _plan(client, start, goal)}, headers=AUTH)
    assert r.status_code == 409 and r.headers["content-type"] == "application/problem+json"
    body = r.json()
    assert body["code"] == "start_state_mismatch"
    pointers = {e["pointer"] for e in body["errors"]}
    # connector C hangs on SLG_AC, SLG_BC and SLG_CD: the ones that differ
    assert pointers and pointers <= {f"#/modules/M_C/slg_deg/{k}" for k in (1, 3, 5)}
    assert all("M_C SLG_" in e["detail"] and "tolerance" in e["detail"] for e in body["errors"])
    time.sleep(0.3)
    after = client.get("/robot").json()["modules"]["M_C"]["slg_deg"]
    assert max(abs(a - b) for a, b in zip(before, after, strict=True)) < 0.5


def test_one_execution_at_a_time_per_module(client: TestClient) -> None:
    plan_id = _plan(client, paper_start(), moved_goal(20.0))
    location = _execute(client, plan_id)
    second = client.post("/executions", json={"plan_id": plan_id}, headers=AUTH)
    assert second.status_code == 409 and second.json()["code"] == "module_busy"
    assert "M_C" in second.json()["detail"]
    assert wait_final(client, location, timeout_s=30.0)["status"] == "succeeded"


def test_abort_stops_the_motors(client: TestClient) -> None:
    location = _execute(client, _plan(client, paper_start(), moved_goal(20.0)))
    wait_status(client, location, "running")
    time.sleep(0.3)
    r = client.post(location + "/abort", headers=AUTH)
    assert r.status_code in (200, 202) and r.json()["status"] in ("running", "aborted")
    done = wait_final(client, location)
    assert done["status"] == "aborted" and done["steps_done"] == 0
    first = client.get("/robot").json()["modules"]["M_C"]["slg_deg"]
    time.sleep(0.5)
    second = client.get("/robot").json()["modules"]["M_C"]["slg_deg"]
    assert max(abs(a - b) for a, b in zip(first, second, strict=True)) < 0.5  # nothing moves
    finished = client.post(location + "/abort", headers=AUTH)
    assert finished.status_code == 200 and finished.json()["status"] == "aborted"


def test_estop_stops_everything(client: TestClient) -> None:
    location = _execute(client, _plan(client, paper_start(), moved_goal(20.0)))
    wait_status(client, location, "running")
    r = client.post("/estop", headers=AUTH)
    assert r.status_code == 200
    body = r.json()
    assert body["stopped"] == ["M_C", "M_P", "M_R"] and body["failed"] == {}, body
    assert [location.rsplit("/", 1)[1]] == body["aborted_executions"]
    assert wait_final(client, location)["status"] == "aborted"
    # the devices latched the stop: nothing runs until the operator clears it
    robot = client.get("/robot").json()
    # (a loaded machine may also starve the keepalive past the dead-man: DEADMAN too)
    assert "ESTOP" in robot["modules"]["M_C"]["faults"]
    plan_id = _plan(client, robot["configuration"], moved_goal(3.0))
    refused = client.post("/executions", json={"plan_id": plan_id}, headers=AUTH)
    assert refused.status_code == 409 and refused.json()["code"] == "faults_latched"
    assert "module M_C: latched " in refused.json()["detail"]
    assert refused.json()["errors"][0]["pointer"] == "#/modules/M_C"
    cleared = client.post("/robot/clear-faults", json={"modules": ["M_C"]}, headers=AUTH)
    assert cleared.status_code == 200, cleared.text
    done_c = cleared.json()["modules"]["M_C"]
    assert "ESTOP" in done_c["cleared"] and done_c["remaining"] == [] and done_c["error"] is None
    still = client.post("/executions", json={"plan_id": plan_id}, headers=AUTH).json()
    assert still["code"] == "faults_latched" and "M_C" not in still["detail"]  # M_P, M_R
    assert client.post("/robot/clear-faults", json={}, headers=AUTH).status_code == 200  # all
    robot = client.get("/robot").json()
    assert [len(c["modules"]) for c in robot["fault_clearings"]] == [1, 3]  # journalled
    assert all(not m["faults"] for m in robot["modules"].values())
    done = wait_final(client, _execute(client, plan_id))
    assert done["status"] == "succeeded", done["error"]
    unknown = client.post("/robot/clear-faults", json={"modules": ["M_X"]}, headers=AUTH)
    assert unknown.status_code == 409 and unknown.json()["code"] == "unknown_module"
    assert unknown.headers["content-type"] == "application/problem+json"


def test_concurrent_robot_reads_all_succeed(client: TestClient) -> None:
    results: list[dict[str, Any]] = []

    def read() -> None:
        for _ in range(5):
            results.append(client.get("/robot").json())

    threads = [threading.Thread(target=read) for _ in range(6)]
    for thread in threads:
        thread.start()
    for thread in threads:
        thread.join()
    assert len(results) == 30
    assert all(m["ok"] for r in results for m in r["modules"].values())


def test_an_emergency_stop_is_never_replayed(client: TestClient) -> None:
    headers = {**AUTH, "Idempotency-Key": "stop-1"}
    first = client.post("/estop", headers=headers)
    second = client.post("/estop", headers=headers)
    assert first.status_code == second.status_code == 200
    assert "idempotent-replayed" not in second.headers
    assert client.post("/robot/clear-faults", json={}, headers=AUTH).status_code == 200
    plan_id = _plan(client, paper_start(), moved_goal(3.0))
    keyed = {**AUTH, "Idempotency-Key": "run-once"}
    r1 = client.post("/executions", json={"plan_id": plan_id}, headers=keyed)
    r2 = client.post("/executions", json={"plan_id": plan_id}, headers=keyed)
    assert r1.status_code == r2.status_code == 202
    assert r1.json()["id"] == r2.json()["id"] and r2.headers["idempotent-replayed"] == "true"
    assert wait_final(client, r1.headers["location"])["status"] == "succeeded"


def test_robot_routes_need_the_token(client: TestClient) -> None:
    plan_id = _plan(client, paper_start(), moved_goal(3.0))
    for headers in ({}, {"Authorization": "Bearer wrong-token"}, {"Authorization": "Basic eA=="}):
        for path, body in (
            ("/executions", {"plan_id": plan_id}),
            ("/estop", None),
            ("/robot/clear-faults", None),
        ):
            r = client.post(path, json=body, headers={**headers, **JSON})
            assert r.status_code == 401, (path, headers)
            assert r.json()["code"] == "unauthorized"
            assert r.headers["www-authenticate"].startswith("Bearer")
    assert client.post("/executions/exec_x/abort", headers=JSON).status_code == 401
    assert client.get("/robot").status_code == 200  # reading is open


def test_execution_of_an_unfinished_or_unknown_plan(client: TestClient) -> None:
    r = client.post("/executions", json={"plan_id": "plan_nope"}, headers=AUTH)
    assert r.status_code == 404 and r.json()["code"] == "not_found"
    location = client.post(
        "/plans", json={"start": paper_start(), "goal": moved_goal(), "max_expansions": 100_000}
    ).headers["location"]
    r = client.post("/executions", json={"plan_id": location.rsplit("/", 1)[1]}, headers=AUTH)
    assert r.status_code == 409 and r.json()["code"] == "plan_not_succeeded"
    client.post(location + "/cancel", headers=JSON)


def test_execution_events(client: TestClient) -> None:
    location = _execute(client, _plan(client, paper_start(), moved_goal(3.0)))
    with client.stream("GET", location + "/events") as r:
        text = "".join(r.iter_text())
    names = [line.split(": ", 1)[1] for line in text.splitlines() if line.startswith("event: ")]
    assert names[0] == "status" and "journal" in names and names[-1] == "status"
    assert '"status":"succeeded"' in text.rsplit("event: status", 1)[1]
