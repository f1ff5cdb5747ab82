"""Chains as arms: move one connector to a target pose (or along targets), no
connection changing.

The paper (Manipulation): modules in series act as the revolute joints of a serial
robot. :func:`reach` takes a start configuration, a free connector of one module
and one or more :class:`~planner.reach_target.ReachTarget`; the variables are the
pose parameters of the modules on the tree path from that module up to its dock
(the nearest ``max_modules`` when limited), less what closed loops hold
(:func:`planner.space.frozen_parameters`). For each target, in order, inverse
kinematics (:mod:`planner.ik`, seeded starts from the previous state) finds a joint
state with the face there, valid (the four constraints with the planning margin,
collision-free, loops closed); the straight motion in pose parameters is taken when
every simulator sample of it is valid, else OMPL plans the motion to it. Each target is one
rotation step of the plan document; its goal is the final configuration, claimed
exactly (module ids and every joint state), so ``modur replay`` checks it as any plan.

An unreachable target raises :class:`TargetUnreachable`: how near the best state
came (mm, deg) and which limit bound it (:mod:`planner.reach_limits`).
"""

from __future__ import annotations

import time
from collections.abc import Callable, Sequence
from dataclasses import dataclass, field, replace
from typing import Any

import numpy as np

from kinematics._types import FloatArray
from kinematics.constants import CONNECTOR_INDEX, CONNECTORS
from planner.budget import Budget, RunStats
from planner.context import PlanContext, PlanSettings, PlanState, StepDraft
from planner.document import build_document
from planner.faces import _apart_pairs
from planner.ik import IkOptions, solve_ik
from planner.paths import PLANNERS
from planner.reach_limits import binding_limit, reach_bound_mm, top_module
from planner.reach_target import ReachTarget, TargetError, reach_residual, target_error
from planner.sampling import timed
from planner.space import MotionSpace
from planner.transition import drop_parted, plan_densified
from planner.validation import configuration_problems
from topology.configuration import Configuration
from topology.errors import (
    InputError,
    InvalidProblem,
    NoPlanFound,
    PathPlanningError,
    TargetUnreachable,
)
from topology.plan import GoalMatch, PlanDocument

__all__ = [
    "REACH_IK",
    "ReachOptions",
    "ReachProblem",
    "TargetUnreachable",
    "chain_modules",
    "reach",
]

#: Inverse-kinematics effort of one target: more and wider starts than a transition's
#: face alignment (a target may lie far from the start), no giving up early.
REACH_IK = IkOptions(
    starts=12,
    max_nfev=60,
    spread_rad=1.2,
    spread_starts=11,
    give_up_after=12,
    trust_region_only=True,
)


@dataclass(frozen=True, kw_only=True)
class ReachOptions:
    """How to reach.

    Attributes:
        seed: every random choice derives from it.
        time_limit_s: wall-clock limit of the whole run.
        max_modules: modules nearest the connector that may move (None: all up to
            the dock).
        ompl_planner: the OMPL planner of every motion.
        settings: the primitives' defaults (OMPL work per motion, motion model).
        ik: the inverse-kinematics effort per target.
    """

    seed: int = 0
    time_limit_s: float = 30.0
    max_modules: int | None = None
    ompl_planner: str = "RRTConnect"
    settings: PlanSettings = field(default_factory=PlanSettings)
    ik: IkOptions = REACH_IK

    def __post_init__(self) -> None:
        if self.ompl_planner not in PLANNERS:
            raise InputError(
                f"ompl_planner {self.ompl_planner!r} is not one of {', '.join(PLANNERS)}"
            )
        if not (self.time_limit_s > 0 and np.isfinite(self.time_limit_s)):
            raise InputError(f"time_limit_s must be a finite number > 0, got {self.time_limit_s}")
        if self.max_modules is not None and self.max_modules < 1:
            raise InputError(f"max_modules must be >= 1, got {self.max_modules}")
        if self.seed < 0:
            raise InputError(f"seed must be >= 0, got {self.seed}")


def chain_modules(state: PlanState, module: int, limit: int | None = None) -> list[int]:
    """Module indices from ``module`` up to its dock (the first ``limit`` of them)."""
    out: list[int] = []
    m = module
    while m >= 0 and (limit is None or len(out) < limit):
        out.append(m)
        m = int(state.model.parent[m])
    return out


