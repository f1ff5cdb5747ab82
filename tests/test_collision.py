"""Collisions: exact core distances, the body model, exemptions, the base plane, batches."""

from __future__ import annotations

import json
import math
from pathlib import Path
from typing import Any

import numpy as np
import pytest

from kinematics.assembly import forward_kinematics
from kinematics.collision import DEFAULT_BODY, BodyModel, collision_free, find_collisions
from kinematics.collision_body import body_elements
from kinematics.collision_geometry import (
    disc_basis,
    disc_disc_distance,
    point_disc_distance,
    segment_disc_distance,
    segment_segment_distance,
)
from kinematics.constants import TABLE_I
from kinematics.module import pose_to_slg
from topology import parse_configuration

EXAMPLES = Path(__file__).resolve().parent.parent / "examples"
L = TABLE_I.L_mm
RNG_SEED = 20261212


def _samples_segment(p0: np.ndarray, p1: np.ndarray, n: int = 400) -> np.ndarray:
    t = np.linspace(0, 1, n)[None, :, None]
    return p0[:, None, :] + t * (p1 - p0)[:, None, :]


def _samples_disc(c: np.ndarray, nrm: np.ndarray, a: np.ndarray, n: int = 60) -> np.ndarray:
    u, v = disc_basis(nrm)
    r, th = np.meshgrid(np.linspace(0, 1, n), np.linspace(0, 2 * np.pi, 4 * n), indexing="ij")
    r, th = r.ravel()[None, :, None], th.ravel()[None, :, None]
    return c[:, None, :] + a[:, None, None] * r * (
        np.cos(th) * u[:, None, :] + np.sin(th) * v[:, None, :]
    )


def _random_unit(rng: np.random.Generator, m: int) -> np.ndarray:
    v = rng.normal(size=(m, 3))
    return v / np.linalg.norm(v, axis=1, keepdims=True)


def test_segment_distance_matches_dense_sampling() -> None:
    rng = np.random.default_rng(RNG_SEED)
    p0, p1, q0, q1 = (rng.uniform(-30, 30, (100, 3)) for _ in range(4))
    q1[:20] = q0[:20] + (p1[:20] - p0[:20])  # parallel cases
    q1[20:30] = q0[20:30]  # degenerate (a point)
    exact = segment_segment_distance(p0, p1, q0, q1)
    sp, sq = _samples_segment(p0, p1, 200), _samples_segment(q0, q1, 200)
    sampled = np.linalg.norm(sp[:, :, None] - sq[:, None], axis=-1).min(axis=(1, 2))
    assert np.all(exact <= sampled + 1e-9)
    assert np.all(sampled - exact < 0.6)  # samples at most 0.55 mm apart


def test_segment_and_disc_distances_match_dense_sampling() -> None:
    rng = np.random.default_rng(RNG_SEED + 1)
    m = 120
    c, nrm, a = rng.uniform(-20, 20, (m, 3)), _random_unit(rng, m), rng.uniform(2, 15, m)
    p0, p1 = rng.uniform(-30, 30, (m, 3)), rng.uniform(-30, 30, (m, 3))
    exact = segment_disc_distance(p0, p1, c, nrm, a)
    pts = _samples_segment(p0, p1)
    sampled = point_disc_distance(pts, c[:, None], nrm[:, None], a[:, None]).min(axis=1)
    assert np.all(exact <= sampled + 1e-3) and np.all(sampled - exact < 0.2)
    # a segment through the disc is at distance 0 (to the search's 1e-5 of its length)
    through = segment_disc_distance(c - 5 * nrm, c + 5 * nrm, c, nrm, a)
    assert np.all(through < 1e-3)

    c2, n2, a2 = rng.uniform(-20, 20, (m, 3)), _random_unit(rng, m), rng.uniform(2, 15, m)
    exact = disc_disc_distance(c, nrm, a, c2, n2, a2)
    d1, d2 = _samples_disc(c, nrm, a, 30), _samples_disc(c2, n2, a2, 30)
    sampled = np.minimum(
        point_disc_distance(d1, c2[:, None], n2[:, None], a2[:, None]).min(axis=1),
        point_disc_distance(d2, c[:, None], nrm[:, None], a[:, None]).min(axis=1),
    )
    assert np.all(exact <= sampled + 1e-3) and np.all(sampled - exact < 0.5)


def test_body_elements_stay_inside_the_bound_and_the_faces() -> None:
    fk = forward_kinematics(parse_configuration((EXAMPLES / "branched_tree.json").read_text()))
    el = body_elements(fk)
    body = DEFAULT_BODY
    centre = el.module_centres[:, :, None]
    # every element's bounding sphere holds the element itself
    seg_far = np.linalg.norm(el.segments - el.centres[:, :, 8:, None], axis=-1).max(axis=-1)
    assert np.all(seg_far + body.band_half_thickness_mm <= el.radii[:, :, 8:] + 1e-9)
    # the bands stay inside the faces' sphere, and everything inside the bound
    seg = np.linalg.norm(el.segments - centre[:, :, :, None], axis=-1).max(axis=-1)
    assert np.all(seg + body.band_half_thickness_mm < L)
    rim = np.hypot(np.linalg.norm(el.puck_centres - centre, axis=-1), el.puck_disc_mm)
    assert np.all(rim + el.puck_ball_mm <= body.bound_mm + 1e-9)
    assert np.all(seg + body.band_half_thickness_mm <= body.bound_mm)
    # the face puck reaches exactly the face, at distance L
    face = np.linalg.norm(el.puck_centres[:, :, 0::2] - centre, axis=-1) + el.puck_ball_mm
    np.testing.assert_allclose(face, L)
    assert body.bound_mm == pytest.approx(98.99, abs=0.01)
    assert len(body.element_names) == el.centres.shape[2] == 8 + 6 * 6


