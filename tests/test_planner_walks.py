"""Plans of random-walk problems replay with no violation, at every size.

A walk of k transitions (``planner.walks``) makes a goal that k transitions reach; the
plan must reach it (up to renaming), pass the simulator's replay and the planner's own
check of every waypoint, and be at most twice as long as the walk (the default
weighted A*'s bound). Small
walks run by default; the benchmark's walks of 6 and 8 modules with --runslow.
"""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest

from kinematics.replay import replay
from planner import PlanOptions, plan
from planner.context import PlanState
from planner.walks import as_configuration, random_walk, walk_context
from tests.plan_checks import check_plan
from tests.planner_problems import chain
from topology import Configuration
from topology.convert import parse_configuration

ROOT = Path(__file__).resolve().parent.parent
WALKS = {e["name"]: e for e in json.loads((ROOT / "bench/walks/walks.json").read_text())}


def _plan_replayed(start: Configuration, goal: Configuration, walk_length: int) -> None:
    doc = plan(start, goal, PlanOptions(seed=0, time_limit_s=600.0))
    transitions = sum(s.kind == "transition" for s in doc.steps)
    # weighted A* (weight 2): at most twice the fewest found feasible, and the walk's
    # own transitions are feasible ones
    assert transitions <= 2 * walk_length
    report = replay(doc)
    assert report.ok, [s.violation for s in report.steps if not s.ok] or report.goal
    check_plan(doc, goal)


@pytest.mark.parametrize(
    ("modules", "steps", "seed"),
    [(4, 2, 7), pytest.param(5, 2, 11, marks=pytest.mark.slow)],
)
def test_small_random_walks_are_planned_and_replay(modules: int, steps: int, seed: int) -> None:
    start = chain(modules)
    walk = random_walk(PlanState(start), steps, np.random.default_rng(seed), walk_context(seed))
    _plan_replayed(start, as_configuration(walk.end), len(walk.moves))


@pytest.mark.slow
@pytest.mark.parametrize("name", ["chain6_k3_s1", "tree6_k2_s2", "chain8_k3_s1"])
def test_benchmark_walks_are_planned_and_replay(name: str) -> None:
    entry = WALKS[name]
    start = parse_configuration((ROOT / entry["start"]).read_bytes())
    goal = parse_configuration((ROOT / entry["goal"]).read_bytes())
    _plan_replayed(start, goal, len(entry["walk_moves"]))
