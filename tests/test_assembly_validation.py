"""Geometric validation and alignment: every problem at once, each with its place."""

from __future__ import annotations

import json
import math
from pathlib import Path
from typing import Any

import numpy as np
import pytest

from kinematics.alignment import AlignmentTolerances, measure_alignment
from kinematics.assembly import forward_kinematics
from kinematics.assembly_validation import check_geometry, document_problems, geometry_problems
from kinematics.module import pose_to_slg
from topology import Port, parse_configuration, parse_document
from topology.errors import GeometryError

EXAMPLES = Path(__file__).resolve().parent.parent / "examples"


def data(rel: str) -> dict[str, Any]:
    loaded: dict[str, Any] = json.loads((EXAMPLES / rel).read_text())
    return loaded


def problems_of(d: dict[str, Any]) -> list[tuple[str, str]]:
    return [(p.code, p.path) for p in document_problems(parse_document(json.dumps(d)))]


@pytest.mark.parametrize(
    "path", sorted(p.relative_to(EXAMPLES).as_posix() for p in EXAMPLES.rglob("*.json"))
)
def test_examples_are_valid(path: str) -> None:
    assert problems_of(data(path)) == []


def test_every_geometric_problem_at_once() -> None:
    d = data("paper_transition/connected.json")
    d["modules"][0]["slg_deg"][1] = 75.0  # M_P: six angles that are no one shape
    d["modules"][1]["slg_deg"] = np.degrees(
        pose_to_slg(np.radians([0.0, 33.8, -53.0, 42.4, 179.3]))
    ).tolist()  # M_R's B moved a little: the loop C.C - R.B opens
    d["modules"][2]["slg_deg"] = np.degrees(
        pose_to_slg(np.radians([48.2, 0.0, 270.0, 0.0, 90.0]))
    ).tolist()  # M_C: a flat, clear-violating shape
    found = problems_of(d)
    assert ("inconsistent_joint_state", "$.modules[0].slg_deg") in found
    assert ("module_constraint", "$.modules[2].slg_deg") in found
    assert ("open_loop", "$.connections[4]") in found


def test_constraint_messages_name_the_slg_and_the_limit() -> None:
    d = data("chains/chain_2.json")
    slg = np.degrees(pose_to_slg(np.radians([-35.0, 30.0, 240.0, 60.0, 120.0]))).tolist()
    d["modules"][1]["slg_deg"] = slg  # phi_A = -35 puts SLG_AD at 55 deg
    (problem,) = document_problems(parse_document(json.dumps(d)))
    assert problem.path == "$.modules[1].slg_deg"
    assert "module 'm2' breaks constraint edge_range: SLG_AD = 55.00" in problem.message
    assert "outside [60, 180]" in problem.message


def test_open_loop_message_gives_the_errors_and_tolerances() -> None:
    cfg = parse_configuration((EXAMPLES / "loop.json").read_text())
    fk = forward_kinematics(cfg)
    pose = fk.poses_rad.copy()
    pose[2, 4] += math.radians(4.0)  # swing M_C's C about its axis
    bent = cfg.with_joint_states(
        np.array([pose_to_slg(p, c) for p, c in zip(pose, cfg.tree.input_connector, strict=True)])
    )
    (problem,) = geometry_problems(bent)
    assert problem.code == "open_loop" and problem.path == "$.connections[3]"
    assert problem.message.startswith("loop M_C.C - M_R.B does not close: faces ")
    assert "(tolerances 3 mm, 2 deg, 5 deg)" in problem.message
    assert (
        geometry_problems(bent, tolerances=AlignmentTolerances(position_mm=50, axis_rad=1.0)) == []
    )
    with pytest.raises(GeometryError, match="1 geometric problem") as info:
        check_geometry(bent)
    assert info.value.problems == [str(problem)]


def test_overlaps_and_the_base_plane_are_reported_per_module() -> None:
    d = data("chains/chain_3.json")
    for c in d["connections"][1:]:
        c["a"]["connector"], c["deflection_deg"] = "B", 270
    found = problems_of(d)
    assert ("below_base_plane", "$.modules[2]") in found
    d = data("paper_transition/start.json")
    d["docks"][1]["position_mm"] = [150.0, 0.0, 0.0]
    d["connections"] = d["connections"][:2] + d["connections"][3:]  # no A - A joint
    assert ("overlap", "$.modules[0]") in problems_of(d)