def pair_on_docks(spacing_mm: float, *, joined: bool) -> Any:
    """M_P and M_R of the experiment on docks ``spacing_mm`` apart, A facing A."""
    data = json.loads((EXAMPLES / "paper_transition/start.json").read_text())
    data["docks"][1]["position_mm"] = [spacing_mm, 0.0, 0.0]
    data["modules"] = data["modules"][:2]
    data["connections"] = data["connections"][: 3 if joined else 2]
    return parse_configuration(json.dumps(data))


def test_mated_faces_touch_without_colliding() -> None:
    assert find_collisions(forward_kinematics(pair_on_docks(2 * L, joined=True))) == []
    # the same faces touching without a connection are in contact, not overlapping
    assert find_collisions(forward_kinematics(pair_on_docks(2 * L, joined=False))) == []


@pytest.mark.parametrize("depth", [1.0, 5.0])
def test_faces_pressed_together_overlap_by_the_right_depth(depth: float) -> None:
    (contact,) = find_collisions(forward_kinematics(pair_on_docks(2 * L - depth, joined=False)))
    assert (contact.module_a, contact.module_b) == ("M_P", "M_R")
    assert contact.element_a == contact.element_b == "connector A"
    assert contact.depth_mm == pytest.approx(depth, abs=1e-6)
    assert str(contact) == (
        f"modules 'M_P' and 'M_R' overlap (connector A and connector A by {depth:.1f} mm)"
    )


def test_overlapping_bands_are_found_where_spheres_would_see_nothing_special() -> None:
    # four modules joined A to D at 0 deg close a square (standing on edge, half of it
    # through the floor): the fifth lands on the first
    data = json.loads((EXAMPLES / "chains/chain_5.json").read_text())
    slg = pose_to_slg(np.radians([0.0, 19.47, 240.0, 19.47, 120.0])).tolist()
    for m in data["modules"]:
        m["slg_deg"] = np.degrees(slg).tolist()
    for c in data["connections"][1:]:
        c["a"]["connector"] = "A"
    fk = forward_kinematics(parse_configuration(json.dumps(data)))
    assert np.linalg.norm(fk.centers_mm[0] - fk.centers_mm[4]) < 1e-6
    contacts = find_collisions(fk)
    assert {(c.module_a, c.module_b) for c in contacts} == {
        ("m1", "m5"),
        ("m3", None),
        ("m4", None),
    }
    (same_place,) = [c for c in contacts if c.module_b == "m5"]
    assert same_place.depth_mm == pytest.approx(2 * DEFAULT_BODY.band_half_thickness_mm, abs=1e-6)


def test_a_module_below_the_base_plane() -> None:
    # the chain bent back down: its third module dips through the floor
    data = json.loads((EXAMPLES / "chains/chain_3.json").read_text())
    for c in data["connections"][1:]:
        c["a"]["connector"], c["deflection_deg"] = "B", 270
    fk = forward_kinematics(parse_configuration(json.dumps(data)))
    below = [c for c in find_collisions(fk) if c.module_b is None]
    assert [c.module_a for c in below] == ["m3"]
    assert below[0].element_b == "base plane" and below[0].depth_mm > DEFAULT_BODY.tolerance_mm
    lowest = (fk.centers_mm[2, 2] - DEFAULT_BODY.bound_mm) * -1
    assert below[0].depth_mm <= lowest + 1e-9
    assert "below the base plane" in str(below[0])


def test_batches_report_per_sample() -> None:
    cfg = pair_on_docks(2 * L, joined=False)
    fk = forward_kinematics(cfg)
    near = forward_kinematics(pair_on_docks(2 * L - 8.0, joined=False))
    # a batch of frames: stack the touching and the pressed states
    batched = type(fk)(
        cfg,
        np.stack([fk.module_frames, near.module_frames, fk.module_frames]),
        np.stack([fk.connector_frames, near.connector_frames, fk.connector_frames]),
        np.stack([fk.poses_rad] * 3),
        np.stack([fk.pose_residual_rad] * 3),
        fk.closure,
    )
    assert collision_free(batched).tolist() == [True, False, True]
    assert [c.batch_index for c in find_collisions(batched)] == [(1,)]
    assert collision_free(fk).shape == ()


def test_every_example_is_collision_free_and_docked_faces_are_exempt() -> None:
    for path in sorted(EXAMPLES.rglob("*.json")):
        fk = forward_kinematics(parse_configuration(path.read_text()))
        assert find_collisions(fk) == [], path
        assert bool(collision_free(fk))


def test_body_model_checks_its_dimensions() -> None:
    with pytest.raises(ValueError):
        BodyModel(connector_depth_mm=0.0)
    with pytest.raises(ValueError):
        BodyModel(band_half_thickness_mm=200.0)
    thick = BodyModel(band_half_thickness_mm=20.0, band_outer_radius_mm=L - 1.0)
    assert thick.band_centre_mm == pytest.approx(L - 21.0)
    assert math.degrees(thick.band_trim_rad) > math.degrees(DEFAULT_BODY.band_trim_rad)
