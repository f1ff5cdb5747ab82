"""Assembly forward kinematics: the mating rule, closure, batches, the worked example."""

from __future__ import annotations

import json
import math
from pathlib import Path

import numpy as np
import pytest

from kinematics.alignment import measure_alignment
from kinematics.assembly import dock_frame, forward_kinematics, mating_transform
from kinematics.constants import CONNECTOR_INDEX, TABLE_I
from kinematics.module import connector_frames, pose_to_slg, slg_to_pose
from topology import Port, parse_configuration
from topology.errors import StructureError
from topology.parts import Dock

EXAMPLES = Path(__file__).resolve().parent.parent / "examples"
L = TABLE_I.L_mm
WORKED_DEG = {  # docs/model.md's worked arrangement, as published (rounded to 0.1 deg)
    "M_P": [0.0, 11.6, -175.4, 33.8, 53.0],
    "M_R": [0.0, 33.8, -53.0, 42.4, 179.3],
    "M_C": [48.2, -19.3, -40.3, -30.0, 166.9],
}


def load(rel: str):  # type: ignore[no-untyped-def]
    return parse_configuration((EXAMPLES / rel).read_text())


def published_worked():  # type: ignore[no-untyped-def]
    """The connected state of the experiment with MODEL.md's poses exactly as printed."""
    cfg = load("paper_transition/connected.json")
    poses = np.radians([WORKED_DEG[m] for m in cfg.module_ids])
    return cfg.with_joint_states(pose_to_slg(poses))


def test_published_worked_arrangement_closes() -> None:
    """M_C's C meets M_R's B at deflection 180, to the rounding of the published poses."""
    fk = forward_kinematics(published_worked())
    cfg = fk.configuration
    k = next(i for i, c in enumerate(cfg.connections) if Port("M_R", "B") in c.ports)
    assert k in cfg.tree.off_tree
    assert fk.closure.position_error_mm[k] < 0.05
    assert math.degrees(fk.closure.axis_error_rad[k]) < 0.05
    assert fk.closure.quarters[k] == 2
    assert math.degrees(fk.closure.deflection_error_rad[k]) < 0.1
    # measured, not just expected: the nearest multiple of 90 deg is 180
    free = measure_alignment(fk.port_frame(Port("M_C", "C")), fk.port_frame(Port("M_R", "B")))
    assert int(free.quarters) == 2
    # the centres form an equilateral triangle of side 2L, tilted 40 deg from the base
    c = fk.centers_mm
    sides = [np.linalg.norm(c[a] - c[b]) for a, b in ((0, 1), (1, 2), (0, 2))]
    assert sides == pytest.approx([2 * L] * 3, abs=0.05)
    normal = np.cross(c[1] - c[0], c[2] - c[0])
    tilt = math.degrees(math.acos(abs(normal[2]) / np.linalg.norm(normal)))
    assert tilt == pytest.approx(40.0, abs=0.1)


def test_refined_examples_close_exactly_whichever_way_the_tree_runs() -> None:
    connected = forward_kinematics(load("paper_transition/connected.json"))
    goal = forward_kinematics(load("paper_transition/goal.json"))
    # the files hold degrees to 9 decimals: closure to about 1e-9 mm
    assert connected.closure.position_error_mm.max() < 1e-6
    assert goal.closure.position_error_mm.max() < 1e-6
    # in the goal M_C hangs from M_R (input C), yet sits where it did
    assert goal.configuration.topology.input_connector("M_C") == "C"
    np.testing.assert_allclose(goal.connector_frames, connected.connector_frames, atol=1e-6)


def test_docked_module_and_child_follow_the_mating_rule() -> None:
    cfg = load("chains/chain_3.json")
    fk = forward_kinematics(cfg)
    np.testing.assert_allclose(fk.centers_mm[0], [0, 0, L], atol=1e-12)
    np.testing.assert_allclose(fk.rotations[0], np.eye(3), atol=1e-12)
    for child in (1, 2):
        parent = cfg.tree.parent_module[child]
        f_p = fk.connector_frames[parent, CONNECTOR_INDEX["C"]]
        np.testing.assert_allclose(fk.module_frames[child], f_p @ mating_transform(0), atol=1e-9)
        assert np.linalg.norm(fk.centers_mm[child] - fk.centers_mm[parent]) == pytest.approx(2 * L)
        # the child's input face coincides with the parent's output face, axes opposed
        f_d = fk.connector_frames[child, CONNECTOR_INDEX["D"]]
        np.testing.assert_allclose(f_d[:3, 3], f_p[:3, 3], atol=1e-9)
        np.testing.assert_allclose(f_d[:3, 2], -f_p[:3, 2], atol=1e-12)
        np.testing.assert_allclose(f_d[:3, 0], f_p[:3, 0], atol=1e-12)  # deflection 0


@pytest.mark.parametrize("quarters", [0, 1, 2, 3])
def test_deflection_turns_the_child_about_the_mated_axis(quarters: int) -> None:
    text = (EXAMPLES / "chains/chain_2.json").read_text()
    data = json.loads(text)
    data["connections"][1]["deflection_deg"] = 90 * quarters
    fk = forward_kinematics(parse_configuration(json.dumps(data)))
    f_p = fk.connector_frames[0, CONNECTOR_INDEX["C"]]
    f_d = fk.connector_frames[1, CONNECTOR_INDEX["D"]]
    angle = math.atan2(f_d[:3, 0] @ f_p[:3, 1], f_d[:3, 0] @ f_p[:3, 0])
    assert math.isclose(
        math.remainder(angle - quarters * math.pi / 2, 2 * math.pi), 0, abs_tol=1e-9
    )
    assert fk.closure.quarters[1] == quarters and fk.closure.deflection_error_rad[1] < 1e-9


