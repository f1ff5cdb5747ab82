"""Test doubles for the service: a real but trivial planning function.

The trivial planner makes global rotations from the start's joint states to the goal's
(same modules, same connections), one per 10 deg of the largest SLG change;
``max_expansions`` sets how long it "searches" (10 ms an expansion, calling
``should_stop`` and ``progress`` between), and a few seeds make it fail in the ways
the service must handle.
"""

from __future__ import annotations

import json
import math
import os
import time
from collections.abc import Callable
from pathlib import Path
from typing import Any

from api.service import core
from api.service.domain import Planner
from topology.errors import InvalidProblem, NoPlanFound, PlanningCancelled
from topology.plan import PlanDocument

GOLDEN_PLAN = Path(__file__).parent / "data" / "paper_transition_plan.json"
SEED_NO_PLAN = 13
SEED_CRASH = 666
SEED_BUG = 7
RATE_DEG_S = 10.0
STEP_DEG = 10.0


def golden_plan() -> dict[str, Any]:
    data: dict[str, Any] = json.loads(GOLDEN_PLAN.read_text())
    return data


def paper_start() -> dict[str, Any]:
    start: dict[str, Any] = golden_plan()["start"]
    return start


def trivial_plan(
    start: dict[str, Any],
    goal: dict[str, Any],
    options: dict[str, Any],
    *,
    should_stop: Callable[[], bool],
    progress: Callable[[dict[str, Any]], None],
) -> dict[str, Any]:
    for i in range(int(options.get("max_expansions") or 1)):
        if should_stop():
            raise PlanningCancelled(f"cancelled after {i} expansions")
        progress({"nodes_expanded": i + 1})
        time.sleep(0.01)
    if options["seed"] == SEED_NO_PLAN:
        raise NoPlanFound("no plan within the limits")
    if options["seed"] == SEED_CRASH:
        os._exit(3)
    if options["seed"] == SEED_BUG:
        raise RuntimeError("a bug in the planner")
    a, b = core.slg_of(start), core.slg_of(goal)
    if set(a) != set(b):
        raise InvalidProblem(
            "start and goal have different modules", [f"{sorted(a)} vs {sorted(b)}"]
        )
    moving = sorted(m for m in b if a[m] != b[m])
    span = max([abs(x - y) for m in moving for x, y in zip(a[m], b[m], strict=True)] or [0.0])
    n = max(1, math.ceil(span / STEP_DEG))
    steps, t = [], 0.0
    for k in range(n if moving else 0):
        here = {m: _between(a[m], b[m], k / n) for m in moving}
        there = {m: _between(a[m], b[m], (k + 1) / n) for m in moving}
        t_end = round(t + span / n / RATE_DEG_S + 0.01, 4)
        waypoints = [{"t_s": t, "slg_deg": here}, {"t_s": t_end, "slg_deg": there}]
        steps.append({"kind": "rotation", "modules": moving, "waypoints": waypoints})
        t = t_end
    doc = PlanDocument.model_validate(
        {
            "start": start,
            "goal": goal,
            "steps": steps,
            "stats": {"nodes_expanded": int(options.get("max_expansions") or 1)},
            "seed": options["seed"],
        }
    )
    return doc.model_dump(mode="json")


def _between(a: list[float], b: list[float], f: float) -> list[float]:
    return [x + f * (y - x) for x, y in zip(a, b, strict=True)]


#: The service's planner in the tests: real worker processes, a trivial search.
TRIVIAL_PLANNER = Planner(plan=trivial_plan)
