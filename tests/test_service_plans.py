"""The HTTP API for configurations and planning jobs (TestClient, real store and pool)."""

from __future__ import annotations

import json
import threading
import time
from collections.abc import Iterator
from typing import Any

import pytest
from fastapi.testclient import TestClient

from tests.service_doubles import SEED_BUG, SEED_CRASH, SEED_NO_PLAN, paper_start
from tests.service_fixtures import (
    JSON,
    plan_request,
    service_client,
    wait_final,
    wait_status,
)

PROBLEM = "application/problem+json"


@pytest.fixture(scope="module")
def client(tmp_path_factory: pytest.TempPathFactory) -> Iterator[TestClient]:
    with service_client(tmp_path_factory.mktemp("svc") / "db.sqlite3", max_attempts=2) as c:
        yield c


def _problem(response: object, status: int, code: str) -> dict[str, object]:
    assert response.status_code == status, response.text  # type: ignore[attr-defined]
    assert response.headers["content-type"] == PROBLEM  # type: ignore[attr-defined]
    body: dict[str, object] = response.json()  # type: ignore[attr-defined]
    assert body["status"] == status and body["code"] == code
    assert {"type", "title", "detail"} <= body.keys()
    return body


def test_configuration_store_and_fetch(client: TestClient) -> None:
    r = client.post("/configurations", json=paper_start())
    assert r.status_code == 201
    body = r.json()
    assert r.headers["location"] == f"/configurations/{body['id']}"
    assert body["key"].startswith("t1-")
    again = client.get(r.headers["location"])
    assert again.status_code == 200 and again.json()["configuration"] == body["configuration"]


def test_invalid_configuration_is_422_with_every_place(client: TestClient) -> None:
    doc = paper_start()
    doc["connections"][3]["deflection_deg"] = 30
    doc["connections"][2]["b"]["module"] = "ghost"
    body = _problem(client.post("/configurations", json=doc), 422, "validation_error")
    found = {(e["pointer"], e["code"]) for e in body["errors"]}  # type: ignore[attr-defined]
    assert {
        ("#/connections/3/deflection_deg", "bad_deflection"),
        ("#/connections/2/b", "unknown_module"),
    } <= found


def test_validate_reports_without_storing(client: TestClient) -> None:
    ok = client.post("/configurations/validate", json=paper_start()).json()
    assert ok == {"valid": True, "key": ok["key"], "errors": []}
    doc = paper_start()
    doc["modules"][0]["slg_deg"] = "wide"
    bad = client.post("/configurations/validate", json=doc).json()
    assert bad["valid"] is False and bad["errors"][0]["path"] == "$.modules[0].slg_deg"


def test_unknown_ids_and_routes_are_404_problems(client: TestClient) -> None:
    _problem(client.get("/configurations/cfg_nope"), 404, "not_found")
    _problem(client.get("/plans/plan_nope"), 404, "not_found")
    _problem(client.get("/executions/exec_nope"), 404, "not_found")
    _problem(client.get("/nowhere"), 404, "not_found")
    _problem(client.delete("/plans/x"), 405, "method_not_allowed")


def test_malformed_bodies_are_4xx_problems(client: TestClient) -> None:
    r = client.post("/plans", content=b"{not json", headers={"content-type": "application/json"})
    _problem(r, 400, "malformed_request")
    body = _problem(client.post("/plans", json={"start": 1, "goal": "x"}), 422, "validation_error")
    assert any(e["pointer"] == "#/start" for e in body["errors"])  # type: ignore[attr-defined]
    extra = _problem(
        client.post("/plans", json={**plan_request(), "colour": "red"}), 422, "validation_error"
    )
    assert any(e["pointer"] == "#/colour" for e in extra["errors"])  # type: ignore[attr-defined]
    _problem(client.post("/plans", json=plan_request(time_limit_s=-1)), 422, "validation_error")
    strict = _problem(
        client.post("/plans", json=plan_request(shorten="no")), 422, "validation_error"
    )
    assert any(e["pointer"] == "#/shorten" for e in strict["errors"])  # type: ignore[attr-defined]
    _problem(client.post("/plans", json=plan_request(time_limit_s=1e9)), 422, "validation_error")


