"""The four module constraints: known poses, the kernel against numpy, invariances."""

from __future__ import annotations

import math

import numpy as np
import pytest
from hypothesis import assume, given
from hypothesis import strategies as st

from kinematics.constraints import (
    CONSTRAINT_NAMES,
    ConstraintLimits,
    check_poses,
    check_vectors,
    check_vectors_reference,
    valid_one,
    valid_poses,
    violations,
)
from kinematics.module import physical_vectors, pose_to_slg, pose_to_vectors, slg_to_pose
from tests.strategies import any_pose, valid_pose_sampled
from tests.test_module import WORKED_DEG

NO_CENTRE = ConstraintLimits(require_centre_inside=False)


def test_worked_transition_poses_are_valid() -> None:
    assert violations(np.radians(WORKED_DEG)) == [[], [], []]


@pytest.mark.parametrize(
    ("pose_deg", "limits", "expected"),
    [
        # C at phi = -32 deg: SLG_CD at 58 deg, below 60
        ([30, 30, 240, -32, 120], ConstraintLimits(), ["edge_range"]),
        # a regular tetrahedron breaks nothing
        ([19.47, 19.47, 240, 19.47, 120], ConstraintLimits(), []),
        # A, B, C on D's equator: the centre is not strictly inside
        ([0, 0, 240, 0, 120], ConstraintLimits(), ["clearance"]),
        # valid by default, but two arms closer than a 40-deg gap somewhere
        ([-21, 67, 182, 4, 175], ConstraintLimits(), []),
        ([-21, 67, 182, 4, 175], ConstraintLimits(gap_min_rad=math.radians(40)), ["clearance"]),
        # the mirror image of the regular tetrahedron: B and C swapped sides
        ([19.47, 19.47, 120, 19.47, 240], NO_CENTRE, ["handedness"]),
        # opposite arcs crossing, centre condition off
        ([50.5, -6.4, 203.1, -21.8, 13.6], NO_CENTRE, ["crossing"]),
    ],
)
def test_known_poses(pose_deg: list[float], limits: ConstraintLimits, expected: list[str]) -> None:
    assert violations(np.radians([pose_deg]), limits) == [expected]


def _unit(*xyz: float) -> np.ndarray:
    v = np.array(xyz, dtype=float)
    return v / np.linalg.norm(v)


@pytest.mark.parametrize("azimuth_deg", [45.0, 135.0, 225.0])
def test_crossing_is_the_intersection_of_opposite_arcs(azimuth_deg: float) -> None:
    # Arc AB: a quarter of the equator from x to y. Arc CD: a meridian segment at the
    # given azimuth from z = -0.6 to z = +0.6. They meet only at azimuth 45.
    c, s = math.cos(math.radians(azimuth_deg)), math.sin(math.radians(azimuth_deg))
    v = np.stack([_unit(1, 0, 0), _unit(0, 1, 0), _unit(c, s, 0.6), _unit(c, s, -0.6)])
    for check in (check_vectors, lambda x, lim: check_vectors_reference(x[None], lim)):
        crossing = bool(np.asarray(check(v, NO_CENTRE)["crossing"]).ravel()[0])
        assert crossing == (azimuth_deg == 45.0)


def test_tolerance_admits_poses_rounded_to_a_tenth_of_a_degree() -> None:
    at_59_99 = pose_to_slg(np.radians(WORKED_DEG[0]))
    assert math.degrees(at_59_99[1]) == pytest.approx(59.99, abs=0.005)
    strict = ConstraintLimits(tol_rad=0.0)
    assert violations(np.radians(WORKED_DEG[:1]), strict) == [["edge_range"]]


