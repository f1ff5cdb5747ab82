"""Every benchmark plan passes the simulator replay (kinematics.replay) and the planner's
own consistency check; the small problems run by default, the large ones with --runslow."""

from __future__ import annotations

import json
from pathlib import Path

import pytest

from kinematics.replay import replay
from planner import ALL_MODULES, PlanOptions, plan
from tests.plan_checks import check_plan
from topology.convert import parse_configuration

ROOT = Path(__file__).resolve().parent.parent
PROBLEMS = {p["name"]: p for p in json.loads((ROOT / "bench/problems/problems.json").read_text())}
FAST = ["paper_transition", "chain3_sibling", "chain4_tree"]
SLOW = [
    "chain6_two_moves",
    "chain8_two_moves",
    "chain6_three_moves",
    "chain8_three_moves",
    "tree7_three_moves",
]


def _problem(name: str):  # type: ignore[no-untyped-def]
    entry = PROBLEMS[name]
    start = parse_configuration((ROOT / entry["start"]).read_bytes())
    goal = parse_configuration((ROOT / entry["goal"]).read_bytes())
    return entry, start, goal


def _plan_and_replay(name: str, seed: int) -> None:
    entry, start, goal = _problem(name)
    doc = plan(start, goal, PlanOptions(seed=seed, time_limit_s=300))
    # weighted A* (weight 2) may exceed the fewest; the benchmark's walks never by more
    # than one transition (docs/benchmarks.md)
    assert len(doc.steps) <= len(entry["known_transitions"]) + 1
    report = replay(doc)  # held to what the plan claims: the goal topology
    assert report.ok, [s.violation for s in report.steps if not s.ok] or report.goal
    check_plan(doc, goal)


@pytest.mark.parametrize("name", FAST)
@pytest.mark.parametrize("seed", [0, 1])
def test_small_benchmark_plans_replay_cleanly(name: str, seed: int) -> None:
    _plan_and_replay(name, seed)


@pytest.mark.slow
@pytest.mark.parametrize("name", SLOW)
def test_large_benchmark_plans_replay_cleanly(name: str) -> None:
    _plan_and_replay(name, 0)


def test_goal_joint_states_replay_with_every_joint_checked() -> None:
    _, start, goal = _problem("paper_transition")
    doc = plan(start, goal, PlanOptions(seed=5, goal_joint_states=ALL_MODULES))
    report = replay(doc)  # the simulator's default: every goal joint state must match
    assert report.ok, [s.violation for s in report.steps if not s.ok] or report.goal


def test_replay_catches_a_plan_corrupted_after_planning() -> None:
    # the replay is independent: a plan whose connection deflection is misstated fails
    _, start, goal = _problem("paper_transition")
    doc = plan(start, goal, PlanOptions(seed=2))
    step = doc.steps[0]
    assert step.connect is not None
    wrong = step.connect.model_copy(update={"deflection_deg": 90})
    bad = doc.model_copy(update={"steps": [step.model_copy(update={"connect": wrong})]})
    assert not replay(bad, goal_joint_states=()).ok
