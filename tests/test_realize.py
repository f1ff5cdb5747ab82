"""Realisation: joint states for a topology that ``modur validate`` accepts, or the
reason there are none (exit 1)."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest

from api.cli.main import main
from kinematics.assembly_validation import geometry_problems
from planner.collide import PLANNING_BODY
from planner.realize import RealizeOptions, realize, realize_document
from topology.builder import chain_document, random_tree_document, tree_document
from topology.convert import topology_from_document
from topology.document import ConfigurationDocument, dump_document, parse_document
from topology.errors import GeometryError, StructureError

EXAMPLES = Path(__file__).resolve().parent.parent / "examples"
TRIANGLE = (
    "dock_P>M_P.D dock_R=(196.52,0,0)x(-1,0,0) dock_R>M_R.D M_P.A>M_R.A M_P.C>M_C.D M_C.C>M_R.B@180"
)


def _stripped(name: str) -> dict[str, object]:
    data = json.loads((EXAMPLES / name).read_text())
    data["modules"] = [m["id"] for m in data["modules"]]  # modules given only as ids
    return data


@pytest.mark.parametrize(
    "document",
    [
        chain_document(6),
        tree_document([3, 2]),
        random_tree_document(12, seed=0),
        parse_document(json.dumps(_stripped("paper_transition/goal.json"))),
        parse_document(json.dumps(_stripped("loop.json"))),
    ],
    ids=["chain_6", "tree_3_2", "random_12", "paper_goal", "loop_on_one_dock"],
)
def test_realised_configurations_pass_validate(
    document: ConfigurationDocument, tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    source = tmp_path / "topology.json"
    source.write_text(dump_document(document), encoding="utf-8")
    out = tmp_path / "out.json"
    assert main(["config", "realize", str(source), "-o", str(out)]) == 0
    assert main(["validate", str(out)]) == 0, capsys.readouterr().err
    realised = parse_document(out.read_bytes())
    assert topology_from_document(realised) == topology_from_document(document)
    # with the planner's clearance too: a goal the robot can reach and leave again
    cfg = realize_document(document)
    assert geometry_problems(cfg, body=PLANNING_BODY) == []


def test_the_paper_triangle_in_the_notation(tmp_path: Path) -> None:
    source = tmp_path / "triangle.modur"
    source.write_text(TRIANGLE + "\n", encoding="utf-8")
    out = tmp_path / "triangle.json"
    assert main(["config", "realize", str(source), "-o", str(out), "--seed", "3"]) == 0
    assert main(["validate", str(out)]) == 0


def test_the_same_seed_gives_the_same_joint_states() -> None:
    topology = topology_from_document(random_tree_document(8, seed=4))
    first = realize(topology, options=RealizeOptions(seed=2))
    again = realize(topology, options=RealizeOptions(seed=2))
    assert np.array_equal(first.slg_rad, again.slg_rad)


def test_given_joint_states_are_kept() -> None:
    data = json.loads((EXAMPLES / "chains/chain_3.json").read_text())
    del data["modules"][2]["slg_deg"]
    document = ConfigurationDocument.model_validate(data)
    cfg = realize_document(document)
    for i in (0, 1):  # written with 9 decimals: kept to 1e-9 deg
        want = np.radians(data["modules"][i]["slg_deg"])
        np.testing.assert_allclose(cfg.slg_rad[i], want, rtol=0, atol=1e-9)
    assert geometry_problems(cfg) == []


@pytest.mark.parametrize(
    ("text", "reason"),
    [
        (
            "d1>A.D d2=(2000,0,0) d2>B.D A.A>B.A",
            "loop A.A - B.A cannot close: docks 'd1' and 'd2' are 2000.0 mm apart, more than "
            "the 2 module(s) between them reach",
        ),
        (
            "down=(0,0,0)z(0,0,-1) down>A.D",
            "module 'A' on dock 'down': its centre would be at z = -98.3 mm, its body below "
            "the base plane (constraint below_base_plane)",
        ),
    ],
    ids=["docks_out_of_reach", "dock_facing_down"],
)
def test_impossible_realisations_exit_1_with_the_reason(
    text: str, reason: str, tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    source = tmp_path / "impossible.txt"
    source.write_text(text, encoding="utf-8")
    assert main(["config", "realize", str(source), "-o", str(tmp_path / "out.json")]) == 1
    err = capsys.readouterr().err
    assert "the topology cannot be realised" in err and reason in err
    assert not (tmp_path / "out.json").exists()


def test_a_loop_that_cannot_close_is_named() -> None:
    # Two docks 3L apart and one module between them: its two faces cannot be both L
    # from its centre and on two docks 3L apart along facing axes.
    doc = parse_document(
        json.dumps(
            {
                "format": "modur-configuration",
                "version": 1,
                "docks": [
                    {"id": "a", "position_mm": [0, 0, 0]},
                    {"id": "b", "position_mm": [150, 0, 0]},
                ],
                "modules": ["m"],
                "connections": [
                    {
                        "a": {"dock": "a"},
                        "b": {"module": "m", "connector": "D"},
                        "deflection_deg": 0,
                    },
                    {
                        "a": {"dock": "b"},
                        "b": {"module": "m", "connector": "A"},
                        "deflection_deg": 0,
                    },
                ],
            }
        )
    )
    with pytest.raises(GeometryError) as caught:
        realize_document(doc, options=RealizeOptions(attempts=2, time_limit_s=5.0))
    assert any("loop b - m.A does not close" in p for p in caught.value.problems)


def test_unlinked_modules_are_a_structural_error() -> None:
    with pytest.raises(StructureError):
        realize_document(
            parse_document(
                '{"format": "modur-configuration", "version": 1, '
                '"docks": [{"id": "d", "position_mm": [0, 0, 0]}], "modules": ["m"]}'
            )
        )
