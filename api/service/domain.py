"""The two parts the service is given rather than builds: its planner and its robot.

``create_app(settings, planner=..., robot=...)`` takes both; the project's own are
:data:`PROJECT_PLANNER` (``planner.plan`` in worker processes) and the hardware
bridge's robot (:func:`api.service.bridge_robot.robot_from_settings`). Everything else
the service needs of the core it calls directly (:mod:`api.service.core`).
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass
from typing import Any, Protocol

from api.service.robot import RobotBackend
from api.service.settings import ServiceSettings
from api.service.store import Store

__all__ = ["PROJECT_PLANNER", "PlanFunction", "Planner", "RobotFactory", "plan_job", "warm_up"]


class PlanFunction(Protocol):
    """The planning call a job makes (a module-level function, so that it pickles).

    ``start`` and ``goal`` are checked configuration documents, ``options`` the
    request's planner options (:class:`api.service.schemas.PlanRequest`'s, with the
    time limit filled in); returns the plan document as JSON data. Raises the
    project's planning errors (``PlanningCancelled`` when ``should_stop`` said so).
    """

    def __call__(
        self,
        start: dict[str, Any],
        goal: dict[str, Any],
        options: dict[str, Any],
        *,
        should_stop: Callable[[], bool],
        progress: Callable[[dict[str, Any]], None],
    ) -> dict[str, Any]: ...


@dataclass(frozen=True)
class Planner:
    """What the planning workers run: ``plan`` for each job, ``warm_up`` once in every
    fresh worker process before its first job (imports); both module-level functions."""

    plan: PlanFunction
    warm_up: Callable[[], None] | None = None


#: The robot the service drives, built at start-up from the settings and the store
#: (simulated modules start where the store last saw them).
RobotFactory = Callable[[ServiceSettings, Store], RobotBackend]


def plan_job(
    start: dict[str, Any],
    goal: dict[str, Any],
    options: dict[str, Any],
    *,
    should_stop: Callable[[], bool],
    progress: Callable[[dict[str, Any]], None],
) -> dict[str, Any]:
    """One planning call (:func:`planner.plan`, or for a motion request
    :func:`planner.reach.reach`) on configuration documents; runs in a planning worker
    process. Returns the plan document as JSON data.

    Raises:
        InvalidProblem, NoPlanFound, PlanningTimeout, PlanningCancelled: the planner's.
        InputError: an option the planner refuses.
    """
    from api.service.core import configuration
    from api.service.schemas import plan_options
    from planner import plan_to_goal
    from topology.document import ConfigurationDocument

    if "motion" in options:  # POST /motions: a connector to its targets
        from api.motions import run_reach, targets_from_data

        motion = options["motion"]
        document = run_reach(
            configuration(start),
            motion["connector"],
            targets_from_data(motion["targets"]),
            options,
            should_stop=should_stop,
            progress=progress,
        )
        return document.model_dump(mode="json")
    document = plan_to_goal(  # a topology-only goal is realised first
        configuration(start),
        ConfigurationDocument.model_validate(goal),
        plan_options(options),
        should_stop=should_stop,
        progress=progress,
    )
    out: dict[str, Any] = document.model_dump(mode="json")
    return out


def warm_up() -> None:
    """In a fresh planning process: load the planner before the first job needs it."""
    import planner  # noqa: F401


PROJECT_PLANNER = Planner(plan=plan_job, warm_up=warm_up)
