"""Structural validation: every problem at once, each with its place."""

from __future__ import annotations

from typing import Any

import pytest

from topology.document import document_from_data
from topology.errors import StructureError
from topology.structure import check_structure, structure_problems

SLG = [100.0] * 6


def mod(mid: str) -> dict[str, Any]:
    return {"id": mid, "slg_deg": SLG}


def end(node: str, connector: str | None = None) -> dict[str, str]:
    return {"dock": node} if connector is None else {"module": node, "connector": connector}


def conn(
    a: dict[str, str], b: dict[str, str], deflection: float = 0, locked: bool = True
) -> dict[str, Any]:
    return {"a": a, "b": b, "deflection_deg": deflection, "locked": locked}


def document(
    modules: list[str], connections: list[dict[str, Any]], docks: list[dict[str, Any]] | None = None
) -> Any:
    return document_from_data(
        {
            "format": "modur-configuration",
            "version": 1,
            "docks": [{"id": "base", "position_mm": [0, 0, 0]}] if docks is None else docks,
            "modules": [mod(m) for m in modules],
            "connections": connections,
        }
    )


def chain3() -> list[dict[str, Any]]:
    return [
        conn(end("base"), end("m1", "D")),
        conn(end("m1", "A"), end("m2", "D"), 90),
        conn(end("m2", "C"), end("m3", "B"), 270),
    ]


def test_a_valid_chain_has_no_problems() -> None:
    assert structure_problems(document(["m1", "m2", "m3"], chain3())) == []
    check_structure(document(["m1", "m2", "m3"], chain3()))


def test_a_loop_and_released_extra_connection_are_structurally_fine() -> None:
    conns = [*chain3(), conn(end("m1", "B"), end("m3", "A"), 180, locked=False)]
    assert structure_problems(document(["m1", "m2", "m3"], conns)) == []


def codes_and_paths(doc: Any) -> list[tuple[str, str]]:
    return [(p.code, p.path) for p in structure_problems(doc)]


def test_every_problem_is_reported_with_its_place() -> None:
    conns = [
        *chain3(),
        conn(end("m9", "A"), end("m2", "B")),  # unknown module
        conn(end("m1", "A"), end("m3", "C")),  # m1.A used twice
        conn(end("m2", "B"), end("m3", "D"), 45),  # not a multiple of 90
        conn(end("base"), end("elsewhere")),  # dock reused, unknown dock, dock to dock
        conn(end("m4", "A"), end("m4", "B")),  # a module to itself
    ]
    found = codes_and_paths(document(["m1", "m2", "m3", "m4", "m1"], conns))
    assert ("duplicate_id", "$.modules[4].id") in found
    assert ("unknown_module", "$.connections[3].a") in found
    assert ("connector_reused", "$.connections[4].a") in found
    assert ("double_connection", "$.connections[4]") not in found  # m1-m3 is new
    assert ("bad_deflection", "$.connections[5].deflection_deg") in found
    assert ("double_connection", "$.connections[5]") in found  # m2-m3 again
    assert ("dock_reused", "$.connections[6].a") in found
    assert ("unknown_dock", "$.connections[6].b") in found
    assert ("dock_to_dock", "$.connections[6]") in found
    assert ("self_connection", "$.connections[7]") in found
    assert ("unlinked_module", "$.modules[3]") in found  # m4 hangs from nothing


def test_messages_name_modules_and_connectors() -> None:
    conns = [*chain3(), conn(end("m1", "A"), end("m3", "C"))]
    (problem,) = structure_problems(document(["m1", "m2", "m3"], conns))
    assert (
        str(problem) == "$.connections[3].a: connector m1.A is already used by $.connections[1].a"
    )


def test_a_module_held_only_by_released_connections_is_unlinked() -> None:
    conns = [conn(end("base"), end("m1", "D")), conn(end("m1", "C"), end("m2", "D"), locked=False)]
    (problem,) = structure_problems(document(["m1", "m2"], conns))
    assert problem.code == "unlinked_module"
    assert "'m2'" in problem.message and "only through released" in problem.message


def test_modules_without_any_dock() -> None:
    found = codes_and_paths(
        document(["m1", "m2"], [conn(end("m1", "A"), end("m2", "D"))], docks=[])
    )
    assert found == [
        ("no_dock", "$.docks"),
        ("unlinked_module", "$.modules[0]"),
        ("unlinked_module", "$.modules[1]"),
    ]


@pytest.mark.parametrize("deflection", [0, 90, 180, 270, 360, -90, 450.0])
def test_any_multiple_of_90_is_a_deflection(deflection: float) -> None:
    conns = [conn(end("base"), end("m1", "D"), deflection)]
    assert structure_problems(document(["m1"], conns)) == []


def test_dock_axes_must_form_a_frame() -> None:
    docks = [
        {"id": "base", "position_mm": [0, 0, 0], "z_axis": [0, 0, 2], "x_axis": [0, 3, 0]},
        {"id": "tilted", "position_mm": [0, 0, 0], "z_axis": [0, 0, 1], "x_axis": [1, 0, 1]},
        {"id": "flat", "position_mm": [0, 0, 0], "z_axis": [0, 0, 0]},
    ]
    found = codes_and_paths(document([], [], docks=docks))
    assert found == [("bad_dock_axes", "$.docks[1].x_axis"), ("bad_dock_axes", "$.docks[2].z_axis")]


def test_check_structure_raises_with_all_problems() -> None:
    conns = [conn(end("base"), end("m1", "D"), 30), conn(end("m1", "A"), end("m7", "D"))]
    with pytest.raises(StructureError, match="2 structural problems") as info:
        check_structure(document(["m1"], conns))
    assert info.value.problems == [
        "$.connections[0].deflection_deg: deflection 30 deg of base - m1.D is not a multiple of 90",
        "$.connections[1].b: unknown module 'm7'",
    ]
