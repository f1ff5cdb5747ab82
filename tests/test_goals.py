"""Topology-only goals: ``modur plan``, the library and ``POST /plans`` take a goal
without joint states and the plan, matched by topology, replays valid."""

from __future__ import annotations

import json
from collections.abc import Iterator
from pathlib import Path

import pytest
from fastapi.testclient import TestClient

from planner import PlanOptions, plan_to_goal
from tests.planner_problems import paper_goal, paper_start
from tests.service_fixtures import BASE_URL, plan_request, service_client, wait_final
from tests.test_cli_plan import run
from topology.convert import configuration_to_document
from topology.document import ConfigurationDocument, dump_document
from topology.errors import InvalidProblem
from topology.plan import PlanDocument


def _topology_only_goal() -> dict[str, object]:
    data = configuration_to_document(paper_goal()).model_dump(mode="json", exclude_none=True)
    for m in data["modules"]:
        del m["slg_deg"]
    return data


@pytest.fixture
def files(tmp_path: Path) -> Path:
    start = dump_document(configuration_to_document(paper_start()))
    (tmp_path / "start.json").write_text(start, encoding="utf-8")
    (tmp_path / "goal.json").write_text(json.dumps(_topology_only_goal()), encoding="utf-8")
    return tmp_path


def test_a_topology_only_goal_plans_and_replays(files: Path) -> None:
    out = run(["plan", "start.json", "goal.json", "-o", "plan.json", "--seed", "4"], files)
    assert out.returncode == 0, out.stderr
    assert out.stderr == ""
    assert "no goal joint state(s) (the goal was given as a topology)" in out.stdout
    doc = PlanDocument.model_validate(json.loads((files / "plan.json").read_text()))
    assert doc.goal_match is not None and doc.goal_match.joint_states == []
    assert doc.stats["goal"] == "topology"
    assert [s.kind for s in doc.steps] == ["transition"]
    replayed = run(["replay", "plan.json"], files)
    assert replayed.returncode == 0, replayed.stdout + replayed.stderr
    assert "plan valid" in replayed.stdout


def test_a_goal_with_structural_errors_lists_them_all(files: Path) -> None:
    goal = _topology_only_goal()
    goal["connections"][2]["deflection_deg"] = 45  # type: ignore[index]
    goal["connections"][3]["b"]["module"] = "ghost"  # type: ignore[index]
    (files / "bad.json").write_text(json.dumps(goal), encoding="utf-8")
    out = run(["plan", "start.json", "bad.json", "-o", "plan.json"], files)
    assert out.returncode == 1
    assert "$.connections[2].deflection_deg" in out.stderr
    assert "$.connections[3].b: unknown module 'ghost'" in out.stderr
    assert not (files / "plan.json").exists()


def test_joint_states_a_topology_goal_does_not_give_are_refused() -> None:
    goal = ConfigurationDocument.model_validate(_topology_only_goal())
    with pytest.raises(InvalidProblem) as caught:
        plan_to_goal(paper_start(), goal, PlanOptions(goal_joint_states=("*",)))
    assert caught.value.problems[0] == "goal_joint_states: goal module 'M_P' has no slg_deg"


@pytest.fixture(scope="module")
def client(tmp_path_factory: pytest.TempPathFactory) -> Iterator[TestClient]:
    with service_client(tmp_path_factory.mktemp("goals") / "db.sqlite3") as c:
        yield c


def test_post_plans_takes_a_topology_only_goal(client: TestClient) -> None:
    request = plan_request()
    request["goal"]["modules"] = [m["id"] for m in request["goal"]["modules"]]
    r = client.post("/plans", json=request)
    assert r.status_code == 202, r.text  # queued: what the planner then does is below
    bad = plan_request()
    bad["goal"]["modules"] = [m["id"] for m in bad["goal"]["modules"]]
    bad["goal"]["connections"][0]["deflection_deg"] = 45
    r = client.post("/plans", json=bad)
    assert r.status_code == 422
    assert [e["path"] for e in r.json()["errors"]] == ["$.goal.connections[0].deflection_deg"]


def test_post_configurations_realize(client: TestClient) -> None:
    r = client.post("/configurations/realize?seed=2", json=_topology_only_goal())
    assert r.status_code == 200, r.text
    body = r.json()
    assert body["seed"] == 2 and body["key"].startswith("t1-")
    check = client.post("/configurations/validate", json=body["configuration"]).json()
    assert check["valid"] is True, check
    far = _topology_only_goal()
    far["docks"][1]["position_mm"] = [2000.0, 0.0, 0.0]  # type: ignore[index]
    r = client.post("/configurations/realize", json=far)
    assert r.status_code == 422 and r.json()["code"] == "invalid_geometry"
    assert "cannot close" in r.json()["errors"][0]["detail"]


@pytest.mark.slow
def test_the_real_service_plans_a_topology_only_goal(tmp_path: Path) -> None:
    from api.service import ServiceSettings, create_app

    app = create_app(ServiceSettings(db_path=tmp_path / "db.sqlite3"))
    start = configuration_to_document(paper_start()).model_dump(mode="json", exclude_none=True)
    with TestClient(app, base_url=BASE_URL, raise_server_exceptions=False) as real:
        r = real.post("/plans", json={"start": start, "goal": _topology_only_goal(), "seed": 4})
        assert r.status_code == 202, r.text
        done = wait_final(real, r.headers["location"], timeout_s=300.0)
        assert done["status"] == "succeeded", done["error"]
        assert done["plan"]["goal_match"]["joint_states"] == []
        assert real.get(r.headers["location"] + "/replay").json()["ok"] is True