@dataclass(frozen=True, eq=False)
class ReachProblem:
    """A checked start (locked connections; released faces that touch), the reaching
    connector (module index, connector index) and the modules that move."""

    state: PlanState
    end: tuple[int, int]
    modules: list[int]

    @classmethod
    def of(
        cls, start: Configuration, module_id: str, connector: str, max_modules: int | None = None
    ) -> ReachProblem:
        """Raises InvalidProblem (invalid start, unknown or connected connector) or
        InputError (a connector name other than A..D)."""
        problems = configuration_problems(start)
        if problems:
            raise InvalidProblem("the start is not a valid configuration", problems)
        topology = start.topology.locked_only()
        touching = frozenset(
            c
            for c in start.topology.connections
            if not c.locked and not c.a.is_dock and not c.b.is_dock
        )
        state = PlanState(start.with_topology(topology), touching)
        end = _end_of(state, module_id, connector)
        return cls(state, end, chain_modules(state, end[0], max_modules))

    def space(self) -> MotionSpace:
        """The motion space of the chain from the start."""
        return MotionSpace(
            self.state.model, self.state.poses, self.modules, tuple(self.state.touching)
        )


def _end_of(state: PlanState, module_id: str, connector: str) -> tuple[int, int]:
    topo = state.topology
    if module_id not in topo.module_ids:
        known = ", ".join(topo.module_ids)
        raise InvalidProblem(
            f"no module {module_id!r} in the configuration (it has {known})",
            [f"module {module_id!r}: not in the configuration"],
        )
    if connector not in CONNECTORS:
        raise InputError(f"connector {connector!r} of {module_id}: one of A, B, C, D")
    for conn in topo.connections:
        for mine, other in ((conn.a, conn.b), (conn.b, conn.a)):
            if mine.node == module_id and mine.connector == connector:
                raise InvalidProblem(
                    f"connector {module_id}.{connector} is connected to {other}: "
                    "only a free connector can reach",
                    [f"{module_id}.{connector}: connected to {other}"],
                )
    return topo.index_of(module_id), CONNECTOR_INDEX[connector]


def _solve(
    ctx: PlanContext,
    space: MotionSpace,
    end: tuple[int, int],
    target: ReachTarget,
    index: int,
    ik: IkOptions,
) -> FloatArray:
    """A valid state (d,) with the connector at ``target``; raises TargetUnreachable."""
    L = space.model.L_mm
    residual = reach_residual(
        space,
        end,
        target,
        reg_mm_per_rad=ctx.settings.reg_mm_per_rad,
        q_ref=space.q0,
        apart=_apart_pairs(space),
    )

    def error(q: FloatArray) -> TargetError:
        _, conn_T = space.model.frames(space.poses(q))
        return target_error(conn_T[end], target)

    def accept(q: FloatArray) -> bool:
        return error(q).within(target) and space.first_problem(q) is None

    outcome = solve_ik(
        residual,
        space.q0,
        lower=space.lower,
        upper=space.upper,
        accept=accept,
        rng=ctx.rng(),
        score=lambda q: error(q).score(L),
        options=ik,
        budget=ctx.budget,
        stats=ctx.stats,
    )
    if outcome.q is not None:
        return outcome.q
    best = error(outcome.best_q)
    binding = binding_limit(space, end, target, outcome.best_q)
    raise TargetUnreachable(
        f"target {index}: connector {_name(space, end)} cannot reach it; the nearest state "
        f"found is {best.position_mm:.1f} mm from the position and "
        f"{np.degrees(best.axis_rad):.1f} deg from the axis"
        + (
            f", {np.degrees(best.x_rad):.1f} deg from the x axis"
            if target.x_axis is not None
            else ""
        )
        + f"; bound by {binding}",
        index=index,
        position_mm=best.position_mm,
        angle_rad=max(best.axis_rad, best.x_rad),
        binding=binding,
    )


def _name(space: MotionSpace, end: tuple[int, int]) -> str:
    return f"{space.model.topology.module_ids[end[0]]}.{CONNECTORS[end[1]]}"


def _too_far(space: MotionSpace, end: tuple[int, int], target: ReachTarget, index: int) -> None:
    """Raise at once when the target lies beyond the chain's length."""
    distance, bound = reach_bound_mm(space, end, target)
    if distance > bound + target.position_tol_mm:
        _, conn_T = space.model.frames(space.base_poses)
        now = target_error(conn_T[end], target)
        binding = (
            f"the chain's length: the target is {distance:.1f} mm from the centre of "
            f"module {space.model.topology.module_ids[top_module(space)]!r}, which "
            f"holds still, and the connector reaches at most {bound:.1f} mm from it"
        )
        raise TargetUnreachable(
            f"target {index}: connector {_name(space, end)} cannot reach it; it is "
            f"{distance - bound:.1f} mm beyond reach; bound by {binding}",
            index=index,
            position_mm=distance - bound,
            angle_rad=max(now.axis_rad, now.x_rad),
            binding=binding,
        )


