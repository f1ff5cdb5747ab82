"""Collision-free joint motions with OMPL (the PyPI ``ompl`` package, nanobind bindings).

The state is a vector of pose parameters of the moving modules (five per module, or
fewer where a closed loop holds some fixed): valid SLG-angle states form a 5-D
surface per module, so the six angles are never sampled. A plain Python callable is
the validity checker; a termination condition built from the run's
:class:`~planner.budget.Budget` stops OMPL at the deadline or on cancellation.

OMPL objects never outlive :func:`plan_motion` (no module-level state, no cycles), so
nanobind has nothing to report at exit; its log is silenced for the call.
"""

from __future__ import annotations

import time
from collections.abc import Callable
from typing import Any, Final

import numpy as np
import numpy.typing as npt

from kinematics._types import FloatArray
from planner.budget import Budget, RunStats
from topology.errors import PathPlanningError

__all__ = ["PLANNERS", "path_length", "plan_motion"]

#: OMPL geometric planners selectable by name. Left out: PRM and PRMstar (their roadmap
#: thread calls the Python validity checker while the planning thread holds the
#: interpreter: PRM was seen never to return), FMT and BFMT (a fixed sample budget
#: that fails in these 10-20 D spaces; BFMT also overruns its time limit).
PLANNERS: Final = (
    "RRTConnect",
    "RRT",
    "RRTstar",
    "KPIECE1",
    "BKPIECE1",
    "LBKPIECE1",
    "BITstar",
)


def _quiet() -> None:
    from ompl import util as ou

    ou.setLogLevel(ou.LogLevel.LOG_NONE)


def plan_motion(
    q_start: npt.ArrayLike,
    q_goal: npt.ArrayLike,
    is_valid: Callable[[FloatArray], bool],
    *,
    lower: npt.ArrayLike,
    upper: npt.ArrayLike,
    planner: str = "RRTConnect",
    time_limit_s: float = 1.0,
    resolution_rad: float = 0.01,
    seed: int = 1,
    budget: Budget | None = None,
    stats: RunStats | None = None,
    simplify: bool = True,
    valid_batch: Callable[[FloatArray], npt.NDArray[np.bool_]] | None = None,
    max_checks: int | None = None,
    range_rad: float | None = None,
    try_straight: bool = True,
) -> FloatArray:
    """A path of states (n, d) from ``q_start`` to ``q_goal``, every motion valid.

    Args:
        q_start, q_goal: (d,) states inside the bounds, both valid.
        is_valid: True when a state is valid (called by OMPL for every check).
        lower, upper: (d,) bounds of the state space.
        planner: one of :data:`PLANNERS`.
        time_limit_s: OMPL's time for this motion (also bounded by ``budget``); with
            ``max_checks`` only a safety net.
        resolution_rad: largest step between two states OMPL checks along a motion
            (the Euclidean norm in the state space).
        seed: OMPL's random seed (> 0 is used as is; 0 becomes 1).
        budget, stats: the run's deadline and counters.
        simplify: shortcut and smooth the path (every state still checked).
        valid_batch: validity of many states (B, d) at once; when given, OMPL checks
            every motion in one call on its states ``resolution_rad`` apart (a motion
            validator) instead of one call per state.
        max_checks: OMPL's work for this motion, in states checked: solving stops
            after this many, simplifying after a quarter more. A work budget, unlike a
            time budget, stops at the same point on a busy machine as on an idle one,
            so the same seed gives the same path. None: time alone.
        range_rad: the planner's longest extension (``setRange``); None: OMPL's
            default (a fifth of the state space's extent).
        try_straight: try the straight motion first (with ``valid_batch``).

    Returns:
        (n, d) states, the first ``q_start`` and the last ``q_goal``: the straight
        motion (n = 2) when every state on it is valid, else OMPL's path.

    Raises:
        PathPlanningError: an unknown planner, an invalid start or goal, or no exact
            path within the time.
        PlanningTimeout, PlanningCancelled: from ``budget``.
    """
    start = np.asarray(q_start, dtype=np.float64)
    goal = np.asarray(q_goal, dtype=np.float64)
    lo = np.asarray(lower, dtype=np.float64)
    hi = np.asarray(upper, dtype=np.float64)
    if planner not in PLANNERS:
        raise PathPlanningError(f"unknown OMPL planner {planner!r}; choose from {list(PLANNERS)}")
    for name, q in (("start", start), ("goal", goal)):
        if not (np.all(q >= lo) and np.all(q <= hi)):
            raise PathPlanningError(f"the motion's {name} state lies outside its bounds")
        if not is_valid(q):
            raise PathPlanningError(f"the motion's {name} state is not valid")
    if stats is None:
        stats = RunStats()
    checked = [0]
    if valid_batch is not None and try_straight:
        direct = _straight(start, goal, resolution_rad, valid_batch, checked)
        if direct is not None:
            stats.extra["straight_motions"] = stats.extra.get("straight_motions", 0) + 1
            stats.extra["ompl_states_checked"] = (
                stats.extra.get("ompl_states_checked", 0) + checked[0]
            )
            return direct
    with stats.timing("ompl"):
        path = _solve(
            start,
            goal,
            is_valid,
            (lo, hi),
            (planner, range_rad),
            (time_limit_s, resolution_rad),
            max(1, int(seed) % (2**31 - 1)),
            budget,
            simplify,
            valid_batch,
            max_checks,
            checked,
        )
    stats.extra["ompl_states_checked"] = stats.extra.get("ompl_states_checked", 0) + checked[0]
    if budget is not None:
        budget.check()
    if path is None:
        work = f"{max_checks} states checked" if max_checks is not None else ""
        raise PathPlanningError(
            f"OMPL {planner} found no collision-free path within "
            + (f"{work} or {time_limit_s:g} s" if work else f"{time_limit_s:g} s")
        )
    path[0], path[-1] = start, goal
    return path


