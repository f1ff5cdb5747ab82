"""plan(): the paper's transition experiment end to end, options, errors, determinism."""

from __future__ import annotations

import math

import numpy as np
import pytest

from kinematics.replay import replay
from planner import ALL_MODULES, PlanOptions, plan
from planner.assembly import AssemblyModel
from planner.context import PlanSettings
from tests.plan_checks import check_plan, world
from tests.planner_problems import chain, paper_goal, paper_start, renamed
from topology import Port
from topology.errors import (
    InputError,
    InvalidProblem,
    NoPlanFound,
    PlanningCancelled,
    PlanningTimeout,
)


@pytest.fixture(scope="module")
def paper_plan():
    return plan(paper_start(), paper_goal(), PlanOptions(seed=3))


def test_paper_transition_is_one_checked_transition(paper_plan) -> None:
    doc = paper_plan
    assert [s.kind for s in doc.steps] == ["transition"]
    step = doc.steps[0]
    assert step.connect is not None and step.release is not None
    assert set(step.connect.modules) == {"M_C", "M_R"}
    connect = dict(zip(step.connect.modules, step.connect.connectors, strict=True))
    assert connect == {"M_C": "C", "M_R": "B"} and step.connect.deflection_deg == 180
    released = dict(zip(step.release.modules, step.release.connectors, strict=True))
    assert released == {"M_P": "C", "M_C": "D"}
    assert set(step.modules) == {"M_C", "M_P", "M_R"}
    check_plan(doc, paper_goal())


def test_paper_plan_stats_and_shape(paper_plan) -> None:
    stats = paper_plan.stats
    for key in (
        "time_s",
        "nodes_expanded",
        "nodes_generated",
        "ik_calls",
        "ik_time_s",
        "ompl_calls",
        "ompl_time_s",
        "plan_length",
    ):
        assert key in stats, key
    assert stats["plan_length"] == 1 and stats["ik_calls"] >= 2 and stats["ompl_calls"] >= 1
    assert paper_plan.seed == 3
    data = paper_plan.model_dump(mode="json")
    wp = data["steps"][0]["waypoints"]
    assert wp[0]["t_s"] == 0.0 and all(len(v) == 6 for v in wp[-1]["slg_deg"].values())
    assert data["start"]["modules"][0]["id"] == "M_P"


def test_paper_phi_a_held_by_the_loop(paper_plan) -> None:
    # the loop base-M_P-M_R-base pins both modules' A: their phi_A never changes
    start = paper_start()
    for wp in paper_plan.steps[0].waypoints:
        cfg = start.with_joint_states({m: np.radians(v) for m, v in wp.slg_deg.items()})
        poses, _, _ = world(cfg)
        assert abs(poses[0, 0]) < 1e-9 and abs(poses[1, 0]) < 1e-9


def test_same_seed_same_plan() -> None:
    a = plan(paper_start(), paper_goal(), PlanOptions(seed=11))
    b = plan(paper_start(), paper_goal(), PlanOptions(seed=11))
    assert a.steps == b.steps


def test_goal_joint_states_are_reached() -> None:
    goal = paper_goal()
    doc = plan(paper_start(), goal, PlanOptions(seed=2, goal_joint_states=ALL_MODULES))
    assert [s.kind for s in doc.steps] == ["transition", "rotation"]
    final = check_plan(doc, goal)
    assert np.allclose(final.slg_rad, goal.slg_rad, atol=1e-7)
    gap = doc.steps[1].waypoints[0].t_s - doc.steps[0].waypoints[-1].t_s
    settings = PlanSettings()
    assert math.isclose(gap, settings.motion.connect_s + settings.motion.release_s)


def test_renamed_goal_matches_up_to_renaming_only() -> None:
    goal = renamed(paper_goal(), {"M_P": "x", "M_R": "y", "M_C": "z"})
    doc = plan(paper_start(), goal, PlanOptions(seed=1))
    assert len(doc.steps) == 1
    with pytest.raises(InvalidProblem, match="same module ids"):
        plan(paper_start(), goal, PlanOptions(match="exact"))


def test_start_that_is_the_goal_needs_no_step() -> None:
    doc = plan(paper_start(), paper_start(), PlanOptions())
    assert doc.steps == [] and doc.stats["plan_length"] == 0


def test_invalid_start_lists_its_problems() -> None:
    bad = paper_start().with_joint_state("M_C", np.radians([50, 50, 50, 50, 50, 50]))
    with pytest.raises(InvalidProblem) as info:
        plan(bad, paper_goal())
    assert any(p.startswith("start: $.modules[2]") and "'M_C'" in p for p in info.value.problems)


def test_module_counts_must_agree() -> None:
    with pytest.raises(InvalidProblem, match="modules"):
        plan(chain(3), chain(4))


def test_connection_counts_must_agree() -> None:
    # the goal's triangle with both of M_C's connections locked: five connections, not four
    goal = paper_goal()
    topo = goal.topology.set_locked(Port("M_C", "D"), True)
    with pytest.raises(NoPlanFound, match="number of connections"):
        plan(paper_start(), goal.with_topology(topo))


def test_time_limit_and_cancellation() -> None:
    with pytest.raises(PlanningTimeout):
        plan(paper_start(), paper_goal(), PlanOptions(time_limit_s=1e-6))
    with pytest.raises(PlanningCancelled):
        plan(paper_start(), paper_goal(), should_stop=lambda: True)


def test_progress_is_reported() -> None:
    seen: list[dict] = []
    plan(paper_start(), paper_goal(), PlanOptions(seed=3), progress=seen.append)
    assert seen and seen[0]["nodes_expanded"] == 1
    # the motion about to be planned is named (the paper's one transition); every
    # expansion's report has the best estimate reached (None before any node is)
    motions = [r["motion"] for r in seen if "motion" in r]
    assert len(motions) == 1 and motions[0].startswith("M_C.")
    assert all("nodes_generated" in r for r in seen)
    assert all("best_h" in r for r in seen if "motion" not in r)


@pytest.mark.parametrize(
    ("field", "value"),
    [
        ("planner", "dfs"),
        ("ompl_planner", "Nope"),
        ("time_limit_s", 0.0),
        ("time_limit_s", math.inf),
        ("max_expansions", 0),
        ("seed", -1),
        ("match", "fuzzy"),
    ],
)
def test_bad_options_are_input_errors(field: str, value: object) -> None:
    with pytest.raises(InputError, match=field):
        PlanOptions(**{field: value})


def test_a_measured_start_whose_loop_closes_within_the_sensors_accuracy_is_planned() -> None:
    # the robot's own reading of the paper's start: every pose parameter within
    # +-0.2 deg of the file's (the six SLG angles of each module still form a shape),
    # so the loop through the two docks closes only within that accuracy; the motion
    # must not open it further
    start = paper_start()
    model = AssemblyModel.of(start.topology)
    poses = model.poses_of(start)[0]
    rng = np.random.default_rng(1)
    noise = np.radians(rng.uniform(-0.2, 0.2, np.shape(poses)))
    measured = start.with_joint_states(model.slg_of(poses + noise))
    doc = plan(measured, paper_goal(), PlanOptions(seed=0))
    assert [s.kind for s in doc.steps] == ["transition"]
    report = replay(doc)
    assert report.ok, [s.violation for s in report.steps if not s.ok] or report.goal
