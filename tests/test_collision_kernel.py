"""The compiled collision test against the numpy reference it replaces.

Every plan's motion is checked by the compiled kernel; the numpy code is the model's
reference and what reports collisions. The two must judge every state alike, except a
state whose deepest overlap lies within rounding of the tolerance (1e-6 mm here): such
a state the reference itself judges both ways when the tolerance moves by 1e-6 mm.
"""

from __future__ import annotations

from dataclasses import replace
from pathlib import Path

import numpy as np
import pytest

from kinematics.assembly import forward_kinematics
from kinematics.collision import (
    DEFAULT_BODY,
    BodyModel,
    collision_free,
    collision_free_reference,
    find_collisions,
)
from topology import parse_configuration

ROOT = Path(__file__).resolve().parent.parent
CONFIGURATIONS = [
    "examples/paper_transition/start.json",
    "examples/paper_transition/goal.json",
    "bench/walks/tree6_k2_s4/start.json",
    "bench/walks/chain8_k3_s1/goal.json",
    "bench/walks/tree12_k5_s4/start.json",
]
#: the planner's body: 1 mm of clearance counts as a collision
CLEARANCE_BODY = replace(DEFAULT_BODY, tolerance_mm=-1.0)
ROUNDING_MM = 1e-6


def _borderline(fk: object, body: BodyModel) -> np.ndarray:
    """States the reference judges differently when the tolerance moves by rounding."""
    low = collision_free_reference(
        fk, body=replace(body, tolerance_mm=body.tolerance_mm - ROUNDING_MM)
    )  # type: ignore[arg-type]
    high = collision_free_reference(
        fk, body=replace(body, tolerance_mm=body.tolerance_mm + ROUNDING_MM)
    )  # type: ignore[arg-type]
    return np.asarray(low != high)


@pytest.mark.parametrize("rel", CONFIGURATIONS)
@pytest.mark.parametrize("body", [DEFAULT_BODY, CLEARANCE_BODY], ids=["contact", "clearance"])
def test_kernel_judges_every_state_as_the_reference(rel: str, body: BodyModel) -> None:
    cfg = parse_configuration((ROOT / rel).read_bytes())
    poses = forward_kinematics(cfg).poses_rad
    rng = np.random.default_rng(20261218)
    # from barely moved (mostly free) to far moved (mostly colliding)
    spread = np.repeat([0.02, 0.1, 0.3, 0.8], 60)[:, None, None]
    batch = poses[None] + spread * rng.normal(size=(len(spread), *poses.shape))
    fk = forward_kinematics(cfg, poses_rad=batch)
    kernel = collision_free(fk, body=body)
    reference = collision_free_reference(fk, body=body)
    assert kernel.shape == reference.shape == (len(spread),)
    differ = kernel != reference
    assert not np.any(differ & ~_borderline(fk, body)), np.flatnonzero(differ)
    # the batch holds both kinds of state, or the comparison says little
    assert 0 < int(kernel.sum()) < len(kernel)


def test_kernel_keeps_the_exemptions_and_the_batch_shape() -> None:
    cfg = parse_configuration((ROOT / "examples/paper_transition/start.json").read_bytes())
    fk = forward_kinematics(cfg)
    # mated faces touch and docked connectors sit on the plane: both exempt
    assert find_collisions(fk) == []
    assert bool(collision_free(fk)) and collision_free(fk).shape == ()
    batch = fk.poses_rad[None, None] + np.zeros((2, 3, 1, 1))
    assert collision_free(forward_kinematics(cfg, poses_rad=batch)).shape == (2, 3)
    # no tolerance for contact: the mated faces still pass, the bands next to them not
    tight = replace(DEFAULT_BODY, tolerance_mm=-30.0)
    assert not bool(collision_free(fk, body=tight))
    assert bool(collision_free_reference(fk, body=tight)) is False
