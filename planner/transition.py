"""The transition primitive in geometry: find the alignment, plan the way there.

For a :class:`~planner.candidates.TransitionSpec` from a :class:`PlanState`,
:func:`prepare_transition` does the inverse kinematics (:mod:`planner.faces`): the
joint state with the faces mated, and the approach state with the mover's face
``l_dk`` from the target's; the short approach between the two is checked at every
waypoint (the two faces exempt). That is enough to know the new state, so the search
can go on from it; :func:`finish_transition` then plans the motion to the approach
state with OMPL, keeping the two centres at least ``2 L + l_dk`` apart so the faces
do not meet before the approach. The connection is made after the last waypoint and
M_P released; the released faces stay exempt from collision tests until a later
motion parts them. :func:`realize_transition` does both.
"""

from __future__ import annotations

import math
from collections.abc import Mapping
from dataclasses import dataclass, replace

import numpy as np

from kinematics._types import FloatArray
from kinematics.constants import CONNECTOR_INDEX
from planner.candidates import TransitionSpec, apply_transition
from planner.collide import Collider
from planner.context import PlanContext, PlanState, StepDraft
from planner.faces import axis_start, passes_condition_2, path_modules, solve_face
from planner.paths import plan_motion
from planner.relock import faces_aligned, touching_face
from planner.sampling import densify, timed, verify
from planner.space import MotionSpace
from topology.errors import PathPlanningError, StructureError
from topology.parts import Port

__all__ = [
    "ALTERNATIVE_SPREAD_RAD",
    "PART_MM",
    "PreparedTransition",
    "drop_parted",
    "finish_transition",
    "plan_densified",
    "prepare_transition",
    "realize_transition",
]

#: Released faces farther apart than this have parted (the simulator's closure tolerance).
PART_MM = 3.0
#: A module whose SLG angles change less than this over a motion is not listed (rad).
STILL_RAD = 1e-9
#: How far (rad, per pose parameter, one standard deviation) another alignment starts.
ALTERNATIVE_SPREAD_RAD = 0.3


@dataclass(frozen=True, eq=False)
class PreparedTransition:
    """A transition whose alignment is found and whose motion is still to plan.

    Attributes:
        spec: the transition.
        before: the state it starts from; ``after``: the state it leads to.
        free: the motion space up to the approach state (faces kept apart).
        approach: (n, d) the checked approach from the approach state to contact.
        moving: the modules that move.
        relock: the faces already touch, aligned: the connection is locked again
            where it stands, with no motion (``free`` and ``approach`` unused).
    """

    spec: TransitionSpec
    before: PlanState
    after: PlanState
    free: MotionSpace | None
    approach: FloatArray
    moving: tuple[str, ...]
    relock: bool = False


