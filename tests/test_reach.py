"""Chains as arms: a connector to a target pose, checked by the simulator and by the
reference kinematics; unreachable targets and bad connectors say what and where."""

from __future__ import annotations

import json
import math
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

from api.cli.configfile import read_configuration
from kinematics.assembly import forward_kinematics
from kinematics.constants import CONNECTOR_INDEX
from kinematics.replay import replay
from planner.reach import ReachOptions, ReachProblem, reach
from planner.reach_sampling import chain_workspace, reachable_targets
from planner.reach_target import ReachTarget
from topology.convert import configuration_from_document
from topology.document import document_from_data
from topology.errors import InputError, InvalidProblem, TargetUnreachable
from topology.plan import PlanDocument

ROOT = Path(__file__).resolve().parent.parent
CHAIN_4 = ROOT / "examples" / "chains" / "chain_4.json"
MODUR = [sys.executable, "-m", "api.cli.main"]


def _face(document: PlanDocument, module: str, connector: str) -> np.ndarray:
    """The connector's world frame at the plan's goal, by the reference kinematics."""
    goal = configuration_from_document(document_from_data(document.goal))
    fk = forward_kinematics(goal)
    frame: np.ndarray = fk.connector_frames[
        goal.module_ids.index(module), CONNECTOR_INDEX[connector]
    ]
    return frame


def _targets(n: int, seed: int, *, with_x_axis: bool = False) -> list[ReachTarget]:
    problem = ReachProblem.of(read_configuration(CHAIN_4), "m4", "C")
    rng = np.random.default_rng(seed)
    return reachable_targets(problem.space(), problem.end, n, rng, with_x_axis=with_x_axis)


def test_a_reachable_target_is_reached_and_the_plan_replays_valid() -> None:
    start = read_configuration(CHAIN_4)
    (target,) = _targets(1, seed=11, with_x_axis=True)
    document = reach(start, "m4", "C", [target], ReachOptions(seed=3))
    assert [s.kind for s in document.steps] == ["rotation"]
    assert set(document.steps[0].modules) <= {"m1", "m2", "m3", "m4"}
    assert document.goal_match is not None and document.goal_match.match == "exact"
    report = replay(document)
    assert report.ok, [s.violation for s in report.steps]
    frame = _face(document, "m4", "C")
    # the target's default tolerances: 1 mm and 1 deg (docs/reach.md)
    assert np.linalg.norm(frame[:3, 3] - target.position_mm) <= 1.0
    assert target.axis is not None and target.x_axis is not None
    assert math.degrees(math.acos(min(1.0, float(frame[:3, 2] @ target.axis)))) <= 1.0
    assert math.degrees(math.acos(min(1.0, float(frame[:3, 0] @ target.x_axis)))) <= 1.0
    # the modules no motion touches keep their joint states; the plan starts at the start
    given = json.loads(CHAIN_4.read_text())["modules"]
    assert [m["id"] for m in document.start["modules"]] == [m["id"] for m in given]
    np.testing.assert_allclose(  # read in rad and written in deg again: 1e-9 deg
        [m["slg_deg"] for m in document.start["modules"]],
        [m["slg_deg"] for m in given],
        atol=1e-9,
        rtol=0,
    )


def test_a_trajectory_is_one_rotation_per_target_each_reached() -> None:
    start = read_configuration(CHAIN_4)
    first = _targets(1, seed=5)[0]
    # three targets 15 mm apart along a line from a reachable one, axis held
    line = [
        ReachTarget(first.position_mm + k * np.array([0.0, 0.0, 15.0]), first.axis)
        for k in range(3)
    ]
    try:
        document = reach(start, "m4", "C", line, ReachOptions(seed=1))
    except TargetUnreachable as exc:  # the line may leave the workspace: then it says so
        assert exc.index > 0 and "bound by" in str(exc)
        return
    assert len(document.steps) == 3
    assert all(r["position_mm"] <= 1.0 and r["axis_deg"] <= 1.0 for r in document.stats["reach"])
    assert replay(document).ok


