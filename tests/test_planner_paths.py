"""OMPL motions (planner.paths): valid paths, a work budget that a busy machine does not
change, and clear failures."""

from __future__ import annotations

import time
from itertools import pairwise

import numpy as np
import pytest

from planner.budget import RunStats
from planner.paths import plan_motion
from topology.errors import PathPlanningError

LOWER, UPPER = np.zeros(2), np.ones(2)
START, GOAL = np.array([0.1, 0.5]), np.array([0.9, 0.5])


def free(q: np.ndarray) -> bool:
    """A wall at x = 0.5 with a gap near the top."""
    return not (0.45 <= q[0] <= 0.55 and q[1] < 0.8)


def slow_free(q: np.ndarray) -> bool:
    time.sleep(2e-5)  # a machine busy with other work
    return free(q)


def _plan(is_valid, *, seed: int = 7, max_checks: int | None = 20_000, stats=None):  # type: ignore[no-untyped-def]
    return plan_motion(
        START,
        GOAL,
        is_valid,
        lower=LOWER,
        upper=UPPER,
        time_limit_s=30.0,
        resolution_rad=0.01,
        seed=seed,
        max_checks=max_checks,
        stats=stats,
    )


def test_the_path_goes_through_the_gap_and_every_step_is_valid() -> None:
    path = _plan(free)
    assert np.array_equal(path[0], START) and np.array_equal(path[-1], GOAL)
    for a, b in pairwise(path):
        for s in np.linspace(0.0, 1.0, 50):
            assert free(a + s * (b - a))
    assert max(q[1] for q in path) >= 0.8  # it went round the wall


def test_a_work_budget_gives_the_same_path_on_a_busy_machine() -> None:
    fast = _plan(free, seed=3)
    slow = _plan(slow_free, seed=3)
    assert np.array_equal(fast, slow)
    assert not np.array_equal(fast, _plan(free, seed=4))


def test_states_checked_are_counted() -> None:
    stats = RunStats()
    _plan(free, stats=stats)
    assert 0 < stats.extra["ompl_states_checked"] <= 20_000 * 1.25 + 100
    assert stats.ompl_calls == 1


def test_too_little_work_is_a_clear_failure() -> None:
    with pytest.raises(PathPlanningError, match="within 10 states checked"):
        _plan(free, max_checks=10)


def test_an_invalid_goal_is_refused_before_planning() -> None:
    with pytest.raises(PathPlanningError, match="goal state is not valid"):
        plan_motion(START, np.array([0.5, 0.5]), free, lower=LOWER, upper=UPPER)
