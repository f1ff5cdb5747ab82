"""From a path of states to the waypoints of a plan: subdivided, verified, timed.

:func:`densify` subdivides a state path until no SLG of a moving module changes by
more than the motion model's ``max_step_rad`` between two waypoints. Between two
waypoints the simulator interpolates in pose space with samples no more than
``VERIFY_STEP_RAD`` apart in any SLG (its replay rule); :func:`segment_samples` makes
exactly those samples, and :func:`verify` checks every one of them (constraints and
collisions, loops closed). :func:`timed` gives each waypoint segment the time its
fastest sampled SLG needs at the motion model's rate (pose-space interpolation moves
the SLG angles non-linearly, so the end points alone understate the peak).
"""

from __future__ import annotations

import itertools
import math
from typing import Final

import numpy as np

from kinematics._types import FloatArray
from kinematics.motion import DEFAULT_MOTION, SAMPLE_STEP_RAD, MotionModel
from planner.space import MotionSpace
from topology.errors import PathPlanningError

__all__ = ["RATE_MARGIN", "VERIFY_STEP_RAD", "densify", "segment_samples", "timed", "verify"]

#: The simulator's sampling step between waypoints (its default, 0.5 deg).
VERIFY_STEP_RAD: Final = SAMPLE_STEP_RAD
#: Waypoint segments are timed this much slower than the fastest SLG allows.
RATE_MARGIN: Final = 1.02
_MAX_SAMPLES: Final = 100_000
_CHUNK: Final = 512


def _slg(space: MotionSpace, q: FloatArray) -> FloatArray:
    return space.model.slg_of(space.poses(q)[:, space.moving], space.moving)


def densify(space: MotionSpace, path: FloatArray, *, max_step_rad: float) -> FloatArray:
    """Subdivide a state path (n, d) so no SLG moves more than ``max_step_rad`` per step."""
    out = [path[0]]
    for a, b in itertools.pairwise(path):
        n = 1
        while True:
            seg = a + np.linspace(0.0, 1.0, n + 1)[:, None] * (b - a)
            if np.max(np.abs(np.diff(_slg(space, seg), axis=0)), initial=0.0) <= max_step_rad:
                break
            n *= 2
        out.extend(seg[1:])
    return np.array(out)


def segment_samples(
    space: MotionSpace, a: FloatArray, b: FloatArray, step_rad: float = VERIFY_STEP_RAD
) -> tuple[FloatArray, float]:
    """The simulator's samples (S, d) from state ``a`` to ``b``, and their largest SLG step.

    The rule is the replay's: ``n = ceil(max |delta slg| / step) + 1`` samples evenly in
    pose space, more while some SLG still moves more than ``step`` between two.
    """
    slg_a, slg_b = _slg(space, np.array([a, b]))
    n = max(2, math.ceil(float(np.max(np.abs(slg_b - slg_a), initial=0.0)) / step_rad) + 1)
    while True:
        q = a + np.linspace(0.0, 1.0, n)[:, None] * (b - a)
        peak = float(np.max(np.abs(np.diff(_slg(space, q), axis=0)), initial=0.0))
        if peak <= step_rad * (1 + 1e-9) or n >= _MAX_SAMPLES:
            return q, peak
        n = min(_MAX_SAMPLES, math.ceil(n * peak / step_rad * 1.1) + 1)


def verify(space: MotionSpace, waypoints: FloatArray) -> None:
    """Check every simulator sample between consecutive waypoints (n, d).

    Raises:
        PathPlanningError: a sample breaks a constraint, collides, or opens a loop.
    """
    samples = np.vstack(
        [waypoints[:1]]
        + [segment_samples(space, a, b)[0][1:] for a, b in itertools.pairwise(waypoints)]
    )
    for start in range(0, len(samples), _CHUNK):
        chunk = samples[start : start + _CHUNK]
        ok = space.valid_batch(chunk)
        if not ok.all():
            bad = start + int(np.argmin(ok))
            raise PathPlanningError(
                f"sample {bad} of the motion is not valid: {space.first_problem(samples[bad])}"
            )
    if space.opens_loop(space.poses(samples[-1])):
        raise PathPlanningError("a loop opens during the motion")


def timed(
    space: MotionSpace, waypoints: FloatArray, motion: MotionModel = DEFAULT_MOTION
) -> tuple[FloatArray, FloatArray]:
    """Times (n,) from 0 and SLG angles (n, M, 6) of the moving modules at each waypoint."""
    durations = []
    for a, b in itertools.pairwise(waypoints):
        samples, peak = segment_samples(space, a, b)
        durations.append(RATE_MARGIN * (len(samples) - 1) * peak / motion.slg_rate_rad_s)
    times = np.concatenate([[0.0], np.cumsum(durations)])
    return times, _slg(space, waypoints)