def test_structure_is_checked_first_and_alone() -> None:
    d = data("loop.json")
    d["connections"][1]["deflection_deg"] = 45
    d["modules"][0]["slg_deg"][0] = 20.0  # would be a geometric problem too
    assert problems_of(d) == [("bad_deflection", "$.connections[1].deflection_deg")]


def test_alignment_of_two_free_connectors() -> None:
    cfg = parse_configuration((EXAMPLES / "paper_transition/start.json").read_text())
    goal = parse_configuration((EXAMPLES / "paper_transition/goal.json").read_text())
    ports = (Port("M_C", "C"), Port("M_R", "B"))
    start_fk = forward_kinematics(cfg)
    apart = measure_alignment(*(start_fk.port_frame(p) for p in ports))
    assert apart.position_error_mm > 50 and not apart.within()
    # the goal's joint states on the start's topology: C^C_C and C^R_C are aligned
    ready = forward_kinematics(cfg.with_joint_states(goal.slg_rad))
    m = measure_alignment(*(ready.port_frame(p) for p in ports))
    assert m.within() and int(m.quarters) == 2
    assert float(m.position_error_mm) < 1e-6 and float(m.deflection_error_rad) < 1e-9
    # tolerances are named parameters
    tight = AlignmentTolerances(position_mm=0.0, axis_rad=0.0, deflection_rad=0.0)
    assert not measure_alignment(
        start_fk.port_frame(ports[0]), start_fk.port_frame(ports[0])
    ).within(tight)


@pytest.mark.parametrize(
    ("offset_mm", "tilt_deg", "twist_deg", "ok"),
    [
        (2.9, 0, 0, True),
        (3.1, 0, 0, False),
        (0, 1.9, 0, True),
        (0, 2.1, 0, False),
        (0, 0, 4.9, True),
        (0, 0, 5.1, False),
        (0, 0, 85.0, True),
    ],
)
def test_default_tolerances_3mm_2deg_5deg(
    offset_mm: float, tilt_deg: float, twist_deg: float, ok: bool
) -> None:
    def rot(axis: int, deg: float) -> np.ndarray:
        c, s = math.cos(math.radians(deg)), math.sin(math.radians(deg))
        i, j = [(1, 2), (2, 0), (0, 1)][axis]
        r = np.eye(4)
        r[i, i], r[i, j], r[j, i], r[j, j] = c, -s, s, c
        return r

    facing = np.diag([1.0, -1.0, -1.0, 1.0])
    q = rot(2, twist_deg) @ rot(0, tilt_deg) @ facing
    q[0, 3] = offset_mm
    m = measure_alignment(np.eye(4), q)
    assert bool(m.within()) == ok
    if twist_deg == 85.0:
        assert int(m.quarters) == 1 and math.degrees(
            float(m.deflection_error_rad)
        ) == pytest.approx(5.0)


def test_assembly_valid_agrees_with_the_problem_list_over_a_batch() -> None:
    from kinematics.assembly import joint_states_from_poses
    from kinematics.assembly_validation import assembly_valid

    cfg = parse_configuration((EXAMPLES / "loop.json").read_text())
    poses = forward_kinematics(cfg).poses_rad
    np.testing.assert_allclose(joint_states_from_poses(cfg, poses), cfg.slg_rad, atol=1e-9)
    rng = np.random.default_rng(11)
    batch = poses + rng.normal(0.0, np.radians(1.5), size=(12, *poses.shape))
    batch[0] = poses  # the example itself
    slg = joint_states_from_poses(cfg, batch)
    ok = assembly_valid(forward_kinematics(cfg, slg_rad=slg))
    assert ok.shape == (12,) and ok[0]
    expected = [not geometry_problems(cfg.with_joint_states(s)) for s in slg]
    assert ok.tolist() == expected
    assert not all(expected)  # some perturbed states open the loop