def _straight(
    start: FloatArray,
    goal: FloatArray,
    resolution_rad: float,
    valid_batch: Callable[[FloatArray], npt.NDArray[np.bool_]],
    checked: list[int],
) -> FloatArray | None:
    """The straight motion from ``start`` to ``goal`` when every state on it is valid.

    The shortest motion in the pose parameters, and often free: tried before OMPL
    samples anything (one batch of checks ``resolution_rad`` apart).
    """
    n = max(2, int(np.ceil(np.linalg.norm(goal - start) / resolution_rad)) + 1)
    q = start + np.linspace(0.0, 1.0, n)[:, None] * (goal - start)
    checked[0] += n
    if not np.all(valid_batch(q)):
        return None
    return np.array([start, goal])


def _solve(
    start: FloatArray,
    goal: FloatArray,
    is_valid: Callable[[FloatArray], bool],
    box: tuple[FloatArray, FloatArray],
    planner_range: tuple[str, float | None],
    limits: tuple[float, float],
    seed: int,
    budget: Budget | None,
    simplify: bool,
    valid_batch: Callable[[FloatArray], npt.NDArray[np.bool_]] | None,
    max_checks: int | None,
    checked: list[int],
) -> FloatArray | None:
    from ompl import base as ob
    from ompl import geometric as og
    from ompl import util as ou

    lo, hi = box
    time_limit_s, resolution_rad = limits
    planner, range_rad = planner_range
    _quiet()
    ou.RNG.setSeed(seed)
    d = len(start)
    space = ob.RealVectorStateSpace(d)
    bounds = ob.RealVectorBounds(d)
    for k in range(d):
        # OMPL needs a non-empty interval even for a parameter that does not move
        bounds.setLow(k, float(lo[k]))
        bounds.setHigh(k, float(max(hi[k], lo[k] + 1e-9)))
    space.setBounds(bounds)
    setup = og.SimpleSetup(space)
    # ``checked[0]``: states checked so far, the work budget's meter

    def check(state: object) -> bool:
        checked[0] += 1
        q = np.fromiter((state[k] for k in range(d)), dtype=np.float64, count=d)  # type: ignore[index]
        return bool(is_valid(q))

    setup.setStateValidityChecker(check)
    info = setup.getSpaceInformation()
    extent = max(space.getMaximumExtent(), 1e-9)
    info.setStateValidityCheckingResolution(min(1.0, resolution_rad / extent))
    if valid_batch is not None:
        validator = _batch_validator(ob, info, d, resolution_rad, valid_batch, checked)
        info.setMotionValidator(validator)
    a, b = space.allocState(), space.allocState()
    for k in range(d):
        a[k], b[k] = float(start[k]), float(goal[k])
    setup.setStartAndGoalStates(a, b)
    chosen = getattr(og, planner)(info)
    if range_rad is not None:
        chosen.setRange(float(range_rad))
    setup.setPlanner(chosen)
    deadline = time.monotonic() + time_limit_s
    work_limit = max_checks

    def stop() -> bool:  # reads deadline and work_limit as they are when OMPL asks
        if work_limit is not None and checked[0] >= work_limit:
            return True
        return time.monotonic() >= deadline or (budget is not None and budget.expired())

    status = setup.solve(ob.PlannerTerminationCondition(stop))
    if not setup.haveExactSolutionPath() or "Exact" not in str(status):
        return None
    if simplify:
        if max_checks is not None:
            work_limit = checked[0] + max(1, max_checks // 4)
            deadline = time.monotonic() + 0.25 * time_limit_s
            setup.simplifySolution(ob.PlannerTerminationCondition(stop))
        else:
            remaining = max(0.0, min(0.25 * time_limit_s, deadline - time.monotonic()))
            setup.simplifySolution(remaining if remaining > 0 else 1e-3)
    path = setup.getSolutionPath()
    return np.array(
        [[path.getState(i)[k] for k in range(d)] for i in range(path.getStateCount())],
        dtype=np.float64,
    )


def path_length(path: FloatArray) -> float:
    """Euclidean length of a state path (n, d)."""
    return float(np.sum(np.linalg.norm(np.diff(path, axis=0), axis=-1))) if len(path) > 1 else 0.0


def _batch_validator(
    ob: Any,
    info: Any,
    d: int,
    resolution_rad: float,
    valid_batch: Callable[[FloatArray], npt.NDArray[np.bool_]],
    checked: list[int],
) -> Any:
    """An OMPL motion validator that checks a whole motion with one batch call."""

    class BatchMotionValidator(ob.MotionValidator):
        def checkMotion(self, s1: Any, s2: Any) -> bool:
            a = np.fromiter((s1[k] for k in range(d)), dtype=np.float64, count=d)
            b = np.fromiter((s2[k] for k in range(d)), dtype=np.float64, count=d)
            n = max(2, int(np.ceil(np.linalg.norm(b - a) / resolution_rad)) + 1)
            q = a + np.linspace(0.0, 1.0, n)[1:, None] * (b - a)
            checked[0] += n - 1
            return bool(np.all(valid_batch(q)))

    return BatchMotionValidator(info)
