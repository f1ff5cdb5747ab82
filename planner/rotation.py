"""The rotation primitive: modules reshape to target joint states, carrying their subtrees.

No connection changes. Condition 1 is checked first, explicitly: every connector of
a rotating module that carries a subtree must have its target direction inside its
role's workspace (:func:`planner.workspace.condition_1`). Parameters a loop holds
(:func:`planner.space.frozen_parameters`) must already be at their targets. OMPL
plans the motion in the pose parameters of the rotating modules.
"""

from __future__ import annotations

from collections.abc import Mapping

import numpy as np

from kinematics._types import FloatArray
from kinematics.module import pose_to_vectors
from planner.context import PlanContext, PlanState, StepDraft
from planner.sampling import timed
from planner.space import MotionSpace, frozen_parameters
from planner.transition import drop_parted, plan_densified
from planner.workspace import condition_1
from topology.errors import NoPlanFound, PathPlanningError

__all__ = ["realize_rotation"]

_HOLD_TOL_RAD = 1e-6
_ROLE_NAMES = "ABCD"


def _carrying_roles(state: PlanState, module: int) -> list[int]:
    """Role indices (0..2) of the module's connectors that carry a child."""
    model = state.model
    roles = []
    for child in range(model.n_modules):
        if model.parent[child] == module:
            roles.append(int(model.perm[module][model.parent_connector[child]]))
    return roles


def realize_rotation(
    ctx: PlanContext, state: PlanState, targets: Mapping[str, FloatArray], note: str = ""
) -> tuple[PlanState, StepDraft]:
    """Move modules to target pose parameters (module id -> (5,), relative to its input).

    Raises:
        NoPlanFound: condition 1 fails, a loop holds a parameter away from its target,
            or OMPL finds no path (the reason is in the message).
        PlanningTimeout, PlanningCancelled: the budget ran out.
    """
    model = state.model
    topo = state.topology
    goal = state.poses.copy()
    indices = [topo.index_of(m) for m in targets]
    for m, pose in zip(indices, targets.values(), strict=True):
        goal[m] = pose
    frozen = frozen_parameters(model)
    for m in indices:
        held = frozen[m] & (np.abs(goal[m] - state.poses[m]) > _HOLD_TOL_RAD)
        if held.any():
            raise NoPlanFound(
                f"module {topo.module_ids[m]!r}: a closed loop holds pose parameters "
                f"{np.flatnonzero(held).tolist()} away from the goal joint state"
            )
        roles = _carrying_roles(state, m)
        directions = pose_to_vectors(goal[m])[roles]
        passed = condition_1(ctx.table, [_ROLE_NAMES[r] for r in roles], directions)
        if not all(passed):
            bad = [_ROLE_NAMES[r] for r, ok in zip(roles, passed, strict=True) if not ok]
            raise NoPlanFound(
                f"module {topo.module_ids[m]!r}: condition 1 fails, connector role(s) {bad} "
                "have no workspace at the goal direction"
            )
    space = MotionSpace(model, state.poses, indices, tuple(state.touching))
    q_goal = goal[space.variables[:, 0], space.variables[:, 1]]
    problem = space.first_problem(q_goal)
    if problem is not None:
        raise NoPlanFound(f"the goal joint states are not valid: {problem}")
    try:
        path = plan_densified(ctx, space, q_goal)
    except PathPlanningError as exc:
        raise NoPlanFound(f"no collision-free rotation to the goal joint states: {exc}") from exc
    times, slg = timed(space, path, ctx.settings.motion)
    configuration = state.configuration.with_joint_states(model.slg_of(space.poses(path[-1])))
    new_state = drop_parted(PlanState(configuration, state.touching))
    if new_state is None:
        raise NoPlanFound("the rotation leaves released faces neither touching nor clear")
    draft = StepDraft(
        kind="rotation",
        module_ids=tuple(topo.module_ids[m] for m in space.moving),
        connectors=(),
        times_s=times,
        slg_rad=slg,
        note=note,
    )
    return new_state, draft