def prepare_transition(
    ctx: PlanContext,
    state: PlanState,
    spec: TransitionSpec,
    *,
    max_path_modules: int = 4,
    attempt: int = 0,
    from_slg: Mapping[str, FloatArray] | None = None,
) -> PreparedTransition | None:
    """The alignment and the new state of a transition, or None when it cannot be done.

    ``attempt`` > 0 asks for another alignment than the first (the contact solved from
    a start perturbed by ``attempt`` times ``ALTERNATIVE_SPREAD_RAD``), for when no
    motion reaches the first one. ``from_slg`` (module id -> SLG angles, rad), when
    given, is where the first alignment is solved from instead: joint states known to
    mate these faces (a plan from the goal back, where it made or released them).

    Raises:
        PlanningTimeout, PlanningCancelled: the budget ran out.
    """
    model = state.model
    topo = model.topology
    mover, target = topo.index_of(spec.mover), topo.index_of(spec.target)
    ends = (
        (mover, CONNECTOR_INDEX[spec.mover_connector]),
        (target, CONNECTOR_INDEX[spec.target_connector]),
    )
    touching = touching_face(state, spec)
    if touching is not None:
        if touching.deflection_quarters != spec.deflection_quarters:
            return None  # the faces touch at another deflection
        if faces_aligned(state, spec):
            after = _after(state, spec, state.poses)
            return (
                None
                if after is None
                else PreparedTransition(
                    spec, state, after, None, state.poses[:0, :0], (), relock=True
                )
            )
    # a face touching again is exempt once (it is the connection about to be made);
    # a face of the new connection still touching another released face parts from it
    # in this motion: exempt from it on the way (the start touches), not at the contact
    made = {Port(spec.mover, spec.mover_connector), Port(spec.target, spec.target_connector)}
    others = [c for c in state.touching if c is not touching]
    parting = [c for c in others if made.intersection(c.ports)]
    kept = [c for c in others if c not in parting]
    extra = [*kept, spec.connection]
    modules = path_modules(model, mover, target, max_path_modules)
    try:
        contact = MotionSpace(model, state.poses, modules, extra)
    except StructureError:
        return None  # the new connection's faces cannot all be mated at once
    if contact.dim == 0 or not passes_condition_2(ctx, state, contact, spec):
        return None
    if from_slg is not None and attempt == 0:
        hinted = state.configuration.with_joint_states(from_slg)
        poses = model.poses_of(hinted)[0]
        q_from = poses[contact.variables[:, 0], contact.variables[:, 1]]
        q_axis: FloatArray | None = np.clip(q_from, contact.lower, contact.upper)
    else:
        q_axis = axis_start(ctx, state, contact, ends)
    if q_axis is None and attempt > 0:
        # not from where the modules stand (a local solve, maybe in a bad basin): from
        # a start perturbed as another alignment's is
        q_axis = axis_start(
            ctx,
            state,
            contact,
            ends,
            start=_perturbed(ctx, contact, contact.q0, attempt),
            tag=attempt,
        )
    elif q_axis is not None and attempt > 0:
        q_axis = _perturbed(ctx, contact, q_axis, attempt)
    if q_axis is None:
        return None
    deflection = spec.deflection_quarters * math.pi / 2
    found = _contact_and_approach(ctx, contact, ends, deflection, q_axis)
    if found is None:
        return None
    q_contact, approach = found
    after = _after(state, spec, contact.poses(q_contact))
    if after is None:
        return None
    centres0, _ = model.frames(state.poses)
    now = float(np.linalg.norm(centres0[mover] - centres0[target]))
    keep = min(2 * model.L_mm + ctx.settings.approach_mm - 0.5, now - 0.1)
    on_the_way = [*kept, *parting] if parting else extra
    try:
        free = MotionSpace(
            model, state.poses, modules, on_the_way, min_centre_mm={(mover, target): keep}
        )
    except StructureError:  # pragma: no cover - the released faces were valid before
        return None
    moving = tuple(topo.module_ids[m] for m in contact.moving)
    return PreparedTransition(spec, state, after, free, approach, moving)


def _perturbed(ctx: PlanContext, space: MotionSpace, q: FloatArray, attempt: int) -> FloatArray:
    """``q`` perturbed for the ``attempt``-th other alignment, within the space's bounds."""
    noise = ctx.rng().normal(0.0, attempt * ALTERNATIVE_SPREAD_RAD, len(q))
    return np.clip(q + noise, space.lower, space.upper)


def _contact_and_approach(
    ctx: PlanContext,
    contact: MotionSpace,
    ends: tuple[tuple[int, int], tuple[int, int]],
    deflection: float,
    q_axis: FloatArray,
) -> tuple[FloatArray, FloatArray] | None:
    """The contact state and the checked approach into it, or None.

    The approach state is searched near the contact first, then more widely. A
    contact that sits against a constraint (backing off along any straight path
    breaks it) is solved once more, from the best approach state seen: backing off
    and coming in again finds a contact with room around it.
    """
    gap = ctx.settings.approach_mm
    start = q_axis
    for _ in range(2):
        q_contact = solve_face(ctx, contact, ends, deflection, 0.0, start).q
        if q_contact is None:
            return None
        for wide in (False, True):
            outcome = solve_face(ctx, contact, ends, deflection, gap, q_contact, wide=wide)
            if outcome.q is None:
                continue
            approach = densify(
                contact,
                np.array([outcome.q, q_contact]),
                max_step_rad=ctx.settings.motion.max_step_rad,
            )
            try:
                verify(contact, approach)
            except PathPlanningError:
                continue
            return q_contact, approach
        start = outcome.best_q  # the wide search's best approach state
    return None


def finish_transition(ctx: PlanContext, prepared: PreparedTransition) -> StepDraft | None:
    """The timed motion of a prepared transition, or None when OMPL finds no path.

    Raises:
        PlanningTimeout, PlanningCancelled: the budget ran out.
    """
    if prepared.relock or prepared.free is None:
        return _draft(prepared, np.zeros(1), np.zeros((1, 0, 6)))
    try:
        path = plan_densified(ctx, prepared.free, prepared.approach[0])
    except PathPlanningError:
        return None
    full = np.vstack([path, prepared.approach[1:]])
    times, slg = timed(prepared.free, full, ctx.settings.motion)
    return _draft(prepared, times, slg)


