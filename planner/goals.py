"""Goals as people write them: a full configuration, or a topology alone.

:func:`plan_to_goal` is :func:`planner.plan` for a goal given as a configuration
document that may leave out joint states (``slg_deg`` omitted, or a module given only
as its id). Such a topology-only goal is matched by its topology alone: the planner
checks every goal it is given as the robot would have to be in it, so the goal's
topology is first realised (:func:`planner.realize.realize`, seeded by the plan's
seed; modules whose joint states are given keep them), and the plan then only has to
reach the topology. The plan document's goal is that realisation, its ``goal_match``
says ``joint_states: []`` (or the goal modules whose joint states were given and
asked for), and its ``stats`` say ``"goal": "topology"``.

>>> document = plan_to_goal(start, parse_document(text), PlanOptions(seed=1))  # doctest: +SKIP
>>> document.goal_match.joint_states  # doctest: +SKIP
[]
"""

from __future__ import annotations

from collections.abc import Callable
from typing import Any

from planner.options import ALL_MODULES, PlanOptions
from planner.realize import RealizeOptions, realize_document
from topology.configuration import Configuration
from topology.convert import configuration_from_document
from topology.document import ConfigurationDocument
from topology.errors import GeometryError, InvalidProblem
from topology.plan import GoalMatch, PlanDocument

__all__ = ["plan_to_goal", "realize_goal"]


def realize_goal(goal: ConfigurationDocument, options: PlanOptions) -> Configuration:
    """The configuration a topology-only goal is planned to (see the module docs).

    Raises:
        StructureError: the goal's structural problems, all of them with their JSON
            paths.
        InvalidProblem: joint states asked for (``goal_joint_states``) that the goal
            does not give, or a goal topology that cannot be realised (the reason).
    """
    given = {m.id for m in goal.modules if m.slg_deg is not None}
    wanted = options.goal_joint_states
    if tuple(wanted) == ALL_MODULES:
        wanted = tuple(m.id for m in goal.modules)
    ids = {m.id for m in goal.modules}
    missing = [m for m in wanted if m in ids and m not in given]
    if missing:
        raise InvalidProblem(
            "the goal gives no joint states for modules whose joint states the plan should reach",
            [f"goal_joint_states: goal module {m!r} has no slg_deg" for m in missing],
        )
    try:
        return realize_document(goal, options=RealizeOptions(seed=options.seed))
    except GeometryError as exc:
        raise InvalidProblem(f"the goal's topology: {exc}", exc.problems) from exc


def plan_to_goal(
    start: Configuration,
    goal: ConfigurationDocument | Configuration,
    options: PlanOptions | None = None,
    *,
    should_stop: Callable[[], bool] | None = None,
    progress: Callable[[dict[str, Any]], None] | None = None,
) -> PlanDocument:
    """Plan from ``start`` to ``goal``, a configuration or a (topology-only) document.

    A document with every joint state is planned to as :func:`planner.plan` does; a
    topology-only one as the module docs say. The arguments and the errors are those
    of :func:`planner.plan`, and those of :func:`realize_goal`.
    """
    from planner import plan  # at call time: the package imports this module

    options = options if options is not None else PlanOptions()
    if isinstance(goal, Configuration):
        return plan(start, goal, options, should_stop=should_stop, progress=progress)
    if not goal.topology_only:
        target = configuration_from_document(goal)
        return plan(start, target, options, should_stop=should_stop, progress=progress)
    target = realize_goal(goal, options)
    wanted = options.goal_joint_states
    if tuple(wanted) == ALL_MODULES:
        wanted = tuple(target.module_ids)
    document = plan(start, target, options, should_stop=should_stop, progress=progress)
    match = GoalMatch(match=options.match, joint_states=list(wanted))
    stats = {**document.stats, "goal": "topology"}
    return document.model_copy(update={"goal_match": match, "stats": stats})
