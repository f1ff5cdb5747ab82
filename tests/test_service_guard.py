"""What the service refuses before any route runs, and the inputs that once got a 500:
the Host allowlist, cross-site state changes, non-JSON POSTs, text JSON cannot carry,
unbounded echoes, booleans as numbers, event ids out of range, unknown goal modules."""

from __future__ import annotations

import argparse
import sqlite3
from collections.abc import Iterator
from pathlib import Path
from typing import Any

import pytest
from fastapi.testclient import TestClient

from api.cli import cmd_serve
from api.service import ServiceSettings
from tests.service_doubles import paper_start
from tests.service_fixtures import JSON, plan_request, service_client

PROBLEM = "application/problem+json"
TOKEN = "guard-token-0123"


@pytest.fixture(scope="module")
def client(tmp_path_factory: pytest.TempPathFactory) -> Iterator[TestClient]:
    db = tmp_path_factory.mktemp("guard") / "db.sqlite3"
    with service_client(db, allowed_hosts=("robot.lab",)) as c:
        yield c


def _code(response: Any, status: int) -> str:
    assert response.status_code == status, response.text
    assert response.headers["content-type"] == PROBLEM
    return str(response.json()["code"])


def _count(client: TestClient, table: str) -> int:
    db = client.app.state.service.store.path  # type: ignore[attr-defined]
    with sqlite3.connect(db) as conn:
        return int(conn.execute(f"SELECT count(*) FROM {table}").fetchone()[0])


def test_only_the_services_own_host_names_are_answered(client: TestClient) -> None:
    assert _code(client.get("/health", headers={"host": "attacker.example"}), 400) == (
        "host_not_allowed"
    )
    before = _count(client, "plans")
    rebound = client.post("/plans", json=plan_request(), headers={"host": "attacker.example:80"})
    assert _code(rebound, 400) == "host_not_allowed" and _count(client, "plans") == before
    for host in ("localhost:8000", "127.0.0.1", "[::1]:8000", "robot.lab", "ROBOT.lab:1"):
        assert client.get("/health", headers={"host": host}).status_code == 200, host


def test_a_cross_site_state_change_is_refused(client: TestClient) -> None:
    for headers in (
        {"origin": "http://attacker.example"},
        {"origin": "null"},
        {"origin": "http://127.0.0.1:9999"},  # another port is another origin
        {"sec-fetch-site": "cross-site"},
    ):
        r = client.post("/estop", headers={**JSON, **headers})
        assert _code(r, 403) == "forbidden_origin", headers
    same = client.post("/estop", headers={**JSON, "origin": "http://127.0.0.1"})
    assert same.status_code == 200
    # reading stays open to any page (it cannot read the answer without CORS anyway)
    assert client.get("/health", headers={"origin": "http://attacker.example"}).status_code == 200


def test_a_post_must_be_json(client: TestClient) -> None:
    """A CORS "simple request" (text/plain, a form) never reaches a route."""
    for path in ("/estop", "/plans/plan_x/cancel", "/executions/exec_x/abort"):
        for headers in (
            {},
            {"content-type": "text/plain"},
            {"content-type": "multipart/form-data"},
        ):
            assert _code(client.post(path, headers=headers), 415) == "unsupported_media_type"
    before = _count(client, "plans")
    text = client.post("/plans", content=b"{}", headers={"content-type": "text/plain"})
    assert _code(text, 415) == "unsupported_media_type" and _count(client, "plans") == before
    typed = client.post("/estop", headers={"content-type": "application/json; charset=utf-8"})
    assert typed.status_code == 200


def test_text_json_cannot_carry_back_is_refused_and_not_stored(client: TestClient) -> None:
    before = _count(client, "configurations")
    body = client.post(
        "/configurations",
        content=b'{"format": "modur-configuration", "version": 1, "name": "\\ud800x"}',
        headers=JSON,
    )
    assert _code(body, 400) == "malformed_request" and "$.name" in body.json()["detail"]
    nan = client.post(
        "/plans", content=b'{"start": "a", "goal": "b", "time_limit_s": NaN}', headers=JSON
    )
    assert _code(nan, 400) == "malformed_request"
    assert _count(client, "configurations") == before
    fine = client.post(
        "/configurations", json={**paper_start(), "name": "\u00e9t\u00e9 \U0001f916"}
    )
    assert fine.status_code == 201


