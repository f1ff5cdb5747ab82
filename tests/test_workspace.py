"""Workspace of B and C: golden figures, the closed form, seeds, fixed connectors."""

from __future__ import annotations

import json
import math
from pathlib import Path
from typing import Any

import numpy as np
import pytest
from hypothesis import given
from hypothesis import strategies as st

from kinematics._workspace_sampler import Sampler
from kinematics.constraints import ConstraintLimits, valid_poses
from kinematics.workspace import (
    SphereGrid,
    _sampling_box,
    connector_band,
    pair_workspace,
    workspace,
)
from topology.errors import InputError

GOLDEN = json.loads((Path(__file__).parent / "golden" / "workspace.json").read_text("utf-8"))
R5 = math.radians(5.0)
R10 = math.radians(10.0)
NO_CENTRE = ConstraintLimits(require_centre_inside=False)


def _limits(spec: dict[str, Any]) -> ConstraintLimits:
    kw: dict[str, Any] = {}
    for key, value in spec.items():
        kw[key.replace("_deg", "_rad")] = math.radians(value) if key.endswith("_deg") else value
    return ConstraintLimits(**kw)


def _rad(pos: list[float] | None) -> tuple[float, float] | None:
    return None if pos is None else (math.radians(pos[0]), math.radians(pos[1]))


@pytest.mark.parametrize("case", GOLDEN["workspace"], ids=lambda c: c["name"])
def test_golden_workspace_figures(case: dict[str, Any]) -> None:
    result = workspace(
        case["connector"],
        fix_a_rad=None if case["fix_a_deg"] is None else math.radians(case["fix_a_deg"]),
        fix_other_rad=_rad(case["fix_other_deg"]),
        limits=_limits(case["limits"]),
        resolution_rad=math.radians(case["resolution_deg"]),
    )
    assert result.method == case["method"]
    assert result.converged
    # cell-centre results are deterministic; sampled ones may move a little with
    # numerically different but equivalent code, never by much
    tol = 1e-6 if result.method == "cell-centre" else 2e-3
    assert result.ws == pytest.approx(case["ws"], abs=tol)


def _rectangle(grid: SphereGrid, limits: ConstraintLimits) -> np.ndarray:
    """Cells that meet phi >= delta_min - 90 deg, gap_min <= theta <= 180 deg."""
    res = grid.resolution_rad
    lat_hi = -0.5 * math.pi + (np.arange(grid.n_lat) + 1) * res
    lon_lo, lon_hi = np.arange(grid.n_lon) * res, (np.arange(grid.n_lon) + 1) * res
    rows = lat_hi > connector_band(limits)[0] + 1e-12
    cols = (lon_hi > limits.gap_min_rad + 1e-12) & (lon_lo < math.pi - 1e-12)
    return rows[:, None] & cols[None, :]


@pytest.mark.parametrize(
    "limits",
    [
        ConstraintLimits(),
        ConstraintLimits(delta_min_rad=math.radians(50)),
        ConstraintLimits(gap_min_rad=math.radians(12)),
        ConstraintLimits(gap_min_rad=math.radians(30)),
    ],
    ids=["default", "delta_min 50", "gap 12", "gap 30"],
)
def test_with_the_centre_inside_c_reaches_exactly_the_band_beyond_the_gap_at_d(
    limits: ConstraintLimits,
) -> None:
    # Necessary: phi_C >= delta_min - 90 (SLG_CD), theta_C in (0, 180) (centre inside
    # and handedness), theta_C >= gap_min (arms DA and DC at D). The sampler shows
    # they are sufficient for delta_min <= 60 deg (from 65 deg on, A's shorter arc
    # cannot keep its distance from C near theta = 0): the sampler reaches every such
    # cell and no other.
    result = workspace("C", limits=limits, resolution_rad=R5)
    expected = _rectangle(result.grid, limits)
    assert np.array_equal(result.reached, expected)
    continuum = (
        (1 - math.sin(connector_band(limits)[0])) / 2 * (1 - limits.gap_min_rad / math.pi) / 2
    )
    assert result.ws >= continuum - 1e-12  # cells that touch it cover at least its area


def test_default_continuum_value_is_36_4_percent() -> None:
    lim = ConstraintLimits()
    continuum = (1 - math.sin(connector_band(lim)[0])) / 2 * (1 - lim.gap_min_rad / math.pi) / 2
    assert 100 * continuum == pytest.approx(36.406, abs=0.001)


