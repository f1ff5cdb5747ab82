"""``/motions``: move one connector of a docked chain to a target pose, as a planning job.

A motion is planned by the planning workers like a plan (:mod:`api.service.jobs`)
and stored as one: ``POST /motions`` answers 202 with ``Location: /motions/{id}``,
and ``GET /motions/{id}`` is the same resource as ``GET /plans/{id}`` (status, the
plan document of rotation steps once succeeded, the problem once failed), so its
replay, preview and execution are the plan's (``/plans/{id}/replay``, ``POST
/executions``). An unreachable target fails the job with a ``target_unreachable``
problem: how near the best state came and which limit bound it.
"""

from __future__ import annotations

from typing import Annotated, Any

from fastapi import APIRouter, Response, status
from pydantic import BaseModel, ConfigDict, Field, Strict, field_validator

from api.motions import parse_end, targets_from_data
from api.service.context import ServiceDep
from api.service.problems import ApiProblem, ProblemItem, item, summary
from api.service.routes.plans import _resolve, get_plan, time_limit
from api.service.schemas import ConfigurationRef, PlanPublic, known_ompl_planner
from topology.errors import InputError

__all__ = ["MotionRequest", "MotionTarget", "router"]

router = APIRouter(tags=["motions"])

Vector = Annotated[list[float], Field(min_length=3, max_length=3)]


class MotionTarget(BaseModel):
    """Where the connector's face should be (mm, world frame; tolerances mm and deg)."""

    model_config = ConfigDict(extra="forbid")
    position_mm: Vector = Field(description="the face centre")
    axis: Vector | None = Field(None, description="the face's outward axis z (null: any)")
    x_axis: Vector | None = Field(None, description="the face's x axis (null: any turn)")
    position_tol_mm: float | None = Field(None, gt=0, description="null: 1 mm")
    axis_tol_deg: float | None = Field(None, gt=0, description="null: 1 deg")
    x_tol_deg: float | None = Field(None, gt=0, description="null: 1 deg")


class MotionRequest(BaseModel):
    """``POST /motions``: a start, a free connector, and a target or a trajectory."""

    model_config = ConfigDict(extra="forbid")
    start: ConfigurationRef = Field(description="a configuration document or its id")
    connector: str = Field(min_length=3, max_length=70, description="MODULE.CONNECTOR, e.g. m4.C")
    target: MotionTarget | None = Field(None, description="one target (or give targets)")
    targets: list[MotionTarget] | None = Field(
        None, min_length=1, max_length=1000, description="a trajectory: targets in order"
    )
    seed: Annotated[int, Strict()] = Field(0, ge=0, le=2**32 - 1)
    time_limit_s: Annotated[float, Strict()] | None = Field(
        None, gt=0, description="planning time limit (null: the service's --time-limit)"
    )
    max_modules: Annotated[int, Strict()] | None = Field(
        None, ge=1, le=1000, description="modules nearest the connector that move (null: all)"
    )
    ompl_planner: str = Field("RRTConnect", min_length=1, max_length=64)

    _known_planner = field_validator("ompl_planner")(known_ompl_planner)


def _targets(request: MotionRequest, errors: list[ProblemItem]) -> list[dict[str, Any]]:
    if (request.target is None) == (request.targets is None):
        errors.append(item(["target"], "give either target or targets (a trajectory)"))
        return []
    given = [request.target] if request.target is not None else list(request.targets or [])
    where = "target" if request.target is not None else "targets"
    data = [t.model_dump(exclude_none=True) for t in given]
    for i, t in enumerate(data):
        try:
            targets_from_data(t, where=where)
        except InputError as exc:
            loc: list[str | int] = [where] if where == "target" else [where, i]
            errors.append(item(loc, str(exc)))
    return data


def _end_problems(connector: str, start: dict[str, Any]) -> list[ProblemItem]:
    try:
        module, name = parse_end(connector)
    except InputError as exc:
        return [item(["connector"], str(exc))]
    if module not in {m["id"] for m in start.get("modules", [])}:
        return [item(["connector"], f"the start has no module {module!r}")]
    for conn in start.get("connections", []):
        for end in (conn["a"], conn["b"]):
            if end.get("module") == module and end.get("connector") == name:
                return [item(["connector"], f"{connector} is connected: only a free one reaches")]
    return []


@router.post("/motions", status_code=status.HTTP_202_ACCEPTED, response_model=PlanPublic)
async def create_motion(request: MotionRequest, service: ServiceDep) -> Response:
    """Queue a motion of ``connector`` to ``target`` (or along ``targets``) from
    ``start``; answers at once (Location). Accepting checks the request; the inverse
    kinematics and the path are the planning workers'."""
    errors: list[ProblemItem] = []
    start = await _resolve(service, request.start, "start", errors)
    targets = _targets(request, errors)
    if start is not None:
        errors += _end_problems(request.connector, start)
    limit = time_limit(service, request.time_limit_s, errors)
    if errors or start is None:
        raise ApiProblem(
            "validation_error", summary(errors, "the motion cannot be planned"), errors=errors
        )
    options = {
        "seed": request.seed,
        "time_limit_s": limit,
        "max_modules": request.max_modules,
        "ompl_planner": request.ompl_planner,
        "match": "exact",
        "goal_joint_states": ["*"],
        "motion": {"kind": "reach", "connector": request.connector, "targets": targets},
    }
    # a motion has no goal of its own: the plan's goal is where the motion ends
    stored = {"start": start, "goal": start, "options": options}
    plan_id = await service.plan_writer.create(stored)
    service.jobs.wake()
    view = service.store.plan_view_json(plan_id)
    assert view is not None
    headers = {"Location": f"/motions/{plan_id}"}
    return Response(view[1], status_code=202, media_type="application/json", headers=headers)


@router.get("/motions/{motion_id}", response_model=PlanPublic)
async def get_motion(motion_id: str, service: ServiceDep) -> Response:
    """A motion job: the plan resource of the same id (``GET /plans/{id}``)."""
    return await get_plan(motion_id, service)
