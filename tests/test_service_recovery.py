"""After an interruption: a robot state the service accepts and plans from, explicit
fault clearing, and resuming the execution (the paper's plan on simulated modules)."""

from __future__ import annotations

import copy
import random
import time
from collections.abc import Iterator
from pathlib import Path
from typing import Any

import numpy as np
import pytest
from fastapi.testclient import TestClient

from api.service import core
from api.service.robot_state import plan_states, snap_measured
from kinematics.module import slg_to_pose
from tests.service_doubles import golden_plan
from tests.service_fixtures import JSON, service_client, wait_final

TOKEN = "test-token-0123"
AUTH = {"Authorization": f"Bearer {TOKEN}", **JSON}
TOLERANCE_DEG = 3.0  # the service's default start tolerance


@pytest.fixture
def client(tmp_path: Path) -> Iterator[TestClient]:
    with service_client(tmp_path / "db.sqlite3", token=TOKEN) as c:
        yield c


def _stored_plan(client: TestClient, plan: dict[str, Any]) -> str:
    store = client.app.state.service.store  # type: ignore[attr-defined]
    plan_id = store.create_plan({"start": plan["start"], "goal": plan["goal"], "options": {}})
    store.start_plan(plan_id)
    store.finish_plan(plan_id, "succeeded", plan=plan, stats=plan["stats"])
    return str(plan_id)


def _wait_for_entry(client: TestClient, location: str, event: str) -> None:
    deadline = time.monotonic() + 90
    while time.monotonic() < deadline:
        body = client.get(location).json()
        if any(e["event"] == event for e in body["journal"]):
            return
        assert body["status"] in ("queued", "running"), body
        time.sleep(0.05)
    raise AssertionError(f"no {event} within 90 s")


def test_measured_states_near_a_plan_state_snap_onto_it() -> None:
    plan = golden_plan()
    states = plan_states(plan)
    assert len(states) == 1 + len(plan["steps"][0]["waypoints"])
    rng = random.Random(4)
    last = states[-1]
    # a second of sensor noise and compliance around the end of the motion; one angle
    # that the plan has on its 60-deg limit reads below it
    measured = {m: [a + rng.uniform(-1.0, 1.0) for a in v] for m, v in last.items()}
    measured["M_P"][1] = 59.9
    raw = core.with_slg(plan["start"], measured)
    assert not core.check_configuration(raw).valid  # as measured: rejected
    snapped, on_plan = snap_measured(measured, states, TOLERANCE_DEG, preferred=last)
    assert on_plan and snapped == last  # where the journal confirmed the motion's end
    assert core.check_configuration(core.with_slg(plan["start"], snapped)).valid
    nearest, on_plan = snap_measured(measured, states, TOLERANCE_DEG)  # a motion cut short
    assert on_plan and nearest in states[-6:]
    assert core.check_configuration(core.with_slg(plan["start"], nearest)).valid
    # far from every plan state: the measurement, limits within the tolerance clamped
    moved = copy.deepcopy(measured)
    moved["M_C"][0] += 10.0
    kept, on_plan = snap_measured(moved, states, TOLERANCE_DEG)
    assert not on_plan and kept["M_P"][1] >= 60.0  # on (or inside) its limit
    for module_id in ("M_P", "M_R"):  # each module's nearest shape, near the reading
        angles = kept[module_id]
        assert max(abs(a - b) for a, b in zip(angles, moved[module_id], strict=True)) < 3.0
        _, residual = slg_to_pose(np.radians(angles))
        assert np.degrees(residual) < 1e-6  # one shape: what the validator asks
    assert kept["M_C"] == moved["M_C"]  # 10 deg off: no shape within the tolerance


def test_interrupted_mid_lock_the_robot_can_be_validated_planned_and_resumed(
    client: TestClient,
) -> None:
    plan = golden_plan()
    location = client.post(
        "/executions", json={"plan_id": _stored_plan(client, plan)}, headers=AUTH
    ).headers["location"]
    _wait_for_entry(client, location, "lock_started")
    assert client.post("/estop", headers=AUTH).status_code == 200
    first = wait_final(client, location, timeout_s=30)
    assert first["status"] == "aborted"
    events = [e["event"] for e in first["journal"]]
    assert "lock_started" in events and "locked" not in events
    finished = first["journal"][-1]
    assert finished["event"] == "finished" and sorted(finished["slg_deg"]) == ["M_C", "M_P", "M_R"]
    assert finished["connectors"]["M_C"]["C"] in ("aborted", "thrust", "rotate", "hold")

    # the robot as the service shows it: valid, and a plan can start from it
    robot = client.get("/robot").json()
    config = robot["configuration"]
    check = client.post("/configurations/validate", json=config).json()
    assert check["valid"], check["errors"]
    planned = client.post("/plans", json={"start": config, "goal": plan["start"]})
    assert planned.status_code == 202, planned.text
    assert wait_final(client, planned.headers["location"])["status"] == "succeeded"

    # the stop is latched: resuming waits for the operator's clearing
    execution_id = first["id"]
    refused = client.post("/executions", json={"resume": execution_id}, headers=AUTH)
    assert refused.status_code == 409 and refused.json()["code"] == "faults_latched"
    assert client.post("/robot/clear-faults", json={}, headers=AUTH).status_code == 200
    resumed = client.post("/executions", json={"resume": execution_id}, headers=AUTH)
    assert resumed.status_code == 202, resumed.text
    done = wait_final(client, resumed.headers["location"], timeout_s=60)
    assert done["status"] == "succeeded", done["error"]
    assert done["steps_done"] == 1 and done["plan_id"] == first["plan_id"]
    events = [e["event"] for e in done["journal"]]
    assert events[:2] == ["started", "resumed"]
    assert "motion_done" not in events  # confirmed before the stop: not run again
    assert events[2:-1] == [
        "step_started",
        "lock_started",
        "locked",
        "connected",
        "release_started",
        "released",
        "step_succeeded",
    ]
    assert done["journal"][1]["from"] == execution_id
    again = client.post("/executions", json={"resume": done["id"]}, headers=AUTH)
    assert again.status_code == 409 and again.json()["code"] == "execution_not_resumable"

    # after the transition: the goal's topology, and still a valid configuration
    config = client.get("/robot").json()["configuration"]
    assert client.post("/configurations/validate", json=config).json()["valid"]
    locked = {
        frozenset((e["a"].get("module"), e["b"].get("module"))): e["locked"]
        for e in config["connections"]
    }
    assert locked[frozenset(("M_C", "M_R"))] and not locked[frozenset(("M_P", "M_C"))]
