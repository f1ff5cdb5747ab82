"""The compact notation of a topology, and the builder: round trips, errors with places."""

from __future__ import annotations

import json
from pathlib import Path

import pytest
from hypothesis import given
from hypothesis import strategies as st

from topology.builder import Builder, chain_document, random_tree_document, tree_document
from topology.convert import topology_from_document
from topology.document import document_from_data, parse_document
from topology.errors import ConfigurationError, StructureError
from topology.notation import NotationError, format_notation, parse_notation

EXAMPLES = Path(__file__).resolve().parent.parent / "examples"
FILES = sorted(p for p in EXAMPLES.rglob("*.json"))


@pytest.mark.parametrize("path", FILES, ids=lambda p: str(p.relative_to(EXAMPLES)))
def test_every_example_round_trips_through_the_notation(path: Path) -> None:
    document = parse_document(path.read_bytes())
    again = parse_notation(format_notation(document))
    assert topology_from_document(again) == topology_from_document(document)
    assert [m.id for m in again.modules] == [m.id for m in document.modules]
    assert all(m.slg_deg is None for m in again.modules)  # the notation is a topology


@given(st.integers(1, 25), st.integers(0, 10_000))
def test_random_trees_round_trip(n: int, seed: int) -> None:
    document = random_tree_document(n, seed=seed)
    text = format_notation(document)
    assert len(text.split()) == n  # one token per connection, the dock left implicit
    assert topology_from_document(parse_notation(text)) == topology_from_document(document)


def test_the_paper_goal_in_one_line() -> None:
    text = (
        "dock_R=(196.52,0,0)x(-1,0,0)  # M_R's dock, turned 180 deg about z\n"
        "dock_P>M_P.D dock_R>M_R.D M_P.A>M_R.A M_P.C>M_C.D~ M_C.C>M_R.B@180\n"
    )
    goal = json.loads((EXAMPLES / "paper_transition/goal.json").read_text())
    assert topology_from_document(parse_notation(text)) == topology_from_document(
        document_from_data(goal)
    )


def test_syntax_errors_are_all_reported_with_line_and_column() -> None:
    with pytest.raises(NotationError) as caught:
        parse_notation("base>A.D\n  A.B>B.D@45 A.E>C.D\nd2>C.A d3>D.D")
    assert caught.value.problems == [
        "line 2 column 3: 'A.B>B.D@45': deflection 45 is not a multiple of 90",
        "line 2 column 14: 'A.E': unknown connector (A, B, C or D)",
        "dock 'd2': only one dock can be left at the origin; declare it as d2=(x,y,z)",
        "dock 'd3': only one dock can be left at the origin; declare it as d3=(x,y,z)",
    ]


def test_structural_errors_point_at_their_tokens() -> None:
    with pytest.raises(StructureError) as caught:
        parse_notation("base>A.D A.B>B.D A.B>C.D A.C>A.D")
    assert caught.value.problems == [
        "line 1 column 18: connector A.B is already used by the token at line 1 column 10",
        "line 1 column 26: connector A.D is already used by the token at line 1 column 1",
        "line 1 column 26: connects module 'A' to itself",
    ]


def test_builder_matches_the_file_and_the_notation() -> None:
    built = (
        Builder("tree")
        .dock("base")
        .attach("root.D", "base")
        .attach("a.D", "root.A")
        .attach("b.D", "root.B", deflection_deg=90)
        .attach("c.D", "root.C", deflection_deg=90)
        .chain(["a1"], on="a.C")
        .attach("c1.D", "c.A", deflection_deg=180)
        .attach("c2.D", "c.B", deflection_deg=90)
    )
    example = parse_document((EXAMPLES / "branched_tree.json").read_bytes())
    assert built.topology() == topology_from_document(example)
    assert format_notation(built.document()) == format_notation(example)


def test_builder_reports_every_structural_problem_with_its_path() -> None:
    builder = Builder().dock("base").attach("m1.D", "base").attach("m2.D", "m1.C")
    builder.attach("m3.D", "m1.C", deflection_deg=45).module("lonely")
    with pytest.raises(StructureError) as caught:
        builder.document()
    paths = [p.split(":")[0] for p in caught.value.problems]
    assert paths == ["$.connections[2].a", "$.connections[2].deflection_deg", "$.modules[3]"]
    with pytest.raises(StructureError, match="neither a module's connector"):
        Builder().attach("m1.D", "nowhere")


def test_builder_configuration_needs_every_joint_state() -> None:
    builder = Builder().dock("base").chain(["m1", "m2"], on="base")
    with pytest.raises(ConfigurationError) as caught:
        builder.configuration()
    assert [p.split(":")[0] for p in caught.value.problems] == [
        "$.modules[0].slg_deg",
        "$.modules[1].slg_deg",
    ]
    slg = json.loads((EXAMPLES / "chains/chain_2.json").read_text())["modules"][0]["slg_deg"]
    cfg = builder.joint_state("m1", slg).joint_state("m2", slg).configuration()
    assert cfg.topology == topology_from_document(chain_document(2))


def test_chains_and_trees_in_one_call() -> None:
    chain = topology_from_document(chain_document(4))
    assert chain.module_ids == ("m1", "m2", "m3", "m4")
    assert [chain.input_connector(m) for m in chain.module_ids] == ["D"] * 4
    tree = topology_from_document(tree_document([3, 2]))
    assert len(tree.module_ids) == 1 + 3 + 6
    assert max(tree.tree.depth) == 3


def test_the_command_line_reads_the_notation_wherever_it_reads_a_file(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    from api.cli.main import main

    goal = tmp_path / "goal.modur"
    goal.write_text(
        "dock_R=(196.52,0,0)x(-1,0,0)\n"
        "dock_P>M_P.D dock_R>M_R.D M_P.A>M_R.A M_P.C>M_C.D~ M_C.C>M_R.B@180\n",
        encoding="utf-8",
    )
    example = str(EXAMPLES / "paper_transition/goal.json")
    assert main(["topology", "same", str(goal), example]) == 0
    assert main(["validate", str(goal), "--structure-only"]) == 0
    capsys.readouterr()
    assert main(["config", "topology", str(goal)]) == 0
    data = json.loads(capsys.readouterr().out)
    assert data["modules"] == [{"id": "M_P"}, {"id": "M_R"}, {"id": "M_C"}]
    assert main(["config", "notation", example]) == 0
    text = capsys.readouterr().out
    assert topology_from_document(parse_notation(text)) == topology_from_document(
        document_from_data(data)
    )


def test_config_chain_and_tree_write_topologies(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    from api.cli.main import main

    assert main(["config", "chain", "5", "-o", str(tmp_path / "c.json")]) == 0
    chain = parse_document((tmp_path / "c.json").read_bytes())
    assert topology_from_document(chain) == topology_from_document(chain_document(5))
    assert main(["config", "tree", "3,2"]) == 0
    tree = parse_document(capsys.readouterr().out)
    assert len(tree.modules) == 10 and tree.topology_only
    assert main(["config", "tree", "4"]) == 2
    assert "SPEC '4': 1 to 6 levels of 1 to 3 children each" in capsys.readouterr().err