def test_a_target_beyond_the_chain_is_refused_with_the_distance_and_the_length() -> None:
    start = read_configuration(CHAIN_4)
    far = ReachTarget(np.array([1500.0, 0.0, 400.0]), np.array([1.0, 0.0, 0.0]))
    with pytest.raises(TargetUnreachable) as err:
        reach(start, "m4", "C", [far])
    text = str(err.value)
    assert "mm beyond reach" in text and "the chain's length" in text
    assert err.value.position_mm > 500.0  # 1500 mm away, 7 L = 688 mm reach
    assert err.value.problems and "targets[0]" in err.value.problems[0]


def test_a_target_under_the_base_is_bound_by_the_base_plane() -> None:
    start = read_configuration(CHAIN_4)
    under = ReachTarget(np.array([100.0, 100.0, -40.0]), np.array([0.0, 0.0, -1.0]))
    with pytest.raises(TargetUnreachable) as err:
        reach(start, "m4", "C", [under], ReachOptions(time_limit_s=60.0))
    assert "base plane" in err.value.binding
    assert err.value.position_mm > 1.0  # the nearest state is not there


def test_bad_connectors_are_named() -> None:
    start = read_configuration(CHAIN_4)
    target = ReachTarget(np.array([0.0, 0.0, 300.0]), np.array([0.0, 0.0, 1.0]))
    with pytest.raises(InvalidProblem, match="no module 'm9'"):
        reach(start, "m9", "C", [target])
    with pytest.raises(InvalidProblem, match=r"m3\.C is connected to m4\.D"):
        reach(start, "m3", "C", [target])
    with pytest.raises(InputError, match="connector 'E'"):
        reach(start, "m4", "E", [target])
    with pytest.raises(InputError, match="zero vector"):
        ReachTarget(np.array([0.0, 0.0, 300.0]), np.zeros(3))


def test_the_chain_workspace_converges_and_contains_every_reached_face() -> None:
    problem = ReachProblem.of(read_configuration(CHAIN_4), "m4", "C", max_modules=2)
    ws = chain_workspace(
        problem.space(), problem.end, cell_mm=60.0, first_samples=512, max_samples=4096, seed=2
    )
    assert ws.samples == len(ws.points_mm) and 512 <= ws.samples <= 4096
    assert ws.volume_mm3 == pytest.approx(ws.cells * 60.0**3)
    assert ws.converged or ws.samples == 4096
    # m3 and m4 move, m3's centre holds: every face lies within 3 L of it
    centre = problem.state.model.frames(problem.state.poses)[0][
        problem.state.topology.index_of("m3")
    ]
    assert np.max(np.linalg.norm(ws.points_mm - centre, axis=-1)) <= 3 * 98.26 + 1e-6
    assert [n for n, _ in ws.history] == sorted(n for n, _ in ws.history)


def _run(args: list[str], cwd: Path) -> subprocess.CompletedProcess[str]:
    return subprocess.run(
        [*MODUR, *args],
        capture_output=True,
        text=True,
        timeout=300,
        cwd=cwd,
        env={"PYTHONPATH": str(ROOT), "PATH": "/usr/bin:/bin"},
    )


