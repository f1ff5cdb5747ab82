"""The data behind Fig. 4: WSA, WSB, heatmaps and diagrams, against golden values."""

from __future__ import annotations

import json
import math
from pathlib import Path
from typing import Any

import numpy as np
import pytest

from kinematics.workspace import SphereGrid, workspace
from kinematics.workspace_figures import (
    DEFAULT_A_GRID_RAD,
    DEFAULT_SELECTED_A_RAD,
    Figure4Data,
    figure4_data,
    wsa_wsb,
)

GOLDEN: dict[str, Any] = json.loads(
    (Path(__file__).parent / "golden" / "workspace.json").read_text("utf-8")
)["figure4"]
R10 = math.radians(10.0)


@pytest.fixture(scope="module")
def coarse() -> Figure4Data:
    return figure4_data(b_resolution_rad=R10, c_resolution_rad=R10, resolution_rad=R10)


@pytest.mark.parametrize(
    ("name", "get", "tol"),
    [
        ("wsa", lambda d: d.maps.wsa, 1e-4),
        ("wsa_mean", lambda d: d.maps.wsa_mean, 1e-6),
        ("wsb_sum", lambda d: d.maps.wsb.sum(), 1e-6),
        ("wsb_full_area", lambda d: d.maps.b_grid.area_of(d.maps.wsb >= 1 - 1e-12), 1e-6),
        ("ws_b_fixed", lambda d: [[r.ws for r in row] for row in d.fixed], 1e-6),
        # sampled: stable for a seed, allowed to move a little
        ("ws_free", lambda d: d.free.ws, 2e-3),
        ("ws_b_free", lambda d: [r.ws for r in d.star], 2e-3),
    ],
)
def test_golden_figure4_values(coarse: Figure4Data, name: str, get: Any, tol: float) -> None:
    assert np.asarray(get(coarse), dtype=float) == pytest.approx(
        np.asarray(GOLDEN[name], dtype=float), abs=tol
    )


def test_wsa_and_wsb_follow_their_definitions(coarse: Figure4Data) -> None:
    m = coarse.maps
    assert np.allclose(m.wsa, m.ws_ab.sum(axis=(1, 2)))
    assert np.allclose(m.wsb, (m.ws_ab > 0).mean(axis=0))
    assert np.all((m.wsb >= 0) & (m.wsb <= 1))
    # B outside its band (phi_B < -30 deg) or on C's side (theta_B < 180 deg) never works
    lat = np.degrees(m.b_grid.lat_centres_rad)
    lon = np.degrees(m.b_grid.lon_centres_rad)
    assert not m.wsb[lat < -30].any() and not m.wsb[:, lon < 180].any()
    # the A grid stops short of the degenerate end of the arc (A antipodal to D)
    assert np.degrees(DEFAULT_A_GRID_RAD) == pytest.approx(list(range(-30, 81, 10)))
    assert np.all(m.wsa > 0)


def test_heatmaps_and_diagrams_agree_with_the_sweep(coarse: Figure4Data) -> None:
    m = coarse.maps
    for k, phi_a in enumerate(DEFAULT_SELECTED_A_RAD):
        row = int(np.argmin(np.abs(m.a_grid_rad - phi_a)))
        assert np.allclose(coarse.heatmaps[k], m.ws_ab[row])
        # with B free C reaches at least what it reaches for any one fixed B
        for fixed in coarse.fixed[k]:
            assert not np.any(fixed.reached & ~coarse.star[k].reached)


def test_panel_e_at_a_grid_centre_is_the_heatmap_value() -> None:
    grid = SphereGrid(R10)
    # B at (25, 245), a centre of the 10-deg B grid, exactly opposite C's column at
    # theta 65 (D, B, C on one great circle): decided the same way however rounded
    b = (math.radians(25.0), math.radians(245.0))
    maps = wsa_wsb(np.radians([0.0, 40.0]), b_grid=grid, c_grid=grid)
    i, j = 11, 24
    assert math.isclose(math.degrees(grid.lat_centres_rad[i]), 25.0)
    assert math.isclose(math.degrees(grid.lon_centres_rad[j]), 245.0)
    for a, phi_a in enumerate(maps.a_grid_rad):
        single = workspace("C", fix_a_rad=float(phi_a), fix_other_rad=b, resolution_rad=R10)
        assert maps.ws_ab[a, i, j] == pytest.approx(single.ws, abs=1e-12)
