"""``POST /motions`` against ``modur serve`` itself (a real uvicorn process, the real
planner in its worker processes): a motion is a planning job whose result is a plan."""

from __future__ import annotations

import json
import signal
import subprocess
import sys
import time
from collections.abc import Iterator
from pathlib import Path
from typing import Any

import httpx
import numpy as np
import pytest

from api.cli.configfile import read_configuration
from planner.reach import ReachProblem
from planner.reach_sampling import reachable_targets

ROOT = Path(__file__).resolve().parent.parent
START = ROOT / "examples" / "paper_transition" / "start.json"


@pytest.fixture(scope="module")
def service(tmp_path_factory: pytest.TempPathFactory) -> Iterator[httpx.Client]:
    db = tmp_path_factory.mktemp("motions") / "db.sqlite3"
    proc = subprocess.Popen(
        [sys.executable, "-m", "api.cli.main", "serve", "--port", "0", "--db", str(db)],
        cwd=ROOT,
        stdout=subprocess.PIPE,
        stderr=subprocess.PIPE,
        text=True,
    )
    try:
        assert proc.stdout is not None
        line = proc.stdout.readline()
        assert "listening on http://127.0.0.1:" in line, line
        url = line.split("listening on ", 1)[1].split()[0]
        with httpx.Client(base_url=url, timeout=30.0) as client:
            yield client
        proc.send_signal(signal.SIGTERM)
        _, err = proc.communicate(timeout=30)
        assert proc.returncode == 0, err
    finally:
        if proc.poll() is None:
            proc.kill()
            proc.communicate()


def _final(client: httpx.Client, url: str, timeout_s: float = 180.0) -> dict[str, Any]:
    deadline = time.monotonic() + timeout_s
    while True:
        body: dict[str, Any] = client.get(url).json()
        if body["status"] in ("succeeded", "failed", "cancelled") or time.monotonic() > deadline:
            return body
        time.sleep(0.1)


def _target(seed: int) -> dict[str, Any]:
    problem = ReachProblem.of(read_configuration(START), "M_C", "B")
    (t,) = reachable_targets(problem.space(), problem.end, 1, np.random.default_rng(seed))
    assert t.axis is not None
    return {"position_mm": t.position_mm.tolist(), "axis": t.axis.tolist()}


def test_a_motion_is_planned_as_a_plan_and_replays_valid(service: httpx.Client) -> None:
    start = json.loads(START.read_text())
    target = _target(seed=4)
    r = service.post("/motions", json={"start": start, "connector": "M_C.B", "target": target})
    assert r.status_code == 202, r.text
    location = r.headers["location"]
    assert location == f"/motions/{r.json()['id']}"
    done = _final(service, location)
    assert done["status"] == "succeeded", done["error"]
    assert [s["kind"] for s in done["plan"]["steps"]] == ["rotation"]
    reached = done["stats"]["reach"][0]
    assert reached["position_mm"] <= 1.0 and reached["axis_deg"] <= 1.0  # the defaults
    # the same resource as a plan: its replay is the simulator's
    assert service.get(f"/plans/{done['id']}").json()["status"] == "succeeded"
    report = service.get(f"/plans/{done['id']}/replay").json()
    assert report["ok"] is True, report


def test_an_unreachable_motion_fails_with_the_nearest_reach(service: httpx.Client) -> None:
    start = json.loads(START.read_text())
    far = {"position_mm": [3000.0, 0.0, 300.0], "axis": [1.0, 0.0, 0.0]}
    r = service.post("/motions", json={"start": start, "connector": "M_C.B", "target": far})
    assert r.status_code == 202, r.text
    done = _final(service, r.headers["location"])
    assert done["status"] == "failed"
    error = done["error"]
    assert error["code"] == "target_unreachable" and error["status"] == 422
    assert "mm beyond reach" in error["detail"] and "chain's length" in error["detail"]


def test_bad_motion_requests_are_refused_with_their_place(service: httpx.Client) -> None:
    start = json.loads(START.read_text())
    target = {"position_mm": [0.0, 0.0, 300.0], "axis": [0.0, 0.0, 1.0]}
    cases: list[tuple[dict[str, Any], str, str]] = [
        ({"connector": "M_X.B", "target": target}, "#/connector", "no module 'M_X'"),
        ({"connector": "M_P.C", "target": target}, "#/connector", "connected"),
        ({"connector": "M_C.B", "target": {**target, "axis": [0, 0, 0]}}, "#/target", "zero"),
        ({"connector": "M_C.B"}, "#/target", "either target or targets"),
    ]
    for body, pointer, words in cases:
        r = service.post("/motions", json={"start": start, **body})
        assert r.status_code == 422, r.text
        assert r.headers["content-type"].startswith("application/problem+json")
        items = r.json()["errors"]
        assert any(e["pointer"] == pointer and words in e["detail"] for e in items), items
