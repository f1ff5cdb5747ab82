"""The service on the project's own core: the real planner plans the paper's
transition, the simulator replays it, the preview renders, the simulated robot runs
it; and ``modur serve`` itself starts with the paper's example modules."""

from __future__ import annotations

import json
import signal
import subprocess
import sys
from collections.abc import Iterator
from pathlib import Path
from typing import Any

import httpx
import pytest
from fastapi.testclient import TestClient

from api.service import ServiceSettings, create_app
from api.service.core import EXAMPLES, topology_differences
from tests.service_fixtures import BASE_URL, wait_final

ROOT = Path(__file__).resolve().parent.parent


def _example(name: str) -> dict[str, Any]:
    data: dict[str, Any] = json.loads((EXAMPLES / f"{name}.json").read_text())
    return data


@pytest.fixture(scope="module")
def client(tmp_path_factory: pytest.TempPathFactory) -> Iterator[TestClient]:
    db = tmp_path_factory.mktemp("real") / "db.sqlite3"
    with TestClient(
        create_app(ServiceSettings(db_path=db)), base_url=BASE_URL, raise_server_exceptions=False
    ) as c:
        yield c


def test_the_paper_transition_end_to_end(client: TestClient) -> None:
    start, goal = _example("start"), _example("goal")
    robot = client.get("/robot").json()
    assert robot["configuration"]["connections"] == start["connections"]  # the example robot
    r = client.post("/plans", json={"start": start, "goal": goal, "seed": 1})
    assert r.status_code == 202
    done = wait_final(client, r.headers["location"], timeout_s=120.0)
    assert done["status"] == "succeeded", done["error"]
    kinds = [s["kind"] for s in done["plan"]["steps"]]
    assert "transition" in kinds and done["stats"]["transitions"] == 1
    report = client.get(r.headers["location"] + "/replay").json()
    assert report["ok"] is True, report
    html = client.get(r.headers["location"] + "/preview").text
    assert html.lower().startswith("<!doctype html") and "<script" in html
    assert (
        "http://" not in html.split("<body", 1)[1] and "https://" not in html.split("<body", 1)[1]
    )
    e = client.post("/executions", json={"plan_id": done["id"]})
    assert e.status_code == 202, e.text
    finished = wait_final(client, e.headers["location"], timeout_s=120.0)
    assert finished["status"] == "succeeded", finished["error"]
    assert finished["steps_done"] == len(kinds)
    now = client.get("/robot").json()["configuration"]
    assert topology_differences(now, {**goal, "modules": now["modules"]}) == []
    # the journal moved the robot's topology on: the old start no longer matches it
    again = client.post("/executions", json={"plan_id": done["id"]})
    assert again.status_code == 409 and again.json()["code"] == "start_state_mismatch"
    assert "topology" in again.json()["detail"]


def test_bad_options_are_refused_before_planning(client: TestClient) -> None:
    r = client.post(
        "/plans",
        json={"start": _example("start"), "goal": _example("goal"), "ompl_planner": "Nope"},
    )
    assert r.status_code == 422
    assert r.json()["errors"][0]["pointer"] == "#/ompl_planner"


def test_modur_serve_starts_the_paper_example(tmp_path: Path) -> None:
    proc = subprocess.Popen(
        [sys.executable, "-m", "api.cli.main", "serve", "--port", "0", "--db", str(tmp_path / "d")],
        cwd=ROOT,
        stdout=subprocess.PIPE,
        stderr=subprocess.PIPE,
        text=True,
    )
    try:
        assert proc.stdout is not None
        line = proc.stdout.readline()
        assert line.startswith("modur serve: listening on http://127.0.0.1:"), line
        url = line.split("listening on ", 1)[1].split()[0]
        health = httpx.get(url + "/health", timeout=10).json()
        assert health["robot"] == "simulated" and health["modules"] == ["M_C", "M_P", "M_R"]
        proc.send_signal(signal.SIGTERM)
        _, err = proc.communicate(timeout=20)
        assert proc.returncode == 0, err
        assert err.strip() == "", err  # no log noise, no OMPL or nanobind reports
    finally:
        if proc.poll() is None:
            proc.kill()
