"""From primitive drafts to the plan document (topology.plan): absolute times, degrees.

Step ``k`` starts when step ``k - 1`` ends, plus ``connect_s + release_s`` of the
motion model after a transition (the connection is made after its last waypoint and
the old one released after that). Waypoints list the SLG angles of the step's moving
modules in degrees, physical order AB..CD.
"""

from __future__ import annotations

from collections.abc import Sequence
from typing import Any

from kinematics.motion import DEFAULT_MOTION, MotionModel
from planner.context import StepDraft
from topology.configuration import Configuration
from topology.convert import configuration_to_document
from topology.parts import Connection
from topology.plan import (
    ConnectionChange,
    ConnectorRef,
    GoalMatch,
    PlanDocument,
    PlanStep,
    Waypoint,
)
from topology.units import rad_to_deg

__all__ = ["build_document", "configuration_data"]

_DECIMALS = 9


def configuration_data(configuration: Configuration) -> dict[str, Any]:
    """The configuration as the JSON data of its file format."""
    data: dict[str, Any] = configuration_to_document(configuration).model_dump(mode="json")
    return data


def _change(conn: Connection) -> ConnectionChange:
    return ConnectionChange(
        modules=[conn.a.node, conn.b.node],
        connectors=[str(conn.a.connector), str(conn.b.connector)],
        deflection_deg=90 * conn.deflection_quarters,
    )


def _step(draft: StepDraft, t0_s: float) -> PlanStep:
    waypoints = [
        Waypoint(
            t_s=round(t0_s + float(t), _DECIMALS),
            slg_deg={
                module: [round(float(x), _DECIMALS) for x in rad_to_deg(draft.slg_rad[k, i])]
                for i, module in enumerate(draft.module_ids)
            },
        )
        for k, t in enumerate(draft.times_s)
    ]
    return PlanStep(
        kind=draft.kind,
        modules=list(draft.module_ids),
        connectors=[ConnectorRef(module=m, connector=c) for m, c in draft.connectors],
        control="global",
        waypoints=waypoints,
        connect=_change(draft.connect) if draft.connect is not None else None,
        release=_change(draft.release) if draft.release is not None else None,
        note=draft.note,
    )


def build_document(
    start: Configuration,
    goal: Configuration,
    drafts: Sequence[StepDraft],
    *,
    stats: dict[str, Any],
    seed: int,
    motion: MotionModel = DEFAULT_MOTION,
    goal_match: GoalMatch | None = None,
) -> PlanDocument:
    """The plan document of ``drafts`` from ``start`` to ``goal``."""
    steps: list[PlanStep] = []
    t = 0.0
    for draft in drafts:
        steps.append(_step(draft, t))
        t = steps[-1].waypoints[-1].t_s
        if draft.kind == "transition":
            t += motion.connect_s + motion.release_s
    return PlanDocument(
        start=configuration_data(start),
        goal=configuration_data(goal),
        steps=steps,
        stats=stats,
        seed=seed,
        goal_match=goal_match,
    )
