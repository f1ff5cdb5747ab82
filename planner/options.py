"""The options of :func:`planner.plan`, checked when they are made."""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from typing import Literal

from planner.context import PlanSettings
from planner.paths import PLANNERS
from topology.errors import InputError

__all__ = ["ALL_MODULES", "PlanOptions"]

#: ``goal_joint_states=ALL_MODULES`` asks for every goal module's joint state.
ALL_MODULES: tuple[str, ...] = ("*",)


@dataclass(frozen=True, kw_only=True)
class PlanOptions:
    """How to plan.

    Attributes:
        planner: "astar" (fewest transitions, guided by the connections still missing)
            or "bfs" (fewest primitives, breadth-first; for small problems).
        ompl_planner: the OMPL planner of every joint motion (see ``planner.PLANNERS``).
        time_limit_s: wall-clock limit of the whole run.
        max_expansions: search nodes expanded at most.
        seed: every random choice derives from it; the same seed gives the same plan.
        match: "renaming" (a goal up to renaming modules) or "exact" (module ids count).
        goal_joint_states: goal module ids whose joint states (from the goal
            configuration) the plan must reach at the end; ``("*",)`` for all, ``()``
            for none (then only the topology has to match).
        max_path_modules: modules on the kinematic path of a transition that may move.
        heuristic: "matching" (modules out of place once the start's are matched to
            the goal's, :mod:`planner.matching`; nodes keyed by module ids) or "counts"
            (the connections and module signatures the topology lacks; nodes keyed up
            to renaming).
        weight: A* orders by ``g + weight * h``; 1 finds the fewest transitions among
            those found feasible, above 1 (weighted A*, the default 2) at most
            ``weight`` times as many, usually much sooner.
        shorten: once a plan is found, look for a shorter one in which a module the
            plan moves more than once moves fewer times (:mod:`planner.shorten`), for as long
            as the search took (at least 2 s) within ``time_limit_s``.
        reverse: when the plan found has more transitions than every plan needs at
            least, also plan from the goal back to the start and turn that plan round
            (:mod:`planner.reverse`), on the same allowance as shortening; the turned
            plan is kept only when it replays without a violation and is shorter.
        settings: the primitives' tunable defaults (OMPL time per motion, IK effort,
            the motion model, tolerances); ``ompl_planner`` above overrides theirs.

    Raises:
        InputError: an option out of range, with its name and value.
    """

    planner: Literal["astar", "bfs"] = "astar"
    ompl_planner: str = "RRTConnect"
    time_limit_s: float = 60.0
    max_expansions: int = 1000
    seed: int = 0
    match: Literal["renaming", "exact"] = "renaming"
    goal_joint_states: tuple[str, ...] = ()
    max_path_modules: int = 4
    heuristic: Literal["matching", "counts"] = "matching"
    weight: float = 2.0
    shorten: bool = True
    reverse: bool = True
    settings: PlanSettings = field(default_factory=PlanSettings)

    def __post_init__(self) -> None:
        if self.planner not in ("astar", "bfs"):
            raise InputError(f"planner must be 'astar' or 'bfs', got {self.planner!r}")
        if self.ompl_planner not in PLANNERS:
            raise InputError(
                f"ompl_planner {self.ompl_planner!r} is not one of {', '.join(PLANNERS)}"
            )
        if not (isinstance(self.time_limit_s, int | float) and math.isfinite(self.time_limit_s)):
            raise InputError(f"time_limit_s must be a finite number, got {self.time_limit_s!r}")
        if self.time_limit_s <= 0:
            raise InputError(f"time_limit_s must be > 0, got {self.time_limit_s:g}")
        if not isinstance(self.max_expansions, int) or self.max_expansions < 1:
            raise InputError(f"max_expansions must be an integer >= 1, got {self.max_expansions}")
        if not isinstance(self.seed, int) or isinstance(self.seed, bool) or self.seed < 0:
            raise InputError(f"seed must be an integer >= 0, got {self.seed!r}")
        if self.match not in ("renaming", "exact"):
            raise InputError(f"match must be 'renaming' or 'exact', got {self.match!r}")
        if not isinstance(self.max_path_modules, int) or self.max_path_modules < 2:
            raise InputError(f"max_path_modules must be >= 2, got {self.max_path_modules}")
        if self.heuristic not in ("matching", "counts"):
            raise InputError(f"heuristic must be 'matching' or 'counts', got {self.heuristic!r}")
        if not (isinstance(self.weight, int | float) and 1.0 <= self.weight <= 100.0):
            raise InputError(f"weight must be a number in [1, 100], got {self.weight!r}")
        if not isinstance(self.shorten, bool):
            raise InputError(f"shorten must be true or false, got {self.shorten!r}")
        if not isinstance(self.reverse, bool):
            raise InputError(f"reverse must be true or false, got {self.reverse!r}")
        object.__setattr__(self, "goal_joint_states", tuple(self.goal_joint_states))
