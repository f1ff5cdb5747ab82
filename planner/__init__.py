"""Reconfiguration planning: rotation and transition primitives chained by a search.

The entry point is :func:`plan` with :class:`PlanOptions`: from a start and a goal
:class:`~topology.configuration.Configuration` to a
:class:`~topology.plan.PlanDocument`. It raises the planning errors of
:mod:`topology.errors` (InvalidProblem, NoPlanFound, PlanningTimeout,
PlanningCancelled).
"""

from planner.options import ALL_MODULES, PlanOptions
from planner.paths import PLANNERS
from planner.reconfigure import plan

__all__ = ["ALL_MODULES", "PLANNERS", "PlanOptions", "plan"]
