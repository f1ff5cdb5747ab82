"""Plan execution on in-process simulated modules, plan reading, calibration, helix."""

from __future__ import annotations

import json
from pathlib import Path
from typing import Any

import numpy as np
import pytest

from hw_bridge.calibration import calibrate, load_calibrations, save_calibrations
from hw_bridge.execute import ExecutionStatus, JournalEntry, PlanExecutor
from hw_bridge.helix import helix_goals, run_helix
from hw_bridge.plan_input import load_plan, parse_plan
from hw_bridge.sim.fleet import SimModuleSpec, virtual_clients
from hw_bridge.sim.mechanics import MechanicsParams, ModuleMechanics
from hw_bridge.transport import VirtualClock
from kinematics.constraints import valid_poses
from kinematics.module import pose_to_slg
from topology.errors import ConfigurationError, ConfigurationFormatError

from .bridge_plans import POSE_A, rotation_plan, transition_plan


def _virtual(doc: dict[str, Any]) -> tuple[PlanExecutor, dict[str, Any], list[JournalEntry]]:
    plan = parse_plan(doc)
    clock = VirtualClock()
    start = plan.start_slg_rad()
    clients, engines = virtual_clients(
        [SimModuleSpec(m, start[m]) for m in plan.module_ids], clock, reference=start
    )
    seen: list[JournalEntry] = []
    return PlanExecutor(plan, clients, clock=clock, on_event=seen.append), engines, seen


def test_transition_connects_then_releases_and_the_journal_says_so() -> None:
    executor, engines, seen = _virtual(transition_plan())
    result = executor.run()
    assert result.status == ExecutionStatus.SUCCEEDED and result.steps_done == 2
    events = [e.event for e in result.journal]
    assert events == [
        "started",
        "start_checked",
        "step_started",
        "motion_done",
        "step_succeeded",
        "step_started",
        "motion_done",
        "lock_started",
        "locked",
        "connected",
        "release_started",
        "released",
        "step_succeeded",
        "finished",
    ]
    assert seen == result.journal  # the caller saw every entry as it was made
    unfold = result.journal[3].detail["unfold_rms_deg"]  # delta_e from the redundancy
    assert sorted(unfold) == ["m1", "m2", "m3"] and all(0 <= x < 9 for x in unfold.values())
    connected = result.journal[9]
    assert connected.detail["modules"] == ["m3", "m2"] and connected.detail["connectors"] == [
        "C",
        "B",
    ]
    hooks = {m: e.mechanics.hooks for m, e in engines.items()}
    assert hooks["m3"][2] == 1.0 and hooks["m2"][1] == 1.0  # C of m3, B of m2 locked
    assert hooks["m3"][3] == 0.0 and hooks["m1"][2] == 0.0  # D of m3, C of m1 released
    finished = result.journal[-1].detail
    assert sorted(finished["slg_deg"]) == ["m1", "m2", "m3"]  # measured, deg
    assert all(len(a) == 6 for a in finished["slg_deg"].values())
    assert finished["connectors"]["m3"]["C"] == "locked"
    assert finished["connectors"]["m3"]["D"] == "released"
    doc = result.to_json()
    assert set(doc) >= {"status", "steps_done", "final_slg_deg", "error"}
    json.dumps(doc)


def test_local_control_step_is_executed_with_three_slgs() -> None:
    doc = rotation_plan(("m1",))
    slg_a = pose_to_slg(POSE_A)
    pose = POSE_A.copy()
    pose[3:] += np.radians([4.0, 5.0])
    moved = pose_to_slg(pose)
    doc["steps"] = [
        {
            "kind": "rotation",
            "modules": ["m1"],
            "control": "local",
            "connectors": [{"module": "m1", "connector": "C"}],
            "waypoints": [
                {"t_s": 0.0, "slg_deg": {"m1": np.degrees(slg_a).tolist()}},
                {"t_s": 1.0, "slg_deg": {"m1": np.degrees(moved).tolist()}},
            ],
        }
    ]
    executor, engines, _ = _virtual(doc)
    mech = engines["m1"].mechanics
    before = mech.s.copy()
    result = executor.run()
    assert result.status == ExecutionStatus.SUCCEEDED
    np.testing.assert_allclose(mech.s[[0, 2, 4]], before[[0, 2, 4]])


def test_plan_errors_name_the_json_path(tmp_path: Path) -> None:
    doc = rotation_plan()
    doc["steps"][0]["waypoints"][1]["slg_deg"]["m9"] = [100.0] * 6
    with pytest.raises(ConfigurationError) as info:
        parse_plan(doc)
    assert "steps[0].waypoints[1].slg_deg: unknown module 'm9'" in info.value.problems
    doc = rotation_plan()
    doc["start"]["modules"][1]["slg_deg"] = [100.0] * 5
    with pytest.raises(ConfigurationFormatError, match=r"start\.modules\[1\]\.slg_deg"):
        parse_plan(doc)
    bad = tmp_path / "plan.json"
    bad.write_text("{not json")
    with pytest.raises(ConfigurationFormatError, match="not valid JSON"):
        load_plan(bad)


def test_calibration_recovers_each_slgs_offset_and_round_trips(tmp_path: Path) -> None:
    start = np.asarray(pose_to_slg(POSE_A))
    clock = VirtualClock()
    clients, _ = virtual_clients([SimModuleSpec("m1", start)], clock)
    calibration = calibrate(clients["m1"], start, samples=40)
    true = MechanicsParams().offsets_rad
    assert np.abs(np.asarray(calibration.offset_rad) - true).max() < np.radians(0.05)
    path = tmp_path / "cal.json"
    save_calibrations(path, {"m1": calibration})
    back = load_calibrations(path)["m1"]
    np.testing.assert_allclose(back.offset_rad, calibration.offset_rad, atol=1e-5)


def test_mechanics_sag_is_larger_without_the_redundant_motor() -> None:
    start = np.asarray(pose_to_slg(POSE_A))
    full, free = ModuleMechanics(start), ModuleMechanics(start)
    free.set_removed(frozenset({3}))
    sag_full = np.abs(full.slg() - start).max()
    sag_free = np.abs(free.slg() - start).max()
    assert 0 < sag_full < sag_free
    assert np.abs(full.unfold_error_rad()).max() < np.radians(9.0)


def test_helix_goals_are_valid_and_pass_through_the_papers_point() -> None:
    goals = helix_goals()
    assert goals.shape == (50, 5)
    assert valid_poses(goals).all()
    np.testing.assert_allclose(np.degrees(goals[-1, 3:]), [40.0, 160.0], atol=1e-9)


def test_helix_tracks_within_one_degree_and_worse_without_redundancy() -> None:
    full = run_helix(redundant=True)
    reduced = run_helix(redundant=False)
    assert full.rmse_actual_deg < 1.0
    assert reduced.rmse_actual_deg > full.rmse_actual_deg


def test_the_planners_paper_transition_plan_executes() -> None:
    # The plan document the planner's tests use (tests/data), not one made for the bridge.
    doc = json.loads((Path(__file__).parent / "data" / "paper_transition_plan.json").read_text())
    executor, _, _ = _virtual(doc)
    result = executor.run()
    assert result.status == ExecutionStatus.SUCCEEDED, result.error
    assert result.steps_done == len(doc["steps"])
    events = [e.event for e in result.journal]
    assert (
        events.count("connected")
        == events.count("released")
        == sum(1 for s in doc["steps"] if s["kind"] == "transition")
    )
