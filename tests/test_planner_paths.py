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


def test_a_short_range_keeps_every_extension_short() -> None:
    def longest_step(range_rad: float | None) -> float:
        path = plan_motion(
            START,
            GOAL,
            free,
            lower=LOWER,
            upper=UPPER,
            planner="BKPIECE1",
            time_limit_s=30.0,
            resolution_rad=0.01,
            seed=5,
            max_checks=200_000,
            range_rad=range_rad,
            simplify=False,
        )
        assert max(q[1] for q in path) >= 0.8  # round the wall
        return float(np.linalg.norm(np.diff(path, axis=0), axis=1).max())

    # BKPIECE1 extends at most the range, and joins its two trees within about one more
    assert longest_step(0.05) <= 2 * 0.05
    assert longest_step(None) > 2 * 0.05  # OMPL's default: a fifth of the extent


def test_a_motion_the_first_planner_misses_goes_to_the_fallback(
    monkeypatch: pytest.MonkeyPatch,
) -> None:
    import planner.transition as transition
    from planner.walks import walk_context

    calls: list[dict[str, object]] = []

    def fake(q_start: np.ndarray, q_goal: np.ndarray, is_valid: object, **kw: object) -> np.ndarray:
        calls.append(kw)
        if len(calls) == 1:
            raise PathPlanningError("no path")
        return np.array([q_start, q_goal])

    class Space:
        q0, lower, upper = START, LOWER, UPPER

        @staticmethod
        def is_valid(q: np.ndarray) -> bool:
            return free(q)

        @staticmethod
        def valid_batch(q: np.ndarray) -> np.ndarray:
            return np.array([free(x) for x in np.atleast_2d(q)])

    monkeypatch.setattr(transition, "plan_motion", fake)
    ctx = walk_context(0)
    path = transition._ompl_with_fallback(ctx, Space(), GOAL, 0.01)  # type: ignore[arg-type]
    assert np.array_equal(path[-1], GOAL)
    first, second = calls
    assert first["planner"] == "RRTConnect" and first["range_rad"] is None
    assert second["planner"] == "BKPIECE1" and second["range_rad"] == 0.5
    assert second["try_straight"] is False  # the straight motion was tried once already
    assert second["max_checks"] == first["max_checks"]  # as much work again
    assert ctx.stats.extra["fallback_motions"] == 1
