"""One module's kinematics: conversions, forward kinematics, frames, relabeling."""

from __future__ import annotations

import math

import numpy as np
import pytest
from hypothesis import given
from hypothesis import strategies as st

from kinematics.calibration import SlgCalibration, estimate_unfold_error
from kinematics.constants import CONNECTOR_INDEX, SLG_TYPES, TABLE_I, slg_design
from kinematics.constraints import valid_poses
from kinematics.module import (
    connector_frames,
    interpolate_poses,
    physical_vectors,
    pose_from_vectors,
    pose_to_slg,
    pose_to_vectors,
    slg_to_pose,
    vectors_to_slg,
    wrap_pose,
)
from tests.strategies import valid_pose_sampled
from topology.errors import PoseInputError

#: The worked arrangement of docs/model.md (deg): M_P, M_R, M_C.
WORKED_DEG = np.array(
    [[0, 11.6, -175.4, 33.8, 53.0], [0, 33.8, -53.0, 42.4, 179.3], [48.2, -19.3, -40.3, -30, 166.9]]
)
INPUTS = "ABCD"


def _angle_diff(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    return np.abs((a - b + np.pi) % (2 * np.pi) - np.pi)


def test_design_calculator_reports_its_gap_to_table_i() -> None:
    d = slg_design()
    assert math.degrees(d.delta_col_rad) == pytest.approx(20.0)
    assert d.l_mm == 28
    assert d.L_mm == pytest.approx(75.76, abs=0.01)
    assert d.R_mm == pytest.approx(23.07, abs=0.01)
    assert d.L_vs_table_mm == pytest.approx(75.76 - 98.26, abs=0.01)
    built = slg_design(l_mm=TABLE_I.l_mm)
    assert built.L_mm == pytest.approx(83.88, abs=0.01)
    assert built.R_mm == pytest.approx(26.03, abs=0.01)


def test_pose_vectors_follow_the_model_frame() -> None:
    v = pose_to_vectors(np.radians([30.0, 10.0, 200.0, -20.0, 80.0]))
    assert np.allclose(np.linalg.norm(v, axis=-1), 1.0)
    assert np.allclose(v[3], [0, 0, -1])  # D at -z
    assert abs(v[0, 1]) < 1e-15 and v[0, 0] > 0  # A at azimuth 0
    slg = np.degrees(vectors_to_slg(v))
    # delta_XD = 90 + phi_X
    assert slg[2] == pytest.approx(120.0) and slg[4] == pytest.approx(100.0)
    assert slg[5] == pytest.approx(70.0)


@pytest.mark.parametrize("input_connector", INPUTS)
def test_worked_poses_round_trip_for_every_input(input_connector: str) -> None:
    pose = np.radians(WORKED_DEG)
    slg = pose_to_slg(pose, input_connector)
    back, residual = slg_to_pose(slg, input_connector)
    assert np.max(_angle_diff(back, wrap_pose(pose))) < 1e-9
    assert np.max(residual) < 1e-9


@given(valid_pose_sampled(), st.sampled_from(INPUTS))
def test_round_trip_pose_slg_pose(pose: np.ndarray, input_connector: str) -> None:
    back, residual = slg_to_pose(pose_to_slg(pose, input_connector), input_connector)
    assert np.max(_angle_diff(back, wrap_pose(pose))) < 1e-7
    assert residual < 1e-8


def test_forward_kinematics_is_well_behaved_near_180_deg() -> None:
    # A nearly opposite D (delta_AD = 178 deg) and B nearly opposite C.
    pose = np.radians([88.0, 10.0, 200.0, 20.0, 90.0])
    slg = pose_to_slg(pose)
    assert math.degrees(slg[2]) == pytest.approx(178.0)
    back, residual = slg_to_pose(slg)
    assert np.max(_angle_diff(back, pose)) < 1e-8 and residual < 1e-10
    # exactly at 180 deg for delta_AD the fit still returns a pose with the measured angles
    flat = pose_to_slg(np.radians([90.0, 10.0, 200.0, 20.0, 90.0]))
    back, residual = slg_to_pose(flat)
    assert residual < 1e-6
    assert np.allclose(pose_to_slg(back), flat, atol=1e-6)


def test_noisy_angles_give_a_residual_of_the_noise_size() -> None:
    rng = np.random.default_rng(7)
    pose = np.radians(WORKED_DEG)
    slg = pose_to_slg(pose)
    noisy = slg + rng.normal(0.0, math.radians(1.0), size=(200, 3, 6))
    back, residual = slg_to_pose(noisy)
    assert back.shape == (200, 3, 5) and residual.shape == (200, 3)
    assert 0.2 < math.degrees(float(np.median(residual))) < 1.0
    assert math.degrees(float(np.median(_angle_diff(back, wrap_pose(pose))))) < 1.5


def test_forward_kinematics_rejects_bad_input() -> None:
    with pytest.raises(PoseInputError, match="six SLG angles"):
        slg_to_pose(np.zeros(5))
    with pytest.raises(PoseInputError, match="finite"):
        slg_to_pose(np.full(6, np.nan))
    with pytest.raises(PoseInputError, match="input connector"):
        pose_to_slg(np.zeros(5), "E")


@given(valid_pose_sampled(), st.sampled_from(INPUTS))
def test_relabeling_keeps_the_shape_and_validity(pose: np.ndarray, input_connector: str) -> None:
    # The same physical shape described from another input connector: same SLG
    # angles, same validity.
    slg = pose_to_slg(pose, "D")
    other, residual = slg_to_pose(slg, input_connector)
    assert residual < 1e-8
    assert np.allclose(pose_to_slg(other, input_connector), slg, atol=1e-8)
    assert bool(valid_poses(other))


def test_physical_vectors_follow_the_relabeling_table() -> None:
    pose = np.radians(WORKED_DEG[0])
    roles = pose_to_vectors(pose)  # role order A, B, C, D
    # input A: A plays D, D plays A, C plays B, B plays C
    phys = physical_vectors(pose, "A")
    assert np.allclose(phys[CONNECTOR_INDEX["A"]], roles[3])
    assert np.allclose(phys[CONNECTOR_INDEX["D"]], roles[0])
    assert np.allclose(phys[CONNECTOR_INDEX["C"]], roles[1])
    assert np.allclose(phys[CONNECTOR_INDEX["B"]], roles[2])


def _tangent(p: np.ndarray, q: np.ndarray) -> np.ndarray:
    t = q - np.sum(p * q, -1, keepdims=True) * p
    return t / np.linalg.norm(t, axis=-1, keepdims=True)


def _partner(c: str, kind: str) -> str:
    edge = next(e for e in SLG_TYPES[kind] if c in e)
    return edge[1] if edge[0] == c else edge[0]


@given(valid_pose_sampled())
def test_handedness_is_inner_outer_middle_counter_clockwise(pose: np.ndarray) -> None:
    v = physical_vectors(pose)
    for c in "ABCD":
        p = v[CONNECTOR_INDEX[c]]
        t = {k: _tangent(p, v[CONNECTOR_INDEX[_partner(c, k)]]) for k in SLG_TYPES}
        for a, b in (("inner", "outer"), ("outer", "middle"), ("middle", "inner")):
            assert np.dot(np.cross(t[a], t[b]), p) > 0, (c, a, b)


@given(valid_pose_sampled())
def test_connector_frames_are_right_handed_and_outer_aligned(pose: np.ndarray) -> None:
    frames = connector_frames(pose)
    v = physical_vectors(pose)
    for k in range(4):
        r = frames[k, :3, :3]
        assert np.allclose(r.T @ r, np.eye(3), atol=1e-9)
        assert np.linalg.det(r) == pytest.approx(1.0)
        assert np.allclose(frames[k, :3, 3], TABLE_I.L_mm * v[k])
    # x_O = x_D, z_O = -z_D for the input D
    assert np.allclose(frames[3, :3, 0], [1, 0, 0], atol=1e-9)
    assert np.allclose(frames[3, :3, 2], [0, 0, -1])


@given(valid_pose_sampled())
def test_eq6_is_the_spherical_angle_at_c(pose: np.ndarray) -> None:
    phi_b, theta_b, phi_c, theta_c = pose[1], pose[2], pose[3], pose[4]
    if abs(phi_c) < math.radians(1.0):
        return  # eq. (6) is singular there; its second branch is wrong (docs/model.md)
    d_bc = pose_to_slg(pose)[3]
    eq6 = (math.cos(phi_b) * math.cos(theta_c - theta_b) - math.cos(d_bc) * math.cos(phi_c)) / (
        math.sin(d_bc) * math.sin(phi_c)
    )
    v = physical_vectors(pose)
    c = v[2]
    frame_x = connector_frames(pose)[2, :3, 0]  # x_C points along SLG_BC towards B
    towards_d = _tangent(c, v[3])
    angle = math.atan2(np.dot(np.cross(towards_d, frame_x), c), np.dot(towards_d, frame_x))
    assert math.cos(angle) == pytest.approx(eq6, abs=1e-9)


def test_a_moves_on_a_120_deg_arc() -> None:
    # phi_A beyond 90 deg is A past the pole, the same points as azimuth 180
    phi_a = np.radians(np.arange(-60.0, 90.25, 0.25))
    d_ad = pose_to_slg(np.column_stack([phi_a, np.zeros((len(phi_a), 4))]))[:, 2]
    inside = (d_ad >= TABLE_I.delta_min_rad - 1e-12) & (d_ad <= TABLE_I.delta_max_rad + 1e-12)
    reached = np.degrees(phi_a[inside])
    assert reached.min() == pytest.approx(-30.0) and reached.max() == pytest.approx(90.0)
    assert reached.max() - reached.min() == pytest.approx(120.0)


def test_pose_from_vectors_inverts_pose_to_vectors_in_any_frame() -> None:
    pose = np.radians(WORKED_DEG)
    rng = np.random.default_rng(1)
    q, _ = np.linalg.qr(rng.normal(size=(3, 3)))
    q *= np.sign(np.linalg.det(q))
    rotated = pose_to_vectors(pose) @ q.T
    assert np.max(_angle_diff(pose_from_vectors(rotated), wrap_pose(pose))) < 1e-9


def test_interpolation_is_linear_in_pose_space_and_short_way_round() -> None:
    a = np.radians([0.0, 10.0, 350.0, 20.0, 90.0])
    b = np.radians([10.0, 20.0, 10.0, 30.0, 100.0])
    path = interpolate_poses(a, b, 5)
    assert path.shape == (5, 5)
    assert np.allclose(path[0], a) and np.allclose(wrap_pose(path[-1]), wrap_pose(b))
    assert np.allclose(np.degrees(np.diff(path[:, 2])), 5.0)  # 350 -> 370, not down to 10
    with pytest.raises(PoseInputError):
        interpolate_poses(a, b, 1)


def test_calibration_offsets_and_unfold_estimate() -> None:
    cal = SlgCalibration()
    actual = pose_to_slg(np.radians(WORKED_DEG[0]))
    sensed = cal.sensed_from_actual(actual)
    assert np.allclose(sensed, actual - math.radians(40.0))
    assert np.allclose(cal.actual_from_sensed(sensed), actual)
    clean = estimate_unfold_error(actual)
    assert float(clean.rms_rad) < 1e-9
    sagging = actual.copy()
    sagging[3] += math.radians(6.0)  # SLG_BC unfolds 6 deg further under load
    est = estimate_unfold_error(sagging)
    assert math.degrees(float(est.rms_rad)) > 0.5
    # what is left after removing the estimate is a consistent shape
    assert float(estimate_unfold_error(sagging - est.delta_e_rad).rms_rad) < 1e-8
    measured = SlgCalibration.from_reference(sensed, actual)
    assert np.allclose(measured.offset_rad, math.radians(40.0))
    with pytest.raises(ValueError, match="six"):
        SlgCalibration((0.0,) * 5)
