"""The transition primitive in geometry: find the alignment, plan the way there.

For a :class:`~planner.candidates.TransitionSpec` from a :class:`PlanState`:

1. the modules on the tree path between the mover M_C and the target M_R (M_C, M_P,
   ..., M_R; at most ``max_path_modules``) are the variables, less what loops hold;
2. condition 2 (generalised) rejects hopeless cases fast when M_P's and M_R's centre
   frames are held;
3. inverse kinematics finds the joint state with the faces mated (face contact), then
   the one with the mover's face ``l_dk`` out along the target's axis (pre-contact);
4. OMPL plans from the current state to pre-contact, keeping the two centres at least
   ``2 L + l_dk`` apart so the faces do not meet before the approach;
5. the approach from pre-contact to contact is a straight line in pose space, every
   waypoint checked (the two faces exempt);
6. the connection is made, M_P released; the released faces stay exempt from the
   collision tests until a later motion parts them.

Returns the new state and a :class:`StepDraft`, or None when any stage fails.
"""

from __future__ import annotations

import math
from dataclasses import replace

import numpy as np

from kinematics._types import FloatArray
from kinematics.constants import CONNECTOR_INDEX
from planner.alignment import FaceError, alignment_residual, face_error
from planner.assembly import AssemblyModel
from planner.candidates import TransitionSpec, apply_transition
from planner.context import PlanContext, PlanState, StepDraft
from planner.ik import IkOutcome, solve_ik
from planner.paths import plan_motion
from planner.space import MotionSpace, densify, timed
from planner.workspace import condition_2
from topology.errors import PathPlanningError
from topology.parts import Port

__all__ = ["passes_condition_2", "path_modules", "plan_densified", "realize_transition"]

_ROLE_NAMES = "ABCD"
_PART_MM = 20.0  # released faces this far apart have parted


def _role(model: AssemblyModel, module: int, connector: int) -> str:
    return _ROLE_NAMES[int(model.perm[module][connector])]


def _chain(model: AssemblyModel, module: int) -> list[int]:
    out = []
    while module >= 0:
        out.append(module)
        module = int(model.parent[module])
    return out


