"""Validation problems are records (place, code, message) from the core to the edges:
the place of each representative bad input exact, its code exact, and the service's
problem body built from the records, not from their text."""

from __future__ import annotations

import json
import pickle
from collections.abc import Callable
from pathlib import Path
from typing import Any

import pytest

from api.cli.main import main
from api.service.problems import problem_from_error
from kinematics.assembly_validation import document_problems
from planner import plan
from topology.convert import configuration_from_document
from topology.document import document_from_data
from topology.errors import ConfigurationFormatError, InvalidProblem
from topology.problems import Problem

EXAMPLES = Path(__file__).resolve().parent.parent / "examples"


def _paper_start() -> dict[str, Any]:
    data: dict[str, Any] = json.loads((EXAMPLES / "paper_transition/start.json").read_text())
    return data


def _ghost_end(doc: dict[str, Any]) -> None:
    doc["connections"][2]["b"]["module"] = "ghost"


def _skewed(doc: dict[str, Any]) -> None:
    doc["connections"][1]["deflection_deg"] = 45


def _unlinked(doc: dict[str, Any]) -> None:
    for conn in doc["connections"]:
        conn["locked"] = False


def _bent(doc: dict[str, Any]) -> None:
    doc["modules"][1]["slg_deg"][0] = 20.0  # five angles of one shape, one of none


def _dock_reused(doc: dict[str, Any]) -> None:
    doc["connections"].append(dict(doc["connections"][0]))


@pytest.mark.parametrize(
    ("spoil", "pointer", "code"),
    [
        (_ghost_end, "/connections/2/b", "unknown_module"),
        (_skewed, "/connections/1/deflection_deg", "bad_deflection"),
        (_unlinked, "/modules/0", "unlinked_module"),
        (_bent, "/modules/1/slg_deg", "inconsistent_joint_state"),
        (_bent, "/connections/2", "open_loop"),
        (_dock_reused, "/connections/4/a", "dock_reused"),
    ],
)
def test_structure_and_geometry_problems_are_located_records(
    spoil: Callable[[dict[str, Any]], None], pointer: str, code: str
) -> None:
    doc = _paper_start()
    spoil(doc)
    problems = document_problems(document_from_data(doc))
    assert all(isinstance(p, Problem) for p in problems)
    assert (pointer, code) in {(p.pointer, p.code) for p in problems}, problems


@pytest.mark.parametrize(
    ("spoil", "location"),
    [
        (lambda d: d["modules"][0].update(slg_deg=[90.0] * 5), ("modules", 0, "slg_deg")),
        (
            lambda d: d["connections"][0]["b"].update(connector="E"),
            ("connections", 0, "b", "connector"),
        ),
        (lambda d: d.update(version=9), ("version",)),
        (lambda d: d.update(format="other"), ("format",)),
    ],
)
def test_format_problems_are_located_records(
    spoil: Callable[[dict[str, Any]], None], location: tuple[str | int, ...]
) -> None:
    doc = _paper_start()
    spoil(doc)
    with pytest.raises(ConfigurationFormatError) as caught:
        document_from_data(doc)
    assert [p.location for p in caught.value.records] == [location]
    assert caught.value.records[0].code == "bad_configuration_format"


def test_the_planners_refusal_locates_the_problem_under_start_through_to_http() -> None:
    good = _paper_start()
    bent = _paper_start()
    _bent(bent)
    start = configuration_from_document(document_from_data(bent))
    goal = configuration_from_document(document_from_data(good))
    with pytest.raises(InvalidProblem) as caught:
        plan(start, goal)
    error = pickle.loads(pickle.dumps(caught.value))  # a planning worker's error crosses processes
    assert [(p.location, p.code) for p in error.records] == [
        (("start", "modules", 1, "slg_deg"), "inconsistent_joint_state"),
        (("start", "connections", 2), "open_loop"),
    ]
    body = problem_from_error(error)
    assert [(e["pointer"], e["path"], e["code"]) for e in body["errors"]] == [
        ("#/start/modules/1/slg_deg", "$.start.modules[1].slg_deg", "inconsistent_joint_state"),
        ("#/start/connections/2", "$.start.connections[2]", "open_loop"),
    ]
    assert body["errors"][0]["detail"] == error.records[0].message


def test_validate_json_prints_each_problems_pointer_and_code(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    doc = _paper_start()
    _ghost_end(doc)
    _skewed(doc)
    bad = tmp_path / "bad.json"
    bad.write_text(json.dumps(doc))
    assert main(["validate", str(bad), "--json"]) == 1
    out = json.loads(capsys.readouterr().out)
    assert [(p["pointer"], p["path"], p["code"]) for p in out["problems"]] == [
        ("/connections/1/deflection_deg", "$.connections[1].deflection_deg", "bad_deflection"),
        ("/connections/2/b", "$.connections[2].b", "unknown_module"),
    ]
    assert out["problems"][1]["message"] == "unknown module 'ghost'"
    doc["version"] = 9
    bad.write_text(json.dumps(doc))
    assert main(["validate", str(bad), "--json"]) == 2  # unreadable, still place by place
    out = json.loads(capsys.readouterr().out)
    assert out["valid"] is False
    assert [(p["pointer"], p["code"]) for p in out["problems"]] == [
        ("/version", "bad_configuration_format")
    ]
