"""``modur topology key`` and ``modur topology same``."""

from __future__ import annotations

import json
from pathlib import Path

import pytest

from api.cli.main import main

EXAMPLES = Path(__file__).resolve().parent.parent / "examples"


def renamed_goal(tmp_path: Path) -> str:
    text = (EXAMPLES / "paper_transition/goal.json").read_text()
    for old, new in (("M_P", "one"), ("M_R", "two"), ("M_C", "three")):
        text = text.replace(f'"{old}"', f'"{new}"')
    data = json.loads(text)
    data["modules"].reverse()
    data["connections"].reverse()
    path = tmp_path / "renamed.json"
    path.write_text(json.dumps(data))
    return str(path)


def test_key_is_the_same_for_a_renamed_file(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    assert main(["topology", "key", str(EXAMPLES / "paper_transition/goal.json")]) == 0
    key = capsys.readouterr().out.strip()
    assert main(["topology", "key", renamed_goal(tmp_path)]) == 0
    assert capsys.readouterr().out.strip() == key and key.startswith("t1-")


def test_same_exits_0_with_the_renaming_and_1_when_different(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    goal = str(EXAMPLES / "paper_transition/goal.json")
    assert main(["topology", "same", goal, renamed_goal(tmp_path)]) == 0
    assert (
        capsys.readouterr().out
        == "same up to renaming modules: M_C -> three, M_P -> one, M_R -> two\n"
    )
    assert main(["topology", "same", goal, renamed_goal(tmp_path), "--json"]) == 0
    assert json.loads(capsys.readouterr().out)["mapping"] == {
        "M_P": "one",
        "M_R": "two",
        "M_C": "three",
    }
    start = str(EXAMPLES / "paper_transition/start.json")
    assert main(["topology", "same", goal, start]) == 1
    assert capsys.readouterr().out.startswith("different")
    # joint states do not matter: connected and goal differ only by a lock
    assert main(["topology", "same", str(EXAMPLES / "paper_transition/connected.json"), goal]) == 1


def test_topology_of_a_broken_file_exits_1_with_its_problems(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    data = json.loads((EXAMPLES / "loop.json").read_text())
    data["connections"][0]["b"]["connector"] = "A"  # M_P.A now used twice
    path = tmp_path / "twice.json"
    path.write_text(json.dumps(data))
    assert main(["topology", "key", str(path)]) == 1
    err = capsys.readouterr().err
    assert "$.connections[1].a: connector M_P.A is already used by $.connections[0].b" in err