@pytest.mark.parametrize(
    ("fix_a", "limits", "refine"),
    [
        (None, ConstraintLimits(), True),
        (0.3, ConstraintLimits(), True),
        (None, NO_CENTRE, True),
        (1.0, NO_CENTRE, True),
        # uniform samples alone: only with the centre condition, without it they do
        # not converge in reasonable time (docs/workspace.md)
        (None, ConstraintLimits(), False),
        (0.3, ConstraintLimits(), False),
    ],
    ids=["free", "A fixed", "free, no centre", "A fixed, no centre", "uniform", "uniform, A fixed"],
)
def test_result_does_not_depend_on_the_seed(
    fix_a: float | None, limits: ConstraintLimits, refine: bool
) -> None:
    ws = [
        workspace("C", fix_a_rad=fix_a, limits=limits, resolution_rad=R5, seed=s, refine=refine).ws
        for s in range(4)
    ]
    assert max(ws) - min(ws) < 0.005


def test_convergence_is_reported() -> None:
    r = workspace("C", resolution_rad=R5, seed=3)
    assert r.method == "sampled" and r.converged and r.refined
    assert r.history[-1] == (r.samples, r.ws)
    assert r.samples >= r.uniform_samples >= r.valid_samples > 0
    # 2592 cells x 128 -> 2**19 uniform samples first, doubled after each round
    assert r.uniform_samples == (1 << 19) * 2 ** (len(r.history) - 1)
    assert 0 <= r.last_gain < r.tolerance
    capped = workspace("C", resolution_rad=R5, refine=False, tolerance=1e-9, max_samples=1 << 18)
    assert not capped.converged and capped.uniform_samples <= 1 << 18


@pytest.mark.parametrize("limits", [ConstraintLimits(), NO_CENTRE], ids=["centre", "no centre"])
def test_every_reached_cell_is_backed_by_a_valid_pose_in_it(limits: ConstraintLimits) -> None:
    grid = SphereGrid(math.radians(4))
    sampler = Sampler(2, grid, limits, _sampling_box("C", None, None, limits), 7)
    sampler.draw_until(1 << 17)
    sampler.refine()
    cells = np.flatnonzero(sampler.flat)
    w = sampler.witness[cells]  # (phi_A, z_B, theta_B, z_C, theta_C)
    poses = np.column_stack([w[:, 0], np.arcsin(w[:, 1]), w[:, 2], np.arcsin(w[:, 3]), w[:, 4]])
    assert valid_poses(poses, limits).all()
    i = np.floor((poses[:, 3] + math.pi / 2) / grid.resolution_rad).astype(int)
    j = np.floor(poses[:, 4] / grid.resolution_rad).astype(int)
    assert np.array_equal(i * grid.n_lon + j, cells)


def _centre_poses(grid: SphereGrid, phi_a: float, b: tuple[float, float]) -> np.ndarray:
    lat, lon = np.meshgrid(grid.lat_centres_rad, grid.lon_centres_rad, indexing="ij")
    poses = np.empty((*grid.shape, 5))
    poses[..., 0], poses[..., 1], poses[..., 2] = phi_a, b[0], b[1]
    poses[..., 3], poses[..., 4] = lat, lon
    return poses


_phi_a = st.floats(-math.pi / 6, math.radians(85))
# Not exactly at a pole: there the arc to D is a half circle in no particular plane and
# whether it crosses another arc is rounding noise (docs/model.md keeps a margin to 180).
_position = st.tuples(st.floats(-math.pi / 2 + 1e-6, math.pi / 2 - 1e-6), st.floats(0, 2 * math.pi))


@given(_phi_a, _position, st.sampled_from([ConstraintLimits(), NO_CENTRE]))
def test_both_fixed_is_the_constraint_check_at_every_cell_centre(
    phi_a: float, b: tuple[float, float], limits: ConstraintLimits
) -> None:
    result = workspace("C", fix_a_rad=phi_a, fix_other_rad=b, limits=limits, resolution_rad=R5)
    expected = valid_poses(_centre_poses(result.grid, phi_a, b), limits)
    assert result.method == "cell-centre" and result.seed is None
    assert np.array_equal(result.reached, expected)
    assert result.ws == pytest.approx(result.grid.area_of(expected))


@given(_phi_a, _position)
def test_b_with_c_fixed_is_the_mirror_image_of_c_with_b_fixed(
    phi_a: float, pos: tuple[float, float]
) -> None:
    phi, theta = pos
    c = workspace("C", fix_a_rad=phi_a, fix_other_rad=(phi, -theta), resolution_rad=R5)
    b = workspace("B", fix_a_rad=phi_a, fix_other_rad=(phi, theta), resolution_rad=R5)
    # theta -> -theta maps longitude column j to n_lon - 1 - j; cells whose centre lies
    # within rounding of a constraint boundary may differ
    assert np.sum(b.reached != c.reached[:, ::-1]) <= 2
    assert b.ws == pytest.approx(c.ws, abs=2e-3)


