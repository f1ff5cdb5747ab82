"""HAPID as docs/model.md states it: stages in pose space, relay decisions, limits."""

from __future__ import annotations

import math

import numpy as np
import pytest

from hw_bridge.client import Reading
from hw_bridge.codes import ConnectorPhase, Direction, Fault, SensorStatus
from hw_bridge.control import run_loop
from hw_bridge.hapid import (
    HapidRun,
    HapidSettings,
    local_input_for,
    plan_stages,
    slgs_of_connector,
    stage_count,
)
from hw_bridge.sim.fleet import SimModuleSpec, virtual_clients
from hw_bridge.sim.mechanics import ModuleMechanics
from hw_bridge.transport import VirtualClock
from kinematics.constraints import valid_poses
from kinematics.module import pose_to_slg, slg_to_pose
from topology.errors import ExecutionError, MotorStalled, SensorFault

from .bridge_plans import POSE_A, POSE_B

DEG = math.radians(1.0)


def _reading(slg: np.ndarray, t: float = 0.0, status: SensorStatus = SensorStatus.OK) -> Reading:
    return Reading(
        "m1",
        t,
        np.asarray(slg, dtype=float),
        (status,) * 6,
        Fault.NONE,
        (ConnectorPhase.IDLE,) * 4,
        0,
    )


def test_stage_count_is_eq_8_with_ceil_and_at_least_one() -> None:
    start = np.radians([100.0] * 6)
    assert stage_count(start, start, 9 * DEG) == 1
    assert stage_count(start, start + np.radians([9.0, 0, 0, 0, 0, 0]), 9 * DEG) == 1
    assert stage_count(start, start + np.radians([0, 0, 0, -9.5, 0, 0]), 9 * DEG) == 2
    assert stage_count(start, start + np.radians([0, 27.0, 0, 0, 0, 0]), 9 * DEG) == 3


def test_stages_are_valid_poses_and_no_slg_moves_more_than_delta_e() -> None:
    start, goal = pose_to_slg(POSE_A), pose_to_slg(POSE_B)
    for delta_e in (2 * DEG, 4 * DEG, 9 * DEG):
        plan = plan_stages(start, goal, delta_e_rad=delta_e)
        path = np.vstack([start, plan.slg_rad])
        assert np.abs(np.diff(path, axis=0)).max() <= delta_e + 1e-9
        assert valid_poses(plan.poses).all()
        np.testing.assert_allclose(plan.slg_rad[-1], goal)
        # the intermediate targets are on the 5-D surface (a straight SLG line is not)
        for target in plan.slg_rad:
            assert slg_to_pose(target)[1] < 1e-9
        assert plan.count >= stage_count(start, goal, delta_e)


def test_a_straight_line_in_slg_space_would_leave_the_valid_surface() -> None:
    start, goal = pose_to_slg(POSE_A), pose_to_slg(POSE_B)
    _, residual = slg_to_pose((start + goal) / 2)
    assert residual > 0.01 * DEG  # so the stages must come from poses


@pytest.mark.parametrize("connector", ["A", "B", "C", "D"])
def test_local_stages_move_only_the_three_slgs_of_one_connector(connector: str) -> None:
    start = np.asarray(pose_to_slg(POSE_A))
    slgs = slgs_of_connector(connector)
    goal = start.copy()
    pose, _ = slg_to_pose(start, local_input_for(connector))
    pose[3] += math.radians(6.0)  # move role C = the connector
    pose[4] += math.radians(-5.0)
    goal = np.asarray(pose_to_slg(pose, local_input_for(connector)))
    changed = np.flatnonzero(np.abs(goal - start) > 1e-9)
    assert set(changed.tolist()) <= set(slgs)
    plan = plan_stages(start, goal, delta_e_rad=2 * DEG, input_connector=local_input_for(connector))
    others = [i for i in range(6) if i not in slgs]
    np.testing.assert_allclose(
        plan.slg_rad[:, others], np.tile(start[others], (plan.count, 1)), atol=1e-9
    )