def test_a_dock_turned_and_raised_carries_its_module() -> None:
    dock = Dock.create("d", (10.0, 20.0, 30.0), (0.0, 0.0, 1.0), (0.0, 1.0, 0.0))
    frame = dock_frame(dock)
    np.testing.assert_allclose(frame[:3, :3], [[0, -1, 0], [1, 0, 0], [0, 0, 1]])
    text = (
        (EXAMPLES / "chains/chain_2.json")
        .read_text()
        .replace(
            '"position_mm": [0.0, 0.0, 0.0], "z_axis": [0.0, 0.0, 1.0], "x_axis": [1.0, 0.0, 0.0]',
            '"position_mm": [10, 20, 30], "z_axis": [0, 0, 1], "x_axis": [0, 1, 0]',
        )
    )
    fk = forward_kinematics(parse_configuration(text))
    np.testing.assert_allclose(fk.module_frames[0], frame @ mating_transform(0), atol=1e-12)


def test_batches_equal_one_at_a_time_and_poses_equal_slg() -> None:
    cfg = load("branched_tree.json")
    rng = np.random.default_rng(7)
    batch = cfg.slg_rad + rng.normal(0, 0.02, size=(3, 2, *cfg.slg_rad.shape))
    fk = forward_kinematics(cfg, slg_rad=batch)
    assert fk.module_frames.shape == (3, 2, 7, 4, 4)
    assert fk.closure.position_error_mm.shape == (3, 2, 7)
    one = forward_kinematics(cfg.with_joint_states(batch[2, 1]))
    np.testing.assert_allclose(fk.connector_frames[2, 1], one.connector_frames, atol=1e-9)
    via_poses = forward_kinematics(cfg, poses_rad=one.poses_rad)
    np.testing.assert_allclose(via_poses.connector_frames, one.connector_frames, atol=1e-9)


def test_tree_connections_close_by_construction_and_a_bent_loop_opens() -> None:
    cfg = load("loop.json")
    fk = forward_kinematics(cfg)
    on_tree = [k for k in range(len(cfg.connections)) if k not in cfg.tree.off_tree]
    assert np.all(fk.closure.position_error_mm[on_tree] < 1e-9)
    # bend M_C (a child on the loop): the loop's off-tree connection opens
    pose = fk.poses_rad.copy()
    i = cfg.topology.index_of("M_C")
    pose[i, 3] += math.radians(3.0)
    bent = forward_kinematics(cfg, poses_rad=pose)
    (k,) = cfg.tree.off_tree
    assert bent.closure.position_error_mm[k] > 3.0


def test_modules_keep_their_physical_shape_whatever_the_input() -> None:
    """A module's connector directions depend on its six SLG angles only."""
    slg = pose_to_slg(np.radians([[10.0, 20.0, 230.0, 40.0, 110.0]]))[0]
    shapes = []
    for input_connector in "ABCD":
        pose, residual = slg_to_pose(slg, input_connector)
        frames = connector_frames(pose, input_connector)
        axes = frames[:, :3, 2]
        gram = axes @ axes.T
        shapes.append(gram)
        assert residual < 1e-9
    for gram in shapes[1:]:
        np.testing.assert_allclose(gram, shapes[0], atol=1e-9)


def test_unlinked_modules_and_bad_shapes_are_refused() -> None:
    cfg = load("paper_transition/start.json").set_locked(Port("M_P", "C"), False)
    with pytest.raises(StructureError, match="'M_C'"):
        forward_kinematics(cfg)
    with pytest.raises(StructureError, match=r"\(\.\.\., 3, 6\)"):
        forward_kinematics(load("loop.json"), slg_rad=np.zeros((2, 6)))


def test_unlinked_modules_get_nan_geometry_when_asked_and_the_rest_is_unchanged() -> None:
    # what the simulator needs after a wrong release: the linked modules' frames as
    # before, NaN for the one that hangs from no dock
    whole = load("paper_transition/start.json")
    cfg = whole.set_locked(Port("M_P", "C"), False)
    fk = forward_kinematics(cfg, unlinked="nan")
    ref = forward_kinematics(whole)
    c = cfg.module_ids.index("M_C")
    linked = [i for i in range(3) if i != c]
    np.testing.assert_allclose(fk.module_frames[linked], ref.module_frames[linked], atol=1e-12)
    assert np.isnan(fk.module_frames[c]).all() and np.isnan(fk.connector_frames[c]).all()
    assert np.isnan(fk.poses_rad[c]).all() and np.isnan(fk.pose_residual_rad[c])
    topo_only = forward_kinematics(cfg.topology, poses_rad=ref.poses_rad, unlinked="nan")
    np.testing.assert_allclose(topo_only.module_frames[linked], ref.module_frames[linked])
    with pytest.raises(StructureError, match="needs slg_rad or poses_rad"):
        forward_kinematics(cfg.topology)


def test_empty_and_dock_only_configurations() -> None:
    from kinematics.assembly_validation import assembly_valid, geometry_problems
    from kinematics.collision import find_collisions

    head = '{"format": "modur-configuration", "version": 1'
    for text in (head + "}", head + ', "docks": [{"id": "d", "position_mm": [0, 0, 0]}]}'):
        cfg = parse_configuration(text)
        fk = forward_kinematics(cfg)
        assert fk.centers_mm.shape == (0, 3) and fk.closure.position_error_mm.shape == (0,)
        assert (
            find_collisions(fk) == [] and geometry_problems(cfg) == [] and bool(assembly_valid(fk))
        )
    single = load("chains/chain_2.json").disconnect(Port("m1", "C"))  # m2 hangs from nothing
    with pytest.raises(StructureError):
        forward_kinematics(single)