def test_modur_reach_writes_a_plan_that_replays_and_refuses_what_it_cannot(tmp_path: Path) -> None:
    (target,) = _targets(1, seed=21)
    assert target.axis is not None
    xyz = ",".join(f"{v:.6f}" for v in target.position_mm)
    axis = ",".join(f"{v:.9f}" for v in target.axis)
    out = tmp_path / "reach.json"
    done = _run(
        ["reach", str(CHAIN_4), "m4.C", "--position", xyz, "--axis", axis, "-o", str(out)], tmp_path
    )
    assert done.returncode == 0, done.stderr
    assert "wrote" in done.stdout and done.stderr == ""  # no OMPL or nanobind noise
    replayed = _run(["replay", str(out), "--json"], tmp_path)
    assert replayed.returncode == 0, replayed.stdout
    far = _run(
        [
            "reach",
            str(CHAIN_4),
            "m4.C",
            "--position",
            "2000,0,0",
            "--axis",
            "1,0,0",
            "-o",
            str(out),
        ],
        tmp_path,
    )
    assert far.returncode == 1
    assert "mm beyond reach" in far.stderr and "chain's length" in far.stderr
    bad = _run(
        ["reach", str(CHAIN_4), "m4", "--position", "0,0,1", "--axis", "0,0,1", "-o", str(out)],
        tmp_path,
    )
    assert bad.returncode == 2 and "MODULE.CONNECTOR" in bad.stderr


def test_modur_workspace_chain_measures_the_end_connector(tmp_path: Path) -> None:
    plot = tmp_path / "ws.png"
    args = ["workspace", "--chain", str(CHAIN_4), "--end", "m4.C", "--max-modules", "2"]
    args += ["--cell", "80", "--max-samples", "2048", "--json", "--plot", str(plot)]
    done = _run(args, tmp_path)
    assert done.returncode == 0, done.stderr
    data = json.loads(done.stdout)
    assert data["moving"] == ["m3", "m4"] and data["samples"] == 2048
    assert data["volume_mm3"] == pytest.approx(data["cells"] * 80.0**3)
    assert data["reach_from_fixed_centre_mm"]["max"] <= 3 * 98.26 + 1e-3  # 2 L + L from m3
    assert plot.stat().st_size > 10_000 and plot.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
    bad = _run(["workspace", "--chain", str(CHAIN_4), "--end", "m4.C", "--fix-a", "10"], tmp_path)
    assert bad.returncode == 2 and "--fix-a" in bad.stderr


@pytest.mark.slow
def test_a_chain_tracks_the_helix_with_its_end_connector_on_simulated_modules() -> None:
    from api.chain_helix import chain_start, run_chain_helix

    result = run_chain_helix(chain_start(2), goals=6, seed=0)
    assert result.goals == 6 and result.modules == 2
    # HAPID stops within its thresholds; the single module tracks C to about 1 mm at the
    # face: a chain of two, within a few mm (compliance of both modules adds up)
    assert 0.0 < result.rmse_position_mm < 5.0
    assert 0.0 < result.single_rmse_mm < 3.0
    assert result.rmse_axis_deg < 3.0


def test_targets_from_json_name_the_place_of_a_bad_value() -> None:
    from api.motions import parse_end, targets_from_data

    good = {"position_mm": [0, 0, 300], "axis": [0, 0, 2], "axis_tol_deg": 2.0}
    (one,) = targets_from_data([good])
    assert one.axis is not None and np.allclose(one.axis, [0.0, 0.0, 1.0])
    assert one.axis_tol_rad == pytest.approx(math.radians(2.0))
    assert one.position_tol_mm == 1.0  # the default
    free = targets_from_data({"position_mm": [1, 2, 3]})[0]
    assert free.axis is None and free.x_axis is None
    with pytest.raises(InputError, match=r"targets\[1\]\.position_mm: missing"):
        targets_from_data([good, {"axis": [0, 0, 1]}])
    with pytest.raises(InputError, match=r"targets\[0\]: unknown key"):
        targets_from_data([{**good, "speed": 3}])
    with pytest.raises(InputError, match=r"targets\[0\]\.axis: three numbers"):
        targets_from_data([{**good, "axis": [0, 1]}])
    with pytest.raises(InputError, match="out of the plane normal to the axis"):
        targets_from_data([{**good, "x_axis": [0, 0.5, 1]}])
    assert parse_end("M_C.B") == ("M_C", "B")
    with pytest.raises(InputError, match=r"MODULE\.CONNECTOR"):
        parse_end("M_C")