def test_error_bodies_echo_a_value_at_most_once_and_cut_it(client: TestClient) -> None:
    huge = "x" * 1_500_000
    for body in (
        {"start": huge, "goal": huge},
        {**plan_request(), huge: 1},
        {**plan_request(), "ompl_planner": huge},
        {**plan_request(), "goal_joint_states": [huge]},
    ):
        r = client.post("/plans", json=body)
        assert _code(r, 422) == "validation_error"
        assert len(r.content) < 4000, len(r.content)
    long_id = "p" * 50_000
    r = client.get(f"/plans/{long_id}")
    assert _code(r, 404) == "not_found" and len(r.content) < 2000


def test_booleans_are_not_numbers(client: TestClient) -> None:
    for field in ("seed", "max_expansions", "time_limit_s"):
        r = client.post("/plans", json=plan_request(**{field: True}))
        assert _code(r, 422) == "validation_error"
        assert [e["pointer"] for e in r.json()["errors"]] == [f"#/{field}"]
    start = {**paper_start(), "version": True}
    r = client.post("/plans", json={**plan_request(), "start": start})
    assert "#/start/version" in {e["pointer"] for e in r.json()["errors"]}
    bent = paper_start()
    bent["connections"][0]["deflection_deg"] = True
    bent["modules"][0]["slg_deg"][0] = False
    pointers = {e["pointer"] for e in client.post("/configurations", json=bent).json()["errors"]}
    assert {"#/connections/0/deflection_deg", "#/modules/0/slg_deg/0"} <= pointers


def test_unknown_goal_joint_states_are_named_at_once(client: TestClient) -> None:
    before = _count(client, "plans")
    r = client.post("/plans", json=plan_request(goal_joint_states=["M_C", "ghost", "*", "M_Z"]))
    assert _code(r, 422) == "validation_error"
    errors = r.json()["errors"]
    assert [e["pointer"] for e in errors] == ["#/goal_joint_states/1", "#/goal_joint_states/3"]
    assert "ghost" in errors[0]["detail"] and "M_Z" in errors[1]["detail"]
    assert _count(client, "plans") == before
    assert client.post("/plans", json=plan_request(goal_joint_states=["M_C"])).status_code == 202


def test_event_ids_out_of_range_are_400(client: TestClient) -> None:
    location = client.post("/plans", json=plan_request()).headers["location"]
    for value in ("999999999999999999999999999999", "-1", "1e3", " "):
        r = client.get(location + "/events", headers={"last-event-id": value})
        assert _code(r, 400) == "malformed_request", value
    assert client.get(location + "/events?after=99999999999999999999").status_code == 422
    client.post(location + "/cancel", headers=JSON)


def test_openapi_declares_the_token_exactly_when_it_is_enforced(tmp_path: Path) -> None:
    robot_routes = {("/executions", "post"), ("/executions/{execution_id}/abort", "post")}
    robot_routes |= {("/estop", "post"), ("/robot/clear-faults", "post")}
    for token in (None, TOKEN):
        with service_client(tmp_path / f"{token}.sqlite3", token=token) as c:
            spec = c.get("/openapi.json").json()
        secured = {
            (path, method)
            for path, methods in spec["paths"].items()
            for method, op in methods.items()
            if op.get("security")
        }
        assert secured == (robot_routes if token else set())
        assert ("securitySchemes" in spec["components"]) == (token is not None)
        estop = spec["paths"]["/estop"]["post"]["responses"]
        assert ("401" in estop) == (token is not None)
        assert {"403", "413", "415"} <= estop.keys()


def test_a_token_file_others_can_read_is_named_at_start(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    path = tmp_path / "token"
    path.write_text(TOKEN)
    args = argparse.Namespace(token_file=path)
    path.chmod(0o600)
    assert cmd_serve._token(args) == TOKEN
    assert capsys.readouterr().err == ""
    path.chmod(0o644)
    assert cmd_serve._token(args) == TOKEN
    err = capsys.readouterr().err
    assert "warning" in err and "chmod 600" in err and str(path) in err


def test_allowed_hosts_are_checked_and_listed() -> None:
    settings = ServiceSettings(allowed_hosts=("robot.lab", "[fd00::1]"))
    assert {"localhost", "127.0.0.1", "::1", "robot.lab", "fd00::1"} <= set(
        settings.host_allowlist()
    )
    with pytest.raises(Exception, match="--allowed-host"):
        ServiceSettings(allowed_hosts=("bad host/",)).check()