def path_modules(model: AssemblyModel, mover: int, target: int, limit: int = 4) -> list[int]:
    """Modules on the tree path from ``mover`` to ``target``, both included.

    When the path is longer than ``limit``, the modules nearest the two ends are kept.
    """
    up_m, up_t = _chain(model, mover), _chain(model, target)
    common = next((m for m in up_m if m in up_t), None)
    if common is None:
        side_m, side_t = up_m, up_t
    else:
        side_m = up_m[: up_m.index(common) + 1]
        side_t = up_t[: up_t.index(common)]
    if len(side_m) + len(side_t) > limit:
        keep_t = min(len(side_t), limit // 2)
        side_m, side_t = side_m[: limit - keep_t], side_t[:keep_t]
    return side_m + side_t[::-1]


def _centre_held(space: MotionSpace, module: int) -> bool:
    """Whether no variable moves the module's centre frame (its ancestors hold)."""
    m = int(space.model.parent[module])
    while m >= 0:
        if m in space.moving:
            return False
        m = int(space.model.parent[m])
    return True


def passes_condition_2(
    ctx: PlanContext, state: PlanState, space: MotionSpace, spec: TransitionSpec
) -> bool:
    """Condition 2 when M_P's and M_R's centre frames are held; True when not testable."""
    model = state.model
    mover = model.topology.index_of(spec.mover)
    parent = int(model.parent[mover])
    target = model.topology.index_of(spec.target)
    if not (_centre_held(space, parent) and _centre_held(space, target)):
        return True
    centre_T, _ = model.frames_full(state.poses)
    return condition_2(
        ctx.table,
        mover_role=_role(model, mover, CONNECTOR_INDEX[spec.mover_connector]),
        parent_T=centre_T[parent],
        parent_role=_role(model, parent, int(model.parent_connector[mover])),
        target_T=centre_T[target],
        target_role=_role(model, target, CONNECTOR_INDEX[spec.target_connector]),
        centre_mm=2 * model.L_mm,
    )


def _apart_pairs(space: MotionSpace) -> list[tuple[int, int]]:
    """Pairs with a moved module and no face contact: their bodies must stay apart."""
    model = space.model
    linked = {frozenset(f[::2]) for f in space.faces}
    affected = set(space.affected)
    n = model.n_modules
    return [
        (i, j)
        for i in range(n)
        for j in range(i + 1, n)
        if (i in affected or j in affected) and frozenset((i, j)) not in linked
    ]


def _solve_face(
    ctx: PlanContext,
    space: MotionSpace,
    ends: tuple[tuple[int, int], tuple[int, int]],
    deflection_rad: float | None,
    gap_mm: float,
    q_start: FloatArray,
) -> IkOutcome:
    """Inverse kinematics of one face alignment.

    ``deflection_rad=None`` aligns position and axis only (the relaxation shared by
    the four deflections; accepted on alignment alone). Otherwise a solution counts
    only if it is aligned within the tolerances and valid.
    """
    settings = ctx.settings
    mover, target = ends
    residual = alignment_residual(
        space,
        mover,
        target,
        deflection_rad=deflection_rad,
        gap_mm=gap_mm,
        reg_mm_per_rad=settings.reg_mm_per_rad if gap_mm == 0.0 else 4 * settings.reg_mm_per_rad,
        q_ref=space.q0 if gap_mm == 0.0 else q_start,
        apart=_apart_pairs(space),
    )
    L = space.model.L_mm

    def errors(q: FloatArray) -> tuple[FaceError, float]:
        _, conn_T = space.model.frames(space.poses(q))
        fm, ft = conn_T[mover], conn_T[target]
        along = float((fm[:3, 3] - ft[:3, 3]) @ ft[:3, 2])
        return face_error(fm, ft, deflection_rad or 0.0), along

    def score(q: FloatArray) -> float:
        err, _ = errors(q)
        twist = 0.0 if deflection_rad is None else err.deflection_rad
        return abs(err.position_mm - gap_mm) + L * (err.axis_rad + twist)

    def accept(q: FloatArray) -> bool:
        err, along = errors(q)
        if deflection_rad is None:
            return err.position_mm <= 0.5 and err.axis_rad <= math.radians(0.5)
        if gap_mm > 0.0:
            near = abs(err.position_mm - gap_mm) <= settings.approach_tol_mm
            if not (near and along > 0.0 and err.within(math.inf, settings.approach_angle_rad)):
                return False
        elif not err.within(settings.position_tol_mm, settings.angle_tol_rad):
            return False
        return space.first_problem(q) is None

    return solve_ik(
        residual,
        q_start,
        lower=space.lower,
        upper=space.upper,
        accept=accept,
        rng=ctx.rng(),
        score=score,
        options=settings.ik if gap_mm == 0.0 else replace(settings.ik, spread_rad=0.1),
        budget=ctx.budget,
        stats=ctx.stats,
    )


def _axis_start(
    ctx: PlanContext,
    state: PlanState,
    space: MotionSpace,
    ends: tuple[tuple[int, int], tuple[int, int]],
) -> FloatArray | None:
    """The position-and-axis alignment shared by the four deflections (cached per state).

    None when even that cannot be reached: then no deflection can.
    """
    key = (id(state), ends)
    hit = ctx.axis_cache.get(key)
    if hit is not None and hit[0] is state:
        return hit[1]
    outcome = _solve_face(ctx, space, ends, None, 0.0, space.q0)
    ctx.axis_cache[key] = (state, outcome.q)
    return outcome.q


def realize_transition(
    ctx: PlanContext, state: PlanState, spec: TransitionSpec, *, max_path_modules: int = 4
) -> tuple[PlanState, StepDraft] | None:
    """The transition's new state and motion, or None when it cannot be done.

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
    mating = (ends[0][0], ends[0][1], ends[1][0], ends[1][1])
    touching = state.touching_faces()
    modules = path_modules(model, mover, target, max_path_modules)
    contact = MotionSpace(model, state.poses, modules, [*touching, mating])
    if contact.dim == 0 or not passes_condition_2(ctx, state, contact, spec):
        return None
    q_axis = _axis_start(ctx, state, contact, ends)
    if q_axis is None:
        return None
    deflection = spec.deflection_quarters * math.pi / 2
    q_contact = _solve_face(ctx, contact, ends, deflection, 0.0, q_axis).q
    if q_contact is None:
        return None
    gap = ctx.settings.approach_mm
    q_pre = _solve_face(ctx, contact, ends, deflection, gap, q_contact).q
    if q_pre is None:
        return None
    centres0, _ = model.frames(state.poses)
    now = float(np.linalg.norm(centres0[mover] - centres0[target]))
    keep = min(2 * model.L_mm + gap - 0.5, now - 0.1)
    free = MotionSpace(
        model, state.poses, modules, [*touching, mating], min_centre_mm={(mover, target): keep}
    )
    try:
        path = plan_densified(ctx, free, q_pre)
        approach = densify(
            contact, np.array([q_pre, q_contact]), max_step_rad=ctx.settings.motion.max_step_rad
        )
    except PathPlanningError:
        return None
    full = np.vstack([path, approach[1:]])
    times, slg = timed(contact, full, 0.0, ctx.settings.motion)
    new_poses = contact.poses(full[-1])
    new_state = _after(state, spec, new_poses)
    if new_state is None:
        return None
    ids = tuple(topo.module_ids[m] for m in contact.moving)
    draft = StepDraft(
        kind="transition",
        module_ids=ids,
        connectors=(
            (spec.mover, spec.mover_connector),
            (spec.target, spec.target_connector),
            (str(spec.parent.node), str(spec.parent.connector)),
            (spec.mover, spec.mover_input),
        ),
        times_s=times,
        slg_rad=slg,
        connect=spec.connection,
        release=spec.released,
        note=str(spec),
    )
    return new_state, draft


def plan_densified(ctx: PlanContext, space: MotionSpace, q_goal: FloatArray) -> FloatArray:
    """OMPL from the space's start to ``q_goal``, densified and checked; one finer retry.

    Raises:
        PathPlanningError: no path, or a densified waypoint is not valid twice.
    """
    settings = ctx.settings
    resolution = settings.resolution_rad
    for attempt in range(2):
        path = plan_motion(
            space.q0,
            q_goal,
            space.is_valid,
            lower=space.lower,
            upper=space.upper,
            planner=settings.ompl_planner,
            time_limit_s=min(settings.motion_time_s, max(ctx.budget.remaining_s(), 1e-3)),
            resolution_rad=resolution,
            seed=ctx.ompl_seed(),
            budget=ctx.budget,
            stats=ctx.stats,
        )
        try:
            return densify(space, path, max_step_rad=settings.motion.max_step_rad)
        except PathPlanningError:
            if attempt == 1:
                raise
            resolution /= 4.0
    raise AssertionError("unreachable")  # pragma: no cover


def _after(state: PlanState, spec: TransitionSpec, poses: FloatArray) -> PlanState | None:
    """The state after the connection is made and M_P released."""
    model = state.model
    slg = model.slg_of(poses)
    configuration = state.configuration.with_joint_states(slg)
    new_topology = apply_transition(state.topology, spec)
    configuration = configuration.with_topology(new_topology)
    released = (spec.parent, Port(spec.mover, spec.mover_input))
    new = PlanState(configuration, frozenset({*state.touching, released}))
    return _drop_parted(new)


def _drop_parted(state: PlanState) -> PlanState:
    """Forget released faces that have moved apart."""
    if not state.touching:
        return state
    _, conn_T = state.model.frames(state.poses)
    keep = set()
    for a, b in state.touching:
        fa = state.model.port_frame(conn_T, a)
        fb = state.model.port_frame(conn_T, b)
        if np.linalg.norm(fa[:3, 3] - fb[:3, 3]) < _PART_MM:
            keep.add((a, b))
    if len(keep) == len(state.touching):
        return state
    return PlanState(state.configuration, frozenset(keep))
