"""The service keeps a recording and a report of every execution (the bridge's own
process writes the recording; simulated modules on real ptys)."""

from __future__ import annotations

import json
import socket
from collections.abc import Iterator
from pathlib import Path

import pytest
from fastapi.testclient import TestClient

from api.recording.reader import read_recording
from tests.service_doubles import paper_start
from tests.service_fixtures import JSON, moved_goal, service_client, wait_final
from tests.test_recording_live import _Client as LiveClient

TOKEN = "test-token-0123"
AUTH = {"Authorization": f"Bearer {TOKEN}", **JSON}


def _free_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return int(s.getsockname()[1])


@pytest.fixture
def client(tmp_path: Path) -> Iterator[TestClient]:
    with service_client(tmp_path / "db.sqlite3", token=TOKEN, foxglove_port=_free_port()) as c:
        yield c


def test_an_execution_has_a_recording_and_a_report(client: TestClient, tmp_path: Path) -> None:
    r = client.post("/plans", json={"start": paper_start(), "goal": moved_goal(3.0)})
    plan = wait_final(client, r.headers["location"], timeout_s=90.0)  # a busy machine
    assert plan["status"] == "succeeded", plan
    r = client.post("/executions", json={"plan_id": plan["id"]}, headers=AUTH)
    assert r.status_code == 202, r.text
    execution_id = r.json()["id"]
    links = r.json()["links"]
    assert links == {
        "recording": f"/executions/{execution_id}/recording",
        "report": f"/executions/{execution_id}/report",
    }
    done = wait_final(client, f"/executions/{execution_id}", timeout_s=90.0)
    assert done["status"] == "succeeded" and done["links"] == links

    r = client.get(links["recording"])
    assert r.status_code == 200
    assert r.headers["content-type"] == "application/octet-stream"
    assert 'filename="modur-' in r.headers["content-disposition"]
    assert r.headers["content-disposition"].endswith('.mcap"')
    path = tmp_path / "got.mcap"
    path.write_bytes(r.content)
    rec = read_recording(path)
    assert rec.journal == done["journal"]  # every confirmed entry, as the service shows it
    assert rec.topics["/modules/M_C/measured"][1] > 5
    assert rec.topics["/tf"][1] > 0 and rec.topics["/scene"][1] > 0

    r = client.get(links["report"])
    assert r.status_code == 200, r.text
    report = r.json()
    assert report["status"] == "succeeded" and set(report["modules"]) == {"M_P", "M_R", "M_C"}
    assert report["phases_s"]["motion"] > 0
    # M_C is the module the plan moves: tracked within 3 deg (the goal tolerance is 0.4)
    assert report["modules"]["M_C"]["AB"]["samples"] > 0
    assert all(c["peak_deg"] < 3.0 for c in report["modules"]["M_C"].values())
    png = client.get(report["links"]["figures"]["M_C"])
    assert png.status_code == 200 and png.headers["content-type"] == "image/png"
    assert png.content.startswith(b"\x89PNG")
    assert client.get(report["links"]["markdown"]).text.startswith("# Execution report")
    assert client.get(links["report"] + "/other.png").status_code == 404

    # the live view (in the bridge's process) advertises the recording's channels
    port = client.app.state.service.settings.foxglove_port  # type: ignore[attr-defined]
    live = LiveClient(port)
    assert json.loads(live.frame()[1])["op"] == "serverInfo"
    topics = {c["topic"] for c in json.loads(live.frame()[1])["channels"]}
    assert {"/tf", "/scene", "/journal", "/modules/M_C/measured"} <= topics
    live.sock.close()

    r = client.get("/executions/nope/recording")
    assert r.status_code == 404
    assert r.headers["content-type"].startswith("application/problem+json")
    assert r.json()["code"] == "not_found"
