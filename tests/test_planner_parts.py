"""The planner's parts: kinematic model, loops, margins, workspace tables, collisions."""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np
import pytest

from kinematics.assembly import forward_kinematics
from kinematics.constraints import valid_poses
from kinematics.module import pose_to_vectors
from planner.assembly import AssemblyModel
from planner.candidates import GoalMeasure, apply_transition, transition_candidates
from planner.collide import Collider
from planner.context import PlanState
from planner.margins import pose_margins, pose_margins_reference
from planner.sampling import VERIFY_STEP_RAD, segment_samples
from planner.space import MotionSpace, frozen_parameters
from planner.workspace import condition_1, condition_2, workspace_table
from tests.planner_problems import paper_goal, paper_start, renamed
from topology import Configuration, Connection, Port
from topology.convert import parse_configuration

EXAMPLES = Path(__file__).resolve().parent.parent / "examples"


def _example(name: str) -> Configuration:
    return parse_configuration((EXAMPLES / name).read_bytes())


@pytest.mark.parametrize(
    "name",
    [
        "paper_transition/start.json",
        "paper_transition/goal.json",
        "loop.json",
        "branched_tree.json",
        "chains/chain_8.json",
    ],
)
def test_compiled_kinematics_agree_with_the_assembly_module(name: str) -> None:
    cfg = _example(name)
    model = AssemblyModel.of(cfg.topology)
    poses, residual = model.poses_of(cfg)
    assert np.all(residual < 1e-6)
    centre_T, conn_T = model.frames_full(poses)
    fk = forward_kinematics(cfg)
    assert np.allclose(centre_T, fk.module_frames, atol=1e-9)
    assert np.allclose(conn_T, fk.connector_frames, atol=1e-9)
    assert np.allclose(model.slg_of(poses), cfg.slg_rad, atol=1e-9)
    # random poses (valid or not) in a batch: the compiled loop against the reference;
    # 1e-9 (mm for positions, unitless for axes) is rounding of 4x4 products down a tree
    rng = np.random.default_rng(len(name))
    batch = poses + rng.uniform(-0.6, 0.6, (64, *poses.shape))
    centre_T, conn_T = model.frames_full(batch)
    fk = forward_kinematics(cfg, poses_rad=batch)
    assert np.allclose(centre_T, fk.module_frames, rtol=0, atol=1e-9)
    assert np.allclose(conn_T, fk.connector_frames, rtol=0, atol=1e-9)


def test_compiled_kinematics_batch_equals_one_by_one() -> None:
    cfg = _example("branched_tree.json")
    model = AssemblyModel.of(cfg.topology)
    poses, _ = model.poses_of(cfg)
    rng = np.random.default_rng(0)
    batch = poses + rng.normal(0, 0.05, (7, *poses.shape))
    centres, frames = model.frames(batch)
    for k in range(7):
        c, f = model.frames(batch[k])
        assert np.allclose(c, centres[k]) and np.allclose(f, frames[k])


def test_the_paper_loop_holds_phi_a_of_both_docked_modules() -> None:
    state = PlanState(paper_start())
    frozen = frozen_parameters(state.model)
    ids = state.topology.module_ids
    expected = np.zeros((3, 5), dtype=bool)
    expected[ids.index("M_P"), 0] = expected[ids.index("M_R"), 0] = True
    assert (frozen == expected).all()


def test_a_loop_through_b_holds_b_and_c() -> None:
    # examples/loop.json: a triangle hanging from one dock; every module of the loop
    # has one of its loop connectors in role B or C, so those four parameters hold
    cfg = _example("loop.json")
    model = AssemblyModel.of(cfg.topology)
    frozen = frozen_parameters(model)
    assert frozen.any()
    space = MotionSpace(model, model.poses_of(cfg)[0], range(model.n_modules))
    rng = np.random.default_rng(1)
    for _ in range(20):  # moving what is free keeps the loop closed
        q = space.q0 + rng.normal(0, 0.05, space.dim)
        problem = space.first_problem(q)
        assert problem is None or "loop" not in problem


def test_compiled_margins_match_the_reference_and_imply_validity() -> None:
    rng = np.random.default_rng(2)
    poses = rng.uniform(
        np.radians([-35, -35, 170, -35, -10]), np.radians([95, 95, 370, 95, 190]), (20000, 5)
    )
    m = pose_margins(poses)
    assert np.allclose(m, pose_margins_reference(poses), atol=1e-12)
    positive = np.all(m > 0, axis=-1)
    assert positive.sum() > 1000
    assert np.all(valid_poses(poses[positive]))
    near = np.all(m > -1e-3, axis=-1)
    assert valid_poses(poses).sum() <= near.sum()  # valid poses are (almost) non-negative