def test_oversized_bodies_are_413(client: TestClient) -> None:
    big = b'{"start": "' + b"x" * (5 * 1024 * 1024) + b'"}'
    r = client.post("/plans", content=big, headers={"content-type": "application/json"})
    _problem(r, 413, "payload_too_large")


def test_plan_names_the_bad_start_or_goal(client: TestClient) -> None:
    goal = paper_start()
    goal["connections"][0]["deflection_deg"] = 45
    r = client.post("/plans", json={"start": "cfg_missing", "goal": goal})
    body = _problem(r, 422, "validation_error")
    found = {(e["pointer"], e.get("code")) for e in body["errors"]}  # type: ignore[attr-defined]
    assert found == {("#/start", None), ("#/goal/connections/0/deflection_deg", "bad_deflection")}


def test_plan_lifecycle(client: TestClient) -> None:
    r = client.post("/plans", json=plan_request(max_expansions=5, seed=3))
    assert r.status_code == 202
    location = r.headers["location"]
    assert location == f"/plans/{r.json()['id']}" and r.json()["status"] in ("queued", "running")
    done = wait_final(client, location)
    assert done["status"] == "succeeded" and done["error"] is None
    assert done["plan"]["version"] == 1 and done["plan"]["seed"] == 3
    assert done["plan"]["steps"][0]["kind"] == "rotation"
    assert done["stats"]["nodes_expanded"] == 5 and "time_s" in done["stats"]
    assert set(done) >= {"id", "status", "plan", "error", "stats"}
    report = client.get(location + "/replay")
    assert report.status_code == 200 and report.json()["ok"] is True
    # every step's margins: the nearest bodies (which pair), each constraint, the peak rate
    margins = [s["margins"] for s in report.json()["steps"]]
    assert margins and all(set(m) == {"bodies", "base", "constraints", "slg_rate"} for m in margins)
    assert all(m["constraints"]["edge_range"]["margin_deg"] >= -0.05 for m in margins)
    preview = client.get(location + "/preview")
    assert preview.status_code == 200 and preview.headers["content-type"].startswith("text/html")
    assert "margins" in preview.text


def test_plan_by_stored_configuration_ids(client: TestClient) -> None:
    start = client.post("/configurations", json=paper_start()).json()["id"]
    goal = client.post("/configurations", json=plan_request()["goal"]).json()["id"]
    done = wait_final(
        client, client.post("/plans", json={"start": start, "goal": goal}).headers["location"]
    )
    assert done["status"] == "succeeded"


@pytest.mark.parametrize(
    ("seed", "code"),
    [(SEED_NO_PLAN, "no_plan"), (SEED_BUG, "internal_error")],
)
def test_failed_plans_say_why(client: TestClient, seed: int, code: str) -> None:
    location = client.post("/plans", json=plan_request(seed=seed)).headers["location"]
    done = wait_final(client, location)
    assert done["status"] == "failed" and done["plan"] is None
    assert done["error"]["code"] == code and done["error"]["detail"]
    _problem(client.get(location + "/replay"), 409, "plan_not_succeeded")


def test_invalid_problem_is_a_failed_plan(client: TestClient) -> None:
    goal = paper_start()
    goal["modules"] = goal["modules"][:2]
    goal["connections"] = [c for c in goal["connections"] if "M_C" not in json.dumps(c)]
    done = wait_final(
        client,
        client.post("/plans", json={"start": paper_start(), "goal": goal}).headers["location"],
    )
    assert done["status"] == "failed" and done["error"]["code"] == "invalid_problem"