def test_freeing_a_connector_only_adds_to_the_workspace() -> None:
    free = workspace("C", resolution_rad=R5)
    for phi_a in np.radians([-30.0, 0.0, 45.0, 80.0]):
        a_fixed = workspace("C", fix_a_rad=float(phi_a), resolution_rad=R5)
        assert not np.any(a_fixed.reached & ~free.reached)
        for b in np.radians([[-20.0, 240.0], [20.0, 200.0], [40.0, 300.0]]):
            both = workspace(
                "C", fix_a_rad=float(phi_a), fix_other_rad=(b[0], b[1]), resolution_rad=R5
            )
            assert not np.any(both.reached & ~a_fixed.reached)
            b_only = workspace("C", fix_other_rad=(b[0], b[1]), resolution_rad=R5)
            assert not np.any(both.reached & ~b_only.reached)


@pytest.mark.parametrize(
    ("fix_a", "b", "why"),
    [
        (math.pi / 2, None, "A antipodal to D: the arm of SLG_AD at D has no direction"),
        (0.0, (0.0, math.radians(90)), "B on C's side of the plane DOA"),
        (None, (math.radians(-40), math.radians(240)), "B below its band"),
    ],
)
def test_impossible_fixed_positions_have_no_workspace(
    fix_a: float | None, b: tuple[float, float] | None, why: str
) -> None:
    assert workspace("C", fix_a_rad=fix_a, fix_other_rad=b, resolution_rad=R5).ws == 0.0, why


def test_pair_workspace_matches_single_measurements() -> None:
    grid = SphereGrid(R5)
    a = np.radians([-30.0, 10.0, 60.0])
    b = np.radians([[0.0, 240.0], [30.0, 270.0], [-35.0, 240.0]])
    ws = pair_workspace("C", a, b, grid=grid)
    nonzero = pair_workspace("C", a, b, grid=grid, nonzero_only=True)
    for i, phi_a in enumerate(a):
        for j, pos in enumerate(b):
            single = workspace(
                "C", fix_a_rad=float(phi_a), fix_other_rad=(pos[0], pos[1]), resolution_rad=R5
            )
            assert ws[i, j] == pytest.approx(single.ws, abs=1e-12)
            assert (nonzero[i, j] > 0) == (single.ws > 0)


@pytest.mark.parametrize(
    ("kwargs", "message"),
    [
        ({"connector": "D"}, "connector 'D'"),
        ({"resolution_rad": math.radians(7)}, "must divide 180"),
        ({"resolution_rad": float("nan")}, "must divide 180"),
        ({"fix_a_rad": math.radians(95)}, "A's arc"),
        ({"fix_other_rad": (float("nan"), 0.0)}, "fix_other_rad"),
        ({"seed": -1}, "seed -1"),
        ({"tolerance": 0.0}, "tolerance"),
        ({"initial_samples": 10, "max_samples": 5}, "initial_samples"),
    ],
)
def test_bad_arguments_raise_input_errors(kwargs: dict[str, Any], message: str) -> None:
    with pytest.raises(InputError, match=message):
        workspace(**kwargs)


@pytest.mark.slow
@pytest.mark.parametrize("refine", [True, False], ids=["refined", "uniform only"])
def test_full_resolution_converges_independently_of_the_seed(refine: bool) -> None:
    runs = [workspace("C", seed=s, refine=refine) for s in range(3)]
    assert all(r.converged for r in runs)
    ws = [r.ws for r in runs]
    assert max(ws) - min(ws) < 0.005
    # the touched 2-deg cells of the band beyond the gap: 60 rows x 88 columns
    assert all(abs(w - 0.75 * 88 / 180) < 0.005 for w in ws)


@pytest.mark.slow
def test_full_resolution_without_the_centre_condition() -> None:
    ws = [workspace("C", limits=NO_CENTRE, seed=s).ws for s in range(3)]
    assert max(ws) - min(ws) < 0.005
    assert min(ws) > 0.70 and max(ws) < 0.73


def test_centre_on_a_face_is_decided_the_same_however_rounded() -> None:
    # B and C at opposite azimuths: D, B, C on one great circle, the centre on the face
    # DBC, so not strictly inside. Two roundings of the same pose must agree.
    grid = SphereGrid(math.radians(10))
    exact = (math.radians(25.0), math.radians(245.0))
    centre = (float(grid.lat_centres_rad[11]), float(grid.lon_centres_rad[24]))
    assert exact != centre and np.allclose(exact, centre, atol=1e-15)
    poses = np.array([[0.0, *b, math.radians(15.0), math.radians(65.0)] for b in (exact, centre)])
    assert not valid_poses(poses).any()
    masks = [
        workspace("C", fix_a_rad=0.0, fix_other_rad=b, resolution_rad=R10).reached
        for b in (exact, centre)
    ]
    assert np.array_equal(*masks)