def test_relay_decisions_deadband_and_durations() -> None:
    start = np.asarray(pose_to_slg(POSE_A))
    goal = start + np.array([3.0, -3.0, 0.1, 0.0, 0.0, 0.0]) * DEG
    goal = np.asarray(pose_to_slg(slg_to_pose(goal)[0]))
    run = HapidRun("m1", start, goal, settings=HapidSettings(deadband_rad=0.2 * DEG))
    entries = run.update(_reading(start))
    err = run.errors_rad(_reading(start))
    for (direction, ms), e in zip(entries, err, strict=True):
        if abs(e) <= 0.2 * DEG:
            assert (direction, ms) == (Direction.OFF, 0)
        else:
            assert direction == (Direction.EXTEND if e > 0 else Direction.CONTRACT)
            assert 40 <= ms <= 500  # min on-time .. max run per command


def test_goal_within_tolerance_is_done_at_once() -> None:
    start = np.asarray(pose_to_slg(POSE_A))
    run = HapidRun("m1", start, start)
    assert run.update(_reading(start)) == [(Direction.OFF, 0)] * 6
    assert run.done


def test_time_limit_and_stall_and_sensor_failures_raise() -> None:
    start, goal = np.asarray(pose_to_slg(POSE_A)), np.asarray(pose_to_slg(POSE_B))
    run = HapidRun("m1", start, goal, settings=HapidSettings(time_limit_s=1.0))
    run.update(_reading(start, 0.0))
    with pytest.raises(MotorStalled, match=r"m1: SLG_\w\w driven for 0\.\d+ s but moved"):
        run.update(_reading(start, 0.7))
    run = HapidRun("m1", start, goal, settings=HapidSettings(time_limit_s=0.5))
    run.update(_reading(start, 0.0))
    with pytest.raises(ExecutionError, match=r"within 0\.5 s"):
        run.update(_reading(start, 0.6))
    with pytest.raises(SensorFault, match="SLG_AB \\(MUX_NACK\\)"):
        HapidRun("m1", start, goal).update(_reading(start, 0.0, SensorStatus.MUX_NACK))


@pytest.mark.parametrize("removed", [frozenset(), frozenset({3})])
def test_hapid_reaches_the_goal_on_the_simulated_module(removed: frozenset[int]) -> None:
    start, goal = np.asarray(pose_to_slg(POSE_A)), np.asarray(pose_to_slg(POSE_B))
    clock = VirtualClock()
    clients, engines = virtual_clients(
        [SimModuleSpec("m1", start, removed=removed)], clock, reference={"m1": start}
    )
    client = clients["m1"]
    run = HapidRun(
        "m1",
        client.read().slg_rad,
        goal,
        fitted=client.fitted[:6],
        settings=HapidSettings(delta_e_rad=4 * DEG),
    )
    assert run.stages.count >= 4
    final = run_loop(clients, {"m1": run}, clock=clock)["m1"]
    driven = [i for i in range(6) if i not in removed]
    assert np.abs(final[driven] - goal[driven]).max() <= 0.4 * DEG
    assert engines["m1"].energised() == [0] * 10


def test_local_control_on_the_simulated_module_keeps_three_slgs_still() -> None:
    start = np.asarray(pose_to_slg(POSE_A))
    pose, _ = slg_to_pose(start, "D")
    pose[3:] += np.radians([5.0, 6.0])  # move C alone
    goal = np.asarray(pose_to_slg(pose))
    clock = VirtualClock()
    clients, engines = virtual_clients([SimModuleSpec("m1", start)], clock, reference={"m1": start})
    run = HapidRun("m1", clients["m1"].read().slg_rad, goal, control="local", connector="C")
    assert run.driven == slgs_of_connector("C") == (1, 3, 5)
    mech = engines["m1"].mechanics
    assert isinstance(mech, ModuleMechanics)
    before = mech.s.copy()
    final = run_loop(clients, {"m1": run}, clock=clock)["m1"]
    after = mech.s
    np.testing.assert_allclose(after[[0, 2, 4]], before[[0, 2, 4]])
    assert np.abs(final[[1, 3, 5]] - goal[[1, 3, 5]]).max() <= 0.4 * DEG
