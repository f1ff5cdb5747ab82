"""Hypothesis strategies shared by the tests."""

from __future__ import annotations

import math

import numpy as np
from hypothesis import strategies as st

from kinematics.constraints import valid_poses

_elev = st.floats(-math.pi / 2 + 1e-3, math.pi / 2 - 1e-3)
_azim = st.floats(0.0, 2 * math.pi, exclude_max=True)

any_pose = st.tuples(st.floats(-math.pi / 6, math.pi / 2), _elev, _azim, _elev, _azim).map(
    lambda t: np.array(t, dtype=np.float64)
)

valid_pose = any_pose.filter(lambda p: bool(valid_poses(p)))


@st.composite
def valid_pose_sampled(draw: st.DrawFn) -> np.ndarray:
    """A valid pose, drawn by rejection from a seeded batch (valid poses are rare)."""
    seed = draw(st.integers(0, 2**32 - 1))
    rng = np.random.default_rng(seed)
    while True:
        n = 4096
        batch = np.column_stack(
            [
                rng.uniform(-math.pi / 6, math.pi / 2, n),
                np.arcsin(rng.uniform(-0.5, 1, n)),
                rng.uniform(math.pi, 2 * math.pi, n),
                np.arcsin(rng.uniform(-0.5, 1, n)),
                rng.uniform(0, math.pi, n),
            ]
        )
        ok = valid_poses(batch)
        if ok.any():
            return batch[np.argmax(ok)]
