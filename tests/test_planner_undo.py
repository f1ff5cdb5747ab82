"""Undoing a transition: touching faces locked again; no step that does nothing."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest

from kinematics.replay import replay
from planner import ALL_MODULES, PlanOptions, plan
from planner.budget import Budget
from planner.candidates import transition_candidates
from planner.context import PlanContext, PlanSettings, PlanState
from planner.reconfigure import _without_released
from planner.relock import touching_face
from planner.transition import prepare_transition
from tests.plan_checks import check_plan
from tests.planner_problems import chain, paper_goal, paper_start, renamed
from topology.convert import parse_configuration
from topology.errors import NoPlanFound

ROOT = Path(__file__).resolve().parent.parent


def test_the_reversed_paper_experiment_is_one_transition_with_no_motion() -> None:
    doc = plan(paper_goal(), paper_start(), PlanOptions(seed=0))
    assert [s.kind for s in doc.steps] == ["transition"]
    step = doc.steps[0]
    assert step.connect is not None and step.release is not None
    made = dict(zip(step.connect.modules, step.connect.connectors, strict=True))
    assert made == {"M_C": "D", "M_P": "C"} and step.connect.deflection_deg == 0
    released = dict(zip(step.release.modules, step.release.connectors, strict=True))
    assert released == {"M_C": "C", "M_R": "B"}
    # nothing moves: one waypoint, no module listed
    assert step.modules == [] and len(step.waypoints) == 1 and step.waypoints[0].slg_deg == {}
    report = replay(doc)
    assert report.ok, [s.violation for s in report.steps if not s.ok] or report.goal
    check_plan(doc, paper_start())


def test_touching_faces_locked_again_need_their_own_deflection() -> None:
    start, touching = _without_released(paper_goal().topology)
    state = PlanState(paper_goal().with_topology(start), touching)
    ctx = PlanContext(settings=PlanSettings(), budget=Budget(max_time_s=60.0), seed=0)
    undo = [
        s
        for s in transition_candidates(state.model)
        if touching_face(state, s) is not None and s.mover == "M_C"
    ]
    assert sorted(s.deflection_quarters for s in undo) == [0, 1, 2, 3]
    for spec in undo:
        prepared = prepare_transition(ctx, state, spec)
        if spec.deflection_quarters == 0:
            assert prepared is not None and prepared.relock and prepared.moving == ()
            assert not prepared.after.topology.connection_at(spec.parent)
        else:
            assert prepared is None or not prepared.relock


def test_undoing_the_last_move_of_a_benchmark_problem_is_one_transition() -> None:
    entry = next(
        e
        for e in json.loads((ROOT / "bench/problems/problems.json").read_text())
        if e["name"] == "chain3_sibling"
    )
    start = parse_configuration((ROOT / entry["goal"]).read_bytes())
    goal = parse_configuration((ROOT / entry["start"]).read_bytes())
    doc = plan(start, goal, PlanOptions(seed=1))
    assert [s.kind for s in doc.steps] == ["transition"]
    assert replay(doc).ok


def test_a_goal_equal_to_the_start_up_to_renaming_needs_no_step() -> None:
    start = chain(4)
    goal = renamed(start, {"m1": "x1", "m2": "x2", "m3": "x3", "m4": "x4"})
    doc = plan(start, goal, PlanOptions(goal_joint_states=ALL_MODULES))
    assert doc.steps == [] and doc.stats["plan_length"] == 0


def test_a_rotation_lists_only_the_modules_that_move() -> None:
    # back to the paper's start with every joint state: M_P and M_R already hold theirs
    doc = plan(paper_goal(), paper_start(), PlanOptions(seed=2, goal_joint_states=ALL_MODULES))
    assert [s.kind for s in doc.steps] == ["transition", "rotation"]
    rotation = doc.steps[1]
    assert rotation.modules == ["M_C"]
    first, last = rotation.waypoints[0].slg_deg["M_C"], rotation.waypoints[-1].slg_deg["M_C"]
    assert np.max(np.abs(np.subtract(first, last))) > 1.0  # deg: it does move
    assert replay(doc).ok  # every goal joint state checked


def test_no_plan_within_the_limits_reports_the_search_figures() -> None:
    entry = next(
        e
        for e in json.loads((ROOT / "bench/problems/problems.json").read_text())
        if e["name"] == "chain4_tree"
    )
    start = parse_configuration((ROOT / entry["start"]).read_bytes())
    goal = parse_configuration((ROOT / entry["goal"]).read_bytes())
    with pytest.raises(NoPlanFound, match="expansion limit of 1") as info:
        plan(start, goal, PlanOptions(max_expansions=1))
    text = str(info.value)
    assert "1 nodes expanded" in text and "generated" in text and "best h reached" in text