def reach(
    start: Configuration,
    module_id: str,
    connector: str,
    targets: Sequence[ReachTarget],
    options: ReachOptions | None = None,
    *,
    should_stop: Callable[[], bool] | None = None,
    progress: Callable[[dict[str, Any]], None] | None = None,
) -> PlanDocument:
    """A plan moving ``module_id.connector`` through ``targets`` in order.

    Returns:
        The plan document: one rotation step per target that needs a motion; its
        ``stats`` hold time_s, ik and ompl counters and, per target, the reached
        errors (``reach``: position_mm, axis_deg, x_deg).

    Raises:
        InvalidProblem: the start is not valid, or the module or connector cannot
            reach (unknown, connected); InputError: no targets, bad options.
        TargetUnreachable: a target has no valid joint state (how far, and why).
        NoPlanFound: OMPL found no collision-free motion to a solution.
        PlanningTimeout, PlanningCancelled: the time ran out or the caller cancelled.
    """
    options = options if options is not None else ReachOptions()
    if not targets:
        raise InputError("a motion needs at least one target")
    t0 = time.perf_counter()
    problem = ReachProblem.of(start, module_id, connector, options.max_modules)
    state, end, modules = problem.state, problem.end, problem.modules
    settings = replace(options.settings, ompl_planner=options.ompl_planner)
    budget = Budget(max_time_s=options.time_limit_s, should_stop=should_stop)
    stats = RunStats()
    ctx = PlanContext(settings=settings, budget=budget, seed=options.seed, stats=stats)
    drafts: list[StepDraft] = []
    reached: list[dict[str, float]] = []
    for index, target in enumerate(targets):
        space = MotionSpace(state.model, state.poses, modules, tuple(state.touching))
        if space.dim == 0:
            raise InvalidProblem(f"nothing can move connector {_name(space, end)}: loops hold it")
        _too_far(space, end, target, index)
        q_goal = _solve(ctx, space, end, target, index, options.ik)
        try:  # the straight motion when it is valid (planner.paths), else OMPL's
            path = plan_densified(ctx, space, q_goal)
        except PathPlanningError as exc:
            raise NoPlanFound(f"target {index}: a valid joint state reaches it, but {exc}") from exc
        times, slg = timed(space, path, settings.motion)
        moves = np.ptp(slg, axis=0).max(axis=-1) > 1e-9
        drafts.append(
            StepDraft(
                kind="rotation",
                module_ids=tuple(
                    state.topology.module_ids[m]
                    for m, k in zip(space.moving, moves, strict=True)
                    if k
                ),
                connectors=((module_id, connector),),
                times_s=times,
                slg_rad=slg[:, moves],
                note=f"{module_id}.{connector} to target {index}",
            )
        )
        configuration = state.configuration.with_joint_states(
            state.model.slg_of(space.poses(path[-1]))
        )
        parted = drop_parted(PlanState(configuration, state.touching))
        if parted is None:
            raise NoPlanFound(
                f"target {index}: the motion leaves released faces neither touching nor clear"
            )
        state = parted
        _, conn_T = state.model.frames(state.poses)
        err = target_error(conn_T[end], target)
        reached.append(
            {
                "position_mm": err.position_mm,
                "axis_deg": float(np.degrees(err.axis_rad)),
                "x_deg": float(np.degrees(err.x_rad)),
            }
        )
        if progress is not None:
            progress({"targets_done": index + 1, "targets": len(targets), **stats.as_dict()})
    drafts = [d for d in drafts if len(d.module_ids)]
    summary = stats.as_dict()
    summary.update(
        time_s=time.perf_counter() - t0,
        plan_length=len(drafts),
        transitions=0,
        motion="reach",
        end=f"{module_id}.{connector}",
        moving=[state.topology.module_ids[m] for m in modules],
        reach=reached,
        ompl_planner=options.ompl_planner,
    )
    goal = state.configuration.with_topology(start.topology)
    return build_document(
        start,
        goal,
        drafts,
        stats=summary,
        seed=options.seed,
        motion=settings.motion,
        goal_match=GoalMatch(match="exact", joint_states=["*"]),
    )