def test_cancel_stops_a_running_planner(client: TestClient) -> None:
    location = client.post("/plans", json=plan_request(max_expansions=100_000)).headers["location"]
    wait_status(client, location, "running")
    # cancel a planner that is seen working (its first progress report stored), not one
    # still loading: on a busy machine the report can come a few seconds after "running"
    deadline = time.monotonic() + 30
    while "nodes_expanded" not in client.get(location).json()["stats"]:
        assert time.monotonic() < deadline, "no progress report within 30 s"
        time.sleep(0.05)
    r = client.post(location + "/cancel", headers=JSON)
    assert r.status_code in (200, 202) and r.json()["cancel_requested"] is True
    done = wait_final(client, location, timeout_s=5.0)
    assert done["status"] == "cancelled"
    assert done["stats"]["nodes_expanded"] < 100_000
    assert (
        client.post(location + "/cancel", headers=JSON).status_code == 200
    )  # cancelling again is fine


def test_cancel_of_a_queued_plan_is_immediate(client: TestClient) -> None:
    blocker = client.post("/plans", json=plan_request(max_expansions=100_000)).headers["location"]
    wait_status(client, blocker, "running")
    queued = client.post("/plans", json=plan_request()).headers["location"]
    r = client.post(queued + "/cancel", headers=JSON)
    assert r.status_code == 200 and r.json()["status"] == "cancelled"
    assert client.get(queued).json()["status"] == "cancelled"
    client.post(blocker + "/cancel", headers=JSON)
    assert wait_final(client, blocker)["status"] == "cancelled"


def test_health_counts_follow_the_queue(client: TestClient) -> None:
    def planning() -> dict[str, int]:
        counts: dict[str, int] = client.get("/health").json()["planning"]
        return counts

    blocker = client.post("/plans", json=plan_request(max_expansions=100_000)).headers["location"]
    wait_status(client, blocker, "running")  # the one worker is busy: the queue stands still
    before = planning()
    assert before["running"] == 1
    queued = client.post("/plans", json=plan_request()).headers["location"]
    assert planning() == {**before, "queued": before["queued"] + 1}
    client.post(queued + "/cancel", headers=JSON)
    assert planning() == before
    client.post(blocker + "/cancel", headers=JSON)
    assert wait_final(client, blocker)["status"] == "cancelled"
    deadline = time.monotonic() + 20
    while planning()["running"] != 0:  # the slot may be given back just after the status
        assert time.monotonic() < deadline, "the cancelled plan still counted as running"
        time.sleep(0.05)


def test_cancel_of_a_finished_plan_is_409(client: TestClient) -> None:
    location = client.post("/plans", json=plan_request()).headers["location"]
    wait_final(client, location)
    _problem(client.post(location + "/cancel", headers=JSON), 409, "plan_finished")


def test_time_limit_stops_the_planner(client: TestClient) -> None:
    # The trivial planner ignores time_limit_s: the worker's hard deadline stops it.
    r = client.post("/plans", json=plan_request(max_expansions=100_000, time_limit_s=0.2))
    done = wait_final(client, r.headers["location"], timeout_s=10.0)
    assert done["status"] == "failed" and done["error"]["code"] == "planning_timeout"


def test_a_crashed_worker_is_retried_then_failed(client: TestClient) -> None:
    location = client.post("/plans", json=plan_request(seed=SEED_CRASH)).headers["location"]
    done = wait_final(client, location, timeout_s=30.0)
    assert done["status"] == "failed" and done["attempts"] == 2
    assert "planning process died" in done["error"]["detail"]
    # the pool is back: the next plan runs
    assert (
        wait_final(client, client.post("/plans", json=plan_request()).headers["location"])["status"]
        == "succeeded"
    )


def _events(text: str) -> list[tuple[str, dict[str, object], int]]:
    out = []
    for block in text.split("\n\n"):
        fields = dict(
            line.split(": ", 1)
            for line in block.splitlines()
            if ": " in line and not line.startswith(":")
        )
        if "event" in fields:
            out.append((fields["event"], json.loads(fields["data"]), int(fields["id"])))
    return out


