"""What the service asks of the rest of the project, in one place.

:class:`Domain` bundles the calls the service makes into the core: checking a
configuration, planning (run in a worker process), replaying a plan, rendering its
preview and applying a step's connection changes to the robot's topology.
:func:`default_domain` wires the project's own implementations; a test may pass
its own :class:`Domain` to ``create_app``.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass, field
from typing import Any

from api.service.jobs import PlanFunction
from api.service.problems import ProblemItem

__all__ = ["ConfigurationCheck", "Domain", "default_domain"]


@dataclass(frozen=True)
class ConfigurationCheck:
    """The outcome of checking a configuration document.

    ``errors`` lists every problem (structural and geometric) with its place in the
    document; ``configuration`` is the normalised document when it parsed.
    """

    valid: bool
    errors: list[ProblemItem] = field(default_factory=list)
    key: str | None = None
    configuration: dict[str, Any] | None = None


@dataclass(frozen=True)
class Domain:
    """The core calls of the service.

    Attributes:
        check_configuration: document -> :class:`ConfigurationCheck` (never raises
            for a bad document; the problems are the answer).
        plan: the planning function run in a worker process (a module-level function).
        replay: (plan document, the request's planner options) -> the simulator's
            report as JSON data (``"ok"``, ``"steps"``); the options say how the
            goal is matched.
        preview: (plan document, options) -> a standalone HTML page.
        apply_changes: (configuration, journal entries of confirmed steps) -> the
            configuration with their connections made and released.
        slg_of: configuration -> module id -> its six SLG angles (deg).
        with_slg: (configuration, module id -> six SLG angles) -> the configuration
            with those joint states.
        topology_differences: (robot's configuration, plan's start) -> every
            module, connection or deflection in which their topologies differ.
        example_start: the configuration simulated modules start in (the paper's
            example), or ``None``.
        warm_up: run once in every planning process before its first job (imports),
            a module-level function; or ``None``.
    """

    check_configuration: Callable[[Any], ConfigurationCheck]
    plan: PlanFunction
    replay: Callable[[dict[str, Any], dict[str, Any]], dict[str, Any]]
    preview: Callable[[dict[str, Any], dict[str, Any]], str]
    apply_changes: Callable[[dict[str, Any], list[dict[str, Any]]], dict[str, Any]]
    slg_of: Callable[[dict[str, Any]], dict[str, list[float]]]
    with_slg: Callable[[dict[str, Any], dict[str, list[float]]], dict[str, Any]]
    topology_differences: Callable[[dict[str, Any], dict[str, Any]], list[ProblemItem]]
    example_start: Callable[[], dict[str, Any]] | None = None
    warm_up: Callable[[], None] | None = None


def default_domain() -> Domain:
    """The project's own implementations (imported here, not at module import)."""
    from api.service.core_adapters import domain

    return domain()