def _draft(prepared: PreparedTransition, times: FloatArray, slg: FloatArray) -> StepDraft:
    spec = prepared.spec
    # list only the modules that move (the others hold still in the replay too)
    moves = np.flatnonzero(np.ptp(slg, axis=0).max(axis=-1, initial=0.0) > STILL_RAD)
    return StepDraft(
        kind="transition",
        module_ids=tuple(prepared.moving[i] for i in moves),
        connectors=(
            (spec.mover, spec.mover_connector),
            (spec.target, spec.target_connector),
            (str(spec.parent.node), str(spec.parent.connector)),
            (spec.mover, spec.mover_input),
        ),
        times_s=times,
        slg_rad=slg[:, moves],
        connect=spec.connection,
        release=spec.released,
        note=f"{spec}; the faces touch: locked again in place" if prepared.relock else str(spec),
    )


def realize_transition(
    ctx: PlanContext, state: PlanState, spec: TransitionSpec, *, max_path_modules: int = 4
) -> tuple[PlanState, StepDraft] | None:
    """:func:`prepare_transition` then :func:`finish_transition`: new state and motion."""
    prepared = prepare_transition(ctx, state, spec, max_path_modules=max_path_modules)
    if prepared is None:
        return None
    draft = finish_transition(ctx, prepared)
    return None if draft is None else (prepared.after, draft)


def plan_densified(ctx: PlanContext, space: MotionSpace, q_goal: FloatArray) -> FloatArray:
    """OMPL from the space's start to ``q_goal``, densified and checked; one finer retry.

    Raises:
        PathPlanningError: no path, or a densified waypoint is not valid twice.
    """
    settings = ctx.settings
    resolution = settings.resolution_rad
    for attempt in range(2):
        path = _ompl_with_fallback(ctx, space, q_goal, resolution)
        dense = densify(space, path, max_step_rad=settings.motion.max_step_rad)
        try:
            verify(space, dense)
            return dense
        except PathPlanningError:
            if attempt == 1:
                raise
            resolution /= 4.0
    raise AssertionError("unreachable")  # pragma: no cover


def _ompl_with_fallback(
    ctx: PlanContext, space: MotionSpace, q_goal: FloatArray, resolution_rad: float
) -> FloatArray:
    """The settings' OMPL planner, then its fallback planner on the same motion."""
    settings = ctx.settings
    tries: list[tuple[str, float | None]] = [(settings.ompl_planner, None)]
    fallback = settings.fallback_planner
    if fallback is not None and fallback != settings.ompl_planner:
        tries.append((fallback, settings.fallback_range_rad))
    for k, (name, range_rad) in enumerate(tries):
        try:
            return plan_motion(
                space.q0,
                q_goal,
                space.is_valid,
                lower=space.lower,
                upper=space.upper,
                planner=name,
                time_limit_s=min(settings.motion_time_s, max(ctx.budget.remaining_s(), 1e-3)),
                resolution_rad=resolution_rad,
                seed=ctx.ompl_seed(),
                budget=ctx.budget,
                stats=ctx.stats,
                valid_batch=space.valid_batch,
                max_checks=settings.motion_checks,
                range_rad=range_rad,
                try_straight=k == 0,
            )
        except PathPlanningError:
            if k == len(tries) - 1:
                raise
            ctx.stats.extra["fallback_motions"] = ctx.stats.extra.get("fallback_motions", 0) + 1
    raise AssertionError("unreachable")  # pragma: no cover


def _after(state: PlanState, spec: TransitionSpec, poses: FloatArray) -> PlanState | None:
    """The state after the connection is made and M_P released (None: bodies too near)."""
    model = state.model
    slg = model.slg_of(poses)
    configuration = state.configuration.with_joint_states(slg)
    new_topology = apply_transition(state.topology, spec)
    configuration = configuration.with_topology(new_topology)
    released = replace(spec.released, locked=False)
    made = {Port(spec.mover, spec.mover_connector), Port(spec.target, spec.target_connector)}
    # faces mated again are no longer merely touching
    still = {c for c in state.touching if not made.intersection(c.ports)}
    new = PlanState(configuration, frozenset({*still, released}))
    return drop_parted(new)


def drop_parted(state: PlanState) -> PlanState | None:
    """Forget released faces that a motion has parted (as the simulator does).

    Faces more than ``PART_MM`` apart are no longer exempt from collision tests; None
    when their bodies are then too near (the motion left them neither mated nor clear).
    """
    if not state.touching:
        return state
    centre_T, conn_T = state.model.frames_full(state.poses)
    keep = set()
    for conn in state.touching:
        fa = state.model.port_frame(conn_T, conn.a)
        fb = state.model.port_frame(conn_T, conn.b)
        if np.linalg.norm(fa[:3, 3] - fb[:3, 3]) <= PART_MM:
            keep.add(conn)
    if len(keep) == len(state.touching):
        return state
    if not Collider(state.topology, keep).free(centre_T[None], conn_T[None])[0]:
        return None
    return PlanState(state.configuration, frozenset(keep))