def test_plan_events_stream_until_final(client: TestClient) -> None:
    location = client.post("/plans", json=plan_request(max_expansions=60)).headers["location"]
    with client.stream("GET", location + "/events") as r:
        assert r.headers["content-type"].startswith("text/event-stream")
        text = "".join(r.iter_text())
    events = _events(text)
    names = [e[0] for e in events]
    assert names[0] == "status" and events[0][1]["status"] == "queued"
    assert "progress" in names
    assert events[-1][0] == "status" and events[-1][1]["status"] == "succeeded"
    ids = [e[2] for e in events]
    assert ids == sorted(ids)
    # resuming after the second event replays the rest, and only the rest
    resumed = client.get(location + "/events", headers={"Last-Event-ID": str(ids[1])}).text
    assert [e[2] for e in _events(resumed)] == ids[2:]
    _problem(
        client.get(location + "/events", headers={"Last-Event-ID": "x"}), 400, "malformed_request"
    )


def test_idempotency_key_replays_the_first_answer(client: TestClient) -> None:
    headers = {"Idempotency-Key": "plan-once-1"}
    first = client.post("/plans", json=plan_request(seed=11), headers=headers)
    second = client.post("/plans", json=plan_request(seed=11), headers=headers)
    assert first.status_code == second.status_code == 202
    assert first.json()["id"] == second.json()["id"]
    assert second.headers["location"] == first.headers["location"]
    assert second.headers["idempotent-replayed"] == "true"
    other = client.post("/plans", json=plan_request(seed=12), headers=headers)
    _problem(other, 422, "idempotency_key_reused")
    # an error leaves no record: the same key may be used again
    bad = {"Idempotency-Key": "fails-first"}
    _problem(client.post("/plans", json={"start": 1}, headers=bad), 422, "validation_error")
    assert client.post("/plans", json=plan_request(), headers=bad).status_code == 202


def test_openapi_is_published_with_problem_errors(client: TestClient) -> None:
    spec = client.get("/openapi.json").json()
    for path in (
        "/plans",
        "/plans/{plan_id}",
        "/plans/{plan_id}/cancel",
        "/plans/{plan_id}/events",
        "/plans/{plan_id}/replay",
        "/plans/{plan_id}/preview",
        "/executions",
        "/executions/{execution_id}",
        "/executions/{execution_id}/abort",
        "/executions/{execution_id}/events",
        "/estop",
        "/robot",
        "/health",
        "/configurations",
        "/configurations/{config_id}",
        "/configurations/validate",
    ):
        assert path in spec["paths"], path
    error = spec["paths"]["/plans"]["post"]["responses"]["422"]
    assert "application/problem+json" in error["content"]
    assert "Problem" in spec["components"]["schemas"]


def test_health(client: TestClient) -> None:
    body = client.get("/health").json()
    assert body["status"] == "ok" and body["robot"] == "simulated"
    assert body["modules"] == ["M_C", "M_P", "M_R"] and body["planning"]["workers"] == 1


def test_plans_posted_together_are_each_stored(client: TestClient) -> None:
    """Concurrent POSTs share a transaction; each is answered with its own stored plan."""
    answers: dict[int, Any] = {}

    def post(seed: int) -> None:
        answers[seed] = client.post("/plans", json=plan_request(seed=seed, max_expansions=1))

    threads = [threading.Thread(target=post, args=(100 + k,)) for k in range(16)]
    for thread in threads:
        thread.start()
    for thread in threads:
        thread.join()
    assert all(r.status_code == 202 for r in answers.values())
    ids = {seed: r.json()["id"] for seed, r in answers.items()}
    assert len(set(ids.values())) == 16
    store = client.app.state.service.store  # type: ignore[attr-defined]
    for seed, plan_id in ids.items():
        stored = store.get_plan(plan_id, with_request=True)
        assert stored is not None and stored["request"]["options"]["seed"] == seed
    for plan_id in ids.values():  # leave the queue empty for the next test
        client.post(f"/plans/{plan_id}/cancel", headers=JSON)