def test_workspace_table_fractions_and_arcs() -> None:
    table = workspace_table()
    # docs/model.md: WS of C about 36 %; A moves on an arc (no area)
    assert 0.33 < table.fraction("C") < 0.40 and 0.33 < table.fraction("B") < 0.40
    assert table.fraction("A") < 0.01
    lo, _ = table.phi_range["A"]
    assert math.isclose(lo, math.radians(-30), abs_tol=0.01)
    assert table.contains("C", pose_to_vectors(np.radians([0, 19.47, 240, 40, 100]))[2])
    assert not table.contains("C", np.array([0.0, -0.6, -0.8]))  # C at theta 270: B's side
    assert condition_1(table, ["B", "C"], [[0.0, -0.8, 0.6], [0.0, 0.8, 0.6]]) == [True, True]


def test_condition_2_passes_the_paper_and_fails_far_targets() -> None:
    table = workspace_table()
    state = PlanState(paper_start())
    centre_T, _ = state.model.frames_full(state.poses)
    p, r = centre_T[0], centre_T[1]
    assert condition_2(
        table, mover_role="C", parent_T=p, parent_role="C", target_T=r, target_role="B"
    )
    far = r.copy()
    far[:3, 3] += [500.0, 0.0, 0.0]
    assert not condition_2(
        table, mover_role="C", parent_T=p, parent_role="C", target_T=far, target_role="B"
    )


def test_collider_exempts_mated_faces_only() -> None:
    goal = paper_goal()
    model = AssemblyModel.of(goal.topology)
    centre_T, conn_T = model.frames_full(model.poses_of(goal)[0])
    assert Collider(goal.topology).free(centre_T[None], conn_T[None])[0]
    without = goal.topology.disconnect(Port("M_C", "D"))  # the touching released faces
    assert not Collider(without).free(centre_T[None], conn_T[None])[0]
    back = Connection(Port("M_P", "C"), Port("M_C", "D"), 0, locked=False)
    assert Collider(without, [back]).free(centre_T[None], conn_T[None])[0]


def test_candidates_and_heuristics_of_the_paper() -> None:
    state = PlanState(paper_start())
    cands = transition_candidates(state.model)
    # M_C (the only module on a module) with A, B, C free; M_R with B, C free; 4 deflections
    assert len(cands) == 3 * 2 * 4 and {c.mover for c in cands} == {"M_C"}
    goal_topology = paper_goal(with_released=False).topology
    for match in ("renaming", "exact"):
        measure = GoalMeasure(goal_topology, match)  # type: ignore[arg-type]
        assert measure.heuristic(state.topology) == 1
        counts = measure.counts(state.topology)
        goals = [c for c in cands if measure.is_goal(apply_transition(state.topology, c))]
        assert [str(c) for c in goals] == ["M_C.C -> M_R.B (180 deg), releasing M_P.C"]
        assert all(measure.child_measures(counts, c) == (0, 0) for c in goals)
        # the incremental counts equal counting the child from scratch
        for c in cands:
            child = apply_transition(state.topology, c)
            h, missing = measure.child_measures(counts, c)
            assert h == measure.heuristic(child)
            fresh = measure.counts(child).signature_counts
            assert missing == sum(
                max(0, n - fresh[k])
                for k, n in measure.counts(goal_topology).signature_counts.items()
            )
    renamed_goal = renamed(paper_goal(with_released=False), {"M_P": "a", "M_R": "b", "M_C": "c"})
    assert GoalMeasure(renamed_goal.topology, "renaming").heuristic(state.topology) == 1


def test_samples_follow_the_simulators_step() -> None:
    state = PlanState(paper_start())
    space = MotionSpace(state.model, state.poses, [2])
    a = space.q0
    b = a + np.radians([10, -8, 12, 5, -6])
    q, peak = segment_samples(space, a, b)
    slg = state.model.slg_of(space.poses(q)[:, [2]], [2])
    assert peak <= VERIFY_STEP_RAD * (1 + 1e-9)
    assert np.isclose(np.max(np.abs(np.diff(slg, axis=0))), peak)
    assert np.allclose(q[0], a) and np.allclose(q[-1], b)