def test_kernel_matches_numpy_reference_on_a_large_batch() -> None:
    rng = np.random.default_rng(11)
    n = 200_000
    poses = np.column_stack(
        [
            rng.uniform(-math.pi / 6, math.pi / 2, n),
            np.arcsin(rng.uniform(-1, 1, n)),
            rng.uniform(0, 2 * math.pi, n),
            np.arcsin(rng.uniform(-1, 1, n)),
            rng.uniform(0, 2 * math.pi, n),
        ]
    )
    for limits in (ConstraintLimits(), NO_CENTRE, ConstraintLimits(delta_min_rad=0.5)):
        fast = check_poses(poses, limits)
        ref = check_vectors_reference(pose_to_vectors(poses), limits)
        for name in CONSTRAINT_NAMES:
            assert np.array_equal(fast[name], ref[name]), name
            assert 0.0 < fast[name].mean() < 1.0 or name == "crossing"


def test_the_early_exit_sweep_test_agrees_with_the_named_predicates() -> None:
    # valid_one (the workspace sweeps' test) and violation_mask share the predicates;
    # their verdicts must be equal exactly on random poses, valid or not
    rng = np.random.default_rng(5)
    poses = rng.uniform(
        np.radians([-30, -30, 0, -30, 0]), np.radians([90, 90, 360, 90, 360]), (20000, 5)
    )
    vectors = pose_to_vectors(poses)
    scratch = np.empty((3, 3))
    for limits in (ConstraintLimits(), NO_CENTRE):
        args = limits.kernel_args()
        fast = np.array([valid_one(np.ascontiguousarray(v), scratch, *args) for v in vectors])
        expected = valid_poses(poses, limits)
        assert np.array_equal(fast, expected) and 0.01 < expected.mean() < 0.9


@given(any_pose, st.sampled_from("ABCD"))
def test_constraints_do_not_depend_on_the_input_connector(pose: np.ndarray, inp: str) -> None:
    # Describe the same physical shape from another input: every predicate agrees.
    slg = pose_to_slg(pose)
    # degenerate shapes (coincident or antipodal connectors) have no unique description
    assume(np.all((slg > 0.02) & (slg < math.pi - 0.02)))
    v = pose_to_vectors(pose)  # and no three connectors on one great circle
    assume(
        all(
            abs(np.dot(v[t[0]], np.cross(v[t[1]], v[t[2]]))) > 1e-6
            for t in ((0, 1, 2), (0, 1, 3), (0, 2, 3), (1, 2, 3))
        )
    )
    other, residual = slg_to_pose(slg, inp)
    assume(residual < 1e-9)
    for limits in (ConstraintLimits(), NO_CENTRE):
        a, b = check_poses(pose, limits), check_poses(other, limits)
        if np.min(np.abs(np.cos(slg) - math.cos(limits.delta_min_rad))) < 1e-9:
            continue  # exactly on a limit
        # ``other`` is the right-handed one of the shape and its mirror image
        assert not b["handedness"]
        for name in ("edge_range", "clearance", "crossing"):
            assert bool(a[name]) == bool(b[name]), name


@given(valid_pose_sampled(), st.permutations(range(4)))
def test_even_permutations_of_physical_vectors_keep_validity(
    pose: np.ndarray, perm: list[int]
) -> None:
    v = physical_vectors(pose)[list(perm)]
    parity = np.linalg.det(np.eye(4)[list(perm)])
    result = check_vectors(v)
    assert not result["edge_range"] and not result["crossing"]
    assert bool(result["handedness"]) == (parity < 0)


@given(valid_pose_sampled())
def test_with_centre_inside_crossing_never_fails(pose: np.ndarray) -> None:
    assert not check_poses(pose)["crossing"]


def test_limits_reject_nonsense() -> None:
    with pytest.raises(ValueError, match="delta_min"):
        ConstraintLimits(delta_min_rad=2.0, delta_max_rad=1.0)
    with pytest.raises(ValueError, match="gap_min"):
        ConstraintLimits(gap_min_rad=3.0)
    with pytest.raises(ValueError, match="finite"):
        ConstraintLimits(tol_rad=float("nan"))


def test_batch_shapes_are_kept() -> None:
    poses = np.radians(np.broadcast_to(WORKED_DEG, (4, 3, 5)))
    assert valid_poses(poses).shape == (4, 3)
    assert check_poses(poses)["clearance"].shape == (4, 3)
