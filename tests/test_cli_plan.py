"""``modur plan`` as a user runs it: real processes, real files, exit codes."""

from __future__ import annotations

import json
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

from api.cli.cmd_plan import _against_bound
from tests.plan_checks import check_plan
from tests.planner_problems import paper_goal, paper_start
from topology import Configuration
from topology.convert import configuration_to_document
from topology.document import dump_document
from topology.plan import PlanDocument

MODUR = [sys.executable, "-m", "api.cli.main"]


def run(args: list[str], cwd: Path) -> subprocess.CompletedProcess[str]:
    return subprocess.run(
        [*MODUR, *args],
        capture_output=True,
        text=True,
        timeout=180,
        cwd=cwd,
        env={"PYTHONPATH": str(Path(__file__).resolve().parent.parent), "PATH": "/usr/bin:/bin"},
    )


def _write(path: Path, configuration: Configuration) -> Path:
    path.write_text(dump_document(configuration_to_document(configuration)), encoding="utf-8")
    return path


@pytest.fixture
def files(tmp_path: Path) -> Path:
    _write(tmp_path / "start.json", paper_start())
    _write(tmp_path / "goal.json", paper_goal())
    return tmp_path


def test_plan_writes_a_checked_plan_and_stays_quiet(files: Path) -> None:
    out = run(["plan", "start.json", "goal.json", "-o", "plan.json", "--seed", "4"], files)
    assert out.returncode == 0, out.stderr
    assert out.stderr == ""  # no OMPL log lines, no nanobind leak report at exit
    assert "wrote plan.json" in out.stdout
    doc = PlanDocument.model_validate(json.loads((files / "plan.json").read_text()))
    assert doc.seed == 4 and [s.kind for s in doc.steps] == ["transition"]
    check_plan(doc, paper_goal())
    # one transition, and no plan has fewer: nothing said about a bound
    assert doc.stats["transitions_lower_bound"] == 1
    assert "needs at least" not in out.stdout


def test_plan_longer_than_the_bound_says_so() -> None:
    assert _against_bound({"transitions": 7, "transitions_lower_bound": 5}) == (
        "\n  7 transition(s); every plan needs at least 5 "
        "(the fewest may lie between; --weight 1 searches for it)"
    )
    assert _against_bound({"transitions": 5, "transitions_lower_bound": 5}) == ""
    assert _against_bound({"transitions": 5}) == ""  # a plan written before the bound


def test_plan_options_reach_the_planner(files: Path) -> None:
    args = [
        "plan",
        "start.json",
        "goal.json",
        "-o",
        "p.json",
        "--planner",
        "bfs",
        "--ompl-planner",
        "KPIECE1",
        "--seed",
        "1",
        "--time-limit",
        "60",
        "--no-shorten",
        "--no-reverse",
    ]
    out = run(args, files)
    assert out.returncode == 0, out.stderr
    stats = json.loads((files / "p.json").read_text())["stats"]
    assert stats["planner"] == "bfs" and stats["ompl_planner"] == "KPIECE1"
    assert stats["shorten"] is False and stats["reverse"] is False


def test_invalid_start_exits_1_with_the_problems(files: Path) -> None:
    bad = paper_start().with_joint_state("M_C", np.radians([50, 50, 50, 50, 50, 50]))
    _write(files / "bad.json", bad)
    out = run(["plan", "bad.json", "goal.json", "-o", "p.json"], files)
    assert out.returncode == 1
    assert (
        "not a valid configuration" in out.stderr
        and "start: $.modules[2]" in out.stderr
        and "'M_C'" in out.stderr
    )
    assert not (files / "p.json").exists()


def test_no_plan_within_the_limits_exits_1(files: Path) -> None:
    out = run(["plan", "start.json", "goal.json", "-o", "p.json", "--time-limit", "1e-6"], files)
    assert out.returncode == 1 and "time limit" in out.stderr


@pytest.mark.parametrize(
    ("write", "message"),
    [(None, "cannot read"), ("{", "not valid JSON"), ('{"format": 1}', "$.format")],
)
def test_unreadable_input_exits_2(files: Path, write: str | None, message: str) -> None:
    if write is not None:
        (files / "in.json").write_text(write, encoding="utf-8")
    out = run(["plan", "in.json", "goal.json", "-o", "p.json"], files)
    assert out.returncode == 2 and message in out.stderr and "start in.json" in out.stderr


def test_unknown_ompl_planner_is_a_usage_error(files: Path) -> None:
    out = run(["plan", "start.json", "goal.json", "-o", "p.json", "--ompl-planner", "Foo"], files)
    assert out.returncode == 2 and "RRTConnect" in out.stderr


@pytest.mark.parametrize(("goal_joints", "claimed"), [(None, []), ("all", ["*"])])
def test_a_plan_replays_valid_held_to_what_it_claims(
    files: Path, goal_joints: str | None, claimed: list[str]
) -> None:
    args = ["plan", "start.json", "goal.json", "-o", "p.json", "--seed", "3"]
    out = run([*args, "--goal-joints", goal_joints] if goal_joints else args, files)
    assert out.returncode == 0, out.stderr
    doc = json.loads((files / "p.json").read_text())
    assert doc["goal_match"] == {"match": "renaming", "joint_states": claimed}
    replayed = run(["replay", "p.json", "--json"], files)
    assert replayed.returncode == 0, replayed.stdout
    report = json.loads(replayed.stdout)
    assert report["ok"] and report["goal_checked"]["joint_states"] == claimed
    table = run(["replay", "p.json"], files)
    held = "no goal joint state" if not claimed else "every goal joint state"
    assert table.returncode == 0 and held in table.stdout


def test_goal_joints_naming_an_unknown_module_exits_1(files: Path) -> None:
    out = run(["plan", "start.json", "goal.json", "-o", "p.json", "--goal-joints", "M_Z"], files)
    assert out.returncode == 1 and "'M_Z'" in out.stderr
    assert not (files / "p.json").exists()
