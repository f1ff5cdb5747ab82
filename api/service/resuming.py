"""Start checks of an execution over HTTP: a plan's start, or where a resumed one goes on.

:func:`start_state_problems`: every measured SLG angle within the start tolerance of
the plan's start.

``POST /executions`` with ``"resume": <execution id>`` continues the plan of that
execution from the last state its journal confirmed (:func:`hw_bridge.resume.resume_point`;
the journal of a resumed execution carries what the one before it had confirmed). Before
anything moves the service checks the robot against the plan at that point: the
topology the plan has there (the journal's connections) and every measured SLG angle
within the start tolerance of the plan (of the step's path when its motion was not
confirmed). The bridge's executor checks again, connector phases included.
"""

from __future__ import annotations

from typing import Any

import numpy as np

from api.service import core
from api.service.problems import ApiProblem, ProblemItem, item
from api.service.robot import ModuleReading
from hw_bridge.plan_input import parse_plan
from hw_bridge.resume import ResumePoint, expected_state, path_distance_rad, resume_point
from kinematics.constants import SLG_NAMES
from topology.errors import ModurError
from topology.units import deg_to_rad, rad_to_deg

__all__ = [
    "RESUMABLE",
    "expected_topology",
    "measured_problems",
    "resume_of",
    "start_state_problems",
]

#: The statuses an execution can be resumed from.
RESUMABLE = ("failed", "aborted", "interrupted")


def resume_of(row: dict[str, Any], plan: dict[str, Any]) -> ResumePoint:
    """Where the execution ``row`` (of ``plan``) goes on.

    Raises:
        ApiProblem: it is still running, it succeeded, or its journal does not fit.
    """
    execution_id = row["id"]
    if row["status"] not in RESUMABLE:
        raise ApiProblem(
            "execution_not_resumable",
            f"execution {execution_id} is {row['status']}: only a failed, aborted or "
            "interrupted execution can be resumed",
        )
    try:
        return resume_point(parse_plan(plan), row["journal"], source=execution_id)
    except ModurError as exc:
        raise ApiProblem("execution_not_resumable", str(exc)) from exc


def _confirmed_changes(plan: dict[str, Any], point: ResumePoint) -> list[dict[str, Any]]:
    """The plan's connection changes up to ``point``, as journal entries."""
    out = []
    for i, step in enumerate(plan["steps"][: point.step + 1]):
        current = i == point.step
        for name, event, done in (
            ("connect", "connected", point.locked),
            ("release", "released", point.released),
        ):
            change = step.get(name)
            if change is not None and (not current or done):
                out.append({"event": event, **change})
    return out


def expected_topology(plan: dict[str, Any], point: ResumePoint) -> dict[str, Any]:
    """The plan's start with every connection change confirmed up to ``point``."""
    out: dict[str, Any] = core.apply_changes(plan["start"], _confirmed_changes(plan, point))
    return out


def measured_problems(
    plan: dict[str, Any],
    point: ResumePoint,
    readings: dict[str, ModuleReading],
    tolerance_deg: float,
) -> list[ProblemItem]:
    """Every SLG farther than ``tolerance_deg`` from the plan at ``point``."""
    want = expected_state(parse_plan(plan), point)
    where = f"step {point.step}" + ("" if point.motion_done else "'s path")
    out: list[ProblemItem] = []
    for module_id, path in sorted(want.paths_rad.items()):
        reading = readings.get(module_id)
        angles = None if reading is None else reading.slg_deg
        if angles is None or any(a is None for a in angles):
            why = "no reading" if reading is None else reading.detail
            out.append(item(["modules", module_id], f"module {module_id}: not measured ({why})"))
            continue
        measured = deg_to_rad(np.array(angles, dtype=float))
        diff = np.asarray(rad_to_deg(path_distance_rad(measured, path)))
        for k in np.flatnonzero(diff > tolerance_deg):
            out.append(
                item(
                    ["modules", module_id, "slg_deg", int(k)],
                    f"module {module_id} SLG_{SLG_NAMES[k]}: measured {angles[k]:.1f} deg, "
                    f"{diff[k]:.1f} deg from the plan at {where} (tolerance {tolerance_deg:g} deg)",
                )
            )
    return out


def start_state_problems(
    expected: dict[str, list[float]],
    readings: dict[str, ModuleReading],
    tolerance_deg: float,
) -> list[ProblemItem]:
    """Every SLG whose measured angle is not within ``tolerance_deg`` of ``expected``."""
    out: list[ProblemItem] = []
    for module_id, want in sorted(expected.items()):
        reading = readings.get(module_id)
        if reading is None or reading.slg_deg is None:
            why = reading.detail if reading is not None else "no reading"
            out.append(item(["modules", module_id], f"module {module_id}: not measured ({why})"))
            continue
        for k, (w, got) in enumerate(zip(want, reading.slg_deg, strict=True)):
            where: list[str | int] = ["modules", module_id, "slg_deg", k]
            if got is None:
                out.append(item(where, f"module {module_id} SLG_{SLG_NAMES[k]}: sensor failed"))
            elif abs(got - w) > tolerance_deg:
                out.append(
                    item(
                        where,
                        f"module {module_id} SLG_{SLG_NAMES[k]}: measured {got:.1f} deg, "
                        f"plan starts at {w:.1f} deg (tolerance {tolerance_deg:g} deg)",
                    )
                )
    return out
