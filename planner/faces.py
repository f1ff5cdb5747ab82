"""Inverse kinematics of a transition: which modules move, and the face alignments.

The modules on the tree path between the mover M_C and the target M_R (M_C, M_P, ...,
M_R; at most ``max_path_modules``) are the variables, less what loops hold.
Condition 2 (generalised) rejects hopeless cases fast when M_P's and M_R's centre
frames are held. Then, for the mated faces: the position-and-axis alignment shared by
the four deflections (cached per state: when it fails, no deflection can work), the
contact at the asked deflection, and the approach state ``l_dk`` away.
"""

from __future__ import annotations

import math
from dataclasses import replace

from kinematics._types import FloatArray
from kinematics.alignment import Alignment, measure_alignment
from kinematics.constants import CONNECTOR_INDEX
from planner.alignment import alignment_residual
from planner.assembly import AssemblyModel
from planner.candidates import TransitionSpec
from planner.context import PlanContext, PlanState
from planner.ik import IkOutcome, solve_ik
from planner.space import MotionSpace
from planner.workspace import condition_2

__all__ = ["axis_start", "passes_condition_2", "path_modules", "solve_face"]

_ROLE_NAMES = "ABCD"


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
    linked = space.linked
    affected = set(space.affected)
    n = model.n_modules
    return [
        (i, j)
        for i in range(n)
        for j in range(i + 1, n)
        if (i in affected or j in affected) and frozenset((i, j)) not in linked
    ]


def solve_face(
    ctx: PlanContext,
    space: MotionSpace,
    ends: tuple[tuple[int, int], tuple[int, int]],
    deflection_rad: float | None,
    gap_mm: float,
    q_start: FloatArray,
    *,
    wide: bool = False,
) -> IkOutcome:
    """Inverse kinematics of one face alignment.

    ``deflection_rad=None`` aligns position and axis only (the relaxation shared by
    the four deflections; accepted on alignment alone). Otherwise a solution counts
    only if it is aligned within the tolerances and valid. An approach (``gap_mm > 0``)
    stays near ``q_start`` (small perturbations, a strong pull to it) unless ``wide``:
    then it searches as widely as a contact does.
    """
    settings = ctx.settings
    mover, target = ends
    residual = alignment_residual(
        space,
        mover,
        target,
        deflection_rad=deflection_rad,
        gap_mm=gap_mm,
        reg_mm_per_rad=settings.reg_mm_per_rad
        if gap_mm == 0.0 or wide
        else 4 * settings.reg_mm_per_rad,
        q_ref=space.q0 if gap_mm == 0.0 else q_start,
        apart=_apart_pairs(space),
    )
    L = space.model.L_mm
    quarters = 0 if deflection_rad is None else round(deflection_rad / (math.pi / 2)) % 4

    def errors(q: FloatArray) -> tuple[Alignment, float]:
        _, conn_T = space.model.frames(space.poses(q))
        fm, ft = conn_T[mover], conn_T[target]
        along = float((fm[:3, 3] - ft[:3, 3]) @ ft[:3, 2])
        return measure_alignment(ft, fm, expected_quarters=quarters), along

    def score(q: FloatArray) -> float:
        err, _ = errors(q)
        twist = 0.0 if deflection_rad is None else float(err.deflection_error_rad)
        return abs(float(err.position_error_mm) - gap_mm) + L * (float(err.axis_error_rad) + twist)

    def turned(err: Alignment, angle_rad: float) -> bool:
        return bool(err.axis_error_rad <= angle_rad and err.deflection_error_rad <= angle_rad)

    def accept(q: FloatArray) -> bool:
        err, along = errors(q)
        position = float(err.position_error_mm)
        if deflection_rad is None:
            return position <= 0.5 and bool(err.axis_error_rad <= math.radians(0.5))
        if gap_mm > 0.0:
            near = abs(position - gap_mm) <= settings.approach_tol_mm
            if not (near and along > 0.0 and turned(err, settings.approach_angle_rad)):
                return False
        elif not (position <= settings.position_tol_mm and turned(err, settings.angle_tol_rad)):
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
        options=settings.ik if gap_mm == 0.0 or wide else replace(settings.ik, spread_rad=0.1),
        budget=ctx.budget,
        stats=ctx.stats,
    )


def axis_start(
    ctx: PlanContext,
    state: PlanState,
    space: MotionSpace,
    ends: tuple[tuple[int, int], tuple[int, int]],
    *,
    start: FloatArray | None = None,
    tag: int = 0,
) -> FloatArray | None:
    """The position-and-axis alignment shared by the four deflections, solved from
    ``start`` (default: where the modules stand).

    None when even that cannot be reached from there: then no deflection can. Cached
    for the run by the local kinematic chain (:func:`planner.move_cache.local_key`) and
    ``tag`` (which start), so nodes that differ only away from the path between the
    faces share one solve.
    """
    from planner.move_cache import local_key  # it builds on path_modules above

    key = (local_key(state, space, ends), tag)
    if key in ctx.axis_cache:
        ctx.stats.extra["axis_cache_hits"] = ctx.stats.extra.get("axis_cache_hits", 0) + 1
        return ctx.axis_cache[key]
    outcome = solve_face(ctx, space, ends, None, 0.0, space.q0 if start is None else start)
    ctx.axis_cache[key] = outcome.q
    return outcome.q
