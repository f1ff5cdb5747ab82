"""``/plans``: planning jobs, their events, replay reports and previews."""

from __future__ import annotations

import json
from typing import Annotated, Any

from fastapi import APIRouter, Header, Query, Response, status
from fastapi.responses import HTMLResponse, JSONResponse, StreamingResponse

from api.service.context import Service, ServiceDep
from api.service.events import final_status, sse_stream
from api.service.problems import ApiProblem, ProblemItem, item
from api.service.schemas import CancelPublic, PlanPublic, PlanRequest
from api.service.store import PLAN_TERMINAL

__all__ = ["router"]

router = APIRouter(tags=["plans"])
CONFLICT: dict[int | str, dict[str, Any]] = {
    409: {"description": "the plan's state does not allow this (see the problem's code)"}
}
SSE_RESPONSE: dict[int | str, dict[str, Any]] = {
    200: {"content": {"text/event-stream": {}}, "description": "Server-Sent Events"}
}


_TOPOLOGY_ONLY = "missing_joint_state"


def _resolve(
    service: Service, ref: dict[str, Any] | str, where: str, errors: list[ProblemItem]
) -> dict[str, Any] | None:
    if isinstance(ref, str):
        row = service.store.get_configuration(ref)
        if row is None:
            errors.append(item([where], f"no stored configuration with id {ref!r}"))
            return None
        configuration: dict[str, Any] = row["configuration"]
        return configuration
    check = service.domain.check_configuration(ref)
    if where == "goal" and check.errors and {e.code for e in check.errors} == {_TOPOLOGY_ONLY}:
        return check.configuration  # a topology-only goal: matched by its topology
    for e in check.errors:
        errors.append(
            item([where], e.detail, e.code).model_copy(
                update={"pointer": f"#/{where}" + e.pointer[1:], "path": f"$.{where}" + e.path[1:]}
            )
        )
    return check.configuration if check.valid else None


def _public(row: dict[str, Any]) -> PlanPublic:
    return PlanPublic(
        id=row["id"],
        status=row["status"],
        plan=row["plan"],
        error=row["error"],
        stats=row["stats"] or {},
        attempts=row["attempts"],
        cancel_requested=row["cancel_requested"],
        created_at=row["created_at"],
        updated_at=row["updated_at"],
    )


def _plan_row(service: Service, plan_id: str) -> dict[str, Any]:
    row = service.store.get_plan(plan_id)
    if row is None:
        raise ApiProblem("not_found", f"no plan {plan_id}", status=404)
    return row


@router.post("/plans", status_code=status.HTTP_202_ACCEPTED, response_model=PlanPublic)
def create_plan(request: PlanRequest, service: ServiceDep, response: Response) -> PlanPublic:
    """Queue a planning job from ``start`` to ``goal``; answers at once (Location)."""
    errors: list[ProblemItem] = []
    start = _resolve(service, request.start, "start", errors)
    goal = _resolve(service, request.goal, "goal", errors)
    limit = request.time_limit_s or service.settings.default_time_limit_s
    if limit > service.settings.max_time_limit_s:
        errors.append(
            item(
                ["time_limit_s"],
                f"{limit:g} s is over the service's limit of "
                f"{service.settings.max_time_limit_s:g} s",
            )
        )
    if errors or start is None or goal is None:
        raise ApiProblem(
            "validation_error",
            "; ".join(f"{e.path}: {e.detail}" for e in errors[:5]),
            errors=errors,
        )
    options = request.model_dump(exclude={"start", "goal"})
    options["time_limit_s"] = limit
    plan_id = service.store.create_plan({"start": start, "goal": goal, "options": options})
    service.jobs.wake()
    response.headers["Location"] = f"/plans/{plan_id}"
    return _public(_plan_row(service, plan_id))


@router.get("/plans/{plan_id}", response_model=PlanPublic)
async def get_plan(plan_id: str, service: ServiceDep) -> Response:
    """A planning job: status, plan once succeeded, error once failed, statistics."""
    # The hot route: answered on the event loop from the stored JSON text (a terminal
    # plan never changes, so its body is cached); the shape is PlanPublic's.
    body = service.finished_plans.get(plan_id)
    if body is None:
        view = service.store.plan_view_json(plan_id)
        if view is None:
            raise ApiProblem("not_found", f"no plan {plan_id}", status=404)
        status_now, body = view
        if status_now in PLAN_TERMINAL:
            service.finished_plans.put(plan_id, body)
    return Response(body, media_type="application/json")


@router.post(
    "/plans/{plan_id}/cancel",
    response_model=CancelPublic,
    responses={
        202: {"model": CancelPublic, "description": "cancel requested, still stopping"},
        **CONFLICT,
    },
)
def cancel_plan(plan_id: str, service: ServiceDep) -> JSONResponse:
    """Cancel a queued or running job (202 while the planner stops; 200 once stopped)."""
    row = _plan_row(service, plan_id)
    if row["status"] in ("succeeded", "failed"):
        raise ApiProblem("plan_finished", f"plan {plan_id} has already {row['status']}")
    now = service.jobs.cancel(plan_id) if row["status"] != "cancelled" else "cancelled"
    body = CancelPublic(id=plan_id, status=now or row["status"], cancel_requested=True)
    code = 200 if body.status == "cancelled" else 202
    return JSONResponse(body.model_dump(), status_code=code)


@router.get("/plans/{plan_id}/events", responses=SSE_RESPONSE, response_class=StreamingResponse)
def plan_events(
    plan_id: str,
    service: ServiceDep,
    last_event_id: Annotated[str | None, Header()] = None,
    after: Annotated[int | None, Query(ge=0, description="resume after this event id")] = None,
) -> StreamingResponse:
    """The job's events as SSE (``status``, ``progress``); ends after a final status."""
    _plan_row(service, plan_id)
    start = after if after is not None else _event_id(last_event_id)
    stream = sse_stream(
        service.store,
        service.hub,
        f"plan:{plan_id}",
        after_id=start,
        is_final=final_status(PLAN_TERMINAL),
    )
    return StreamingResponse(stream, media_type="text/event-stream", headers=_SSE_HEADERS)


def _event_id(value: str | None) -> int:
    if value is None:
        return 0
    try:
        return max(0, int(value))
    except ValueError as exc:
        raise ApiProblem("malformed_request", f"Last-Event-ID {value!r} is not a number") from exc


_SSE_HEADERS = {"Cache-Control": "no-cache", "X-Accel-Buffering": "no"}


def _succeeded(service: Service, plan_id: str) -> tuple[dict[str, Any], dict[str, Any]]:
    """The plan document of a succeeded plan, and its request's options."""
    row = service.store.get_plan(plan_id, with_request=True)
    if row is None:
        raise ApiProblem("not_found", f"no plan {plan_id}", status=404)
    if row["status"] in ("queued", "running"):
        raise ApiProblem("plan_not_ready", f"plan {plan_id} is still {row['status']}")
    if row["status"] != "succeeded":
        raise ApiProblem("plan_not_succeeded", f"plan {plan_id} {row['status']}: no plan")
    return row["plan"], row["request"].get("options", {})


@router.get("/plans/{plan_id}/replay", responses=CONFLICT)
def plan_replay(plan_id: str, service: ServiceDep) -> JSONResponse:
    """The simulator's replay report of a succeeded plan (``ok``, ``steps``)."""
    cached = service.store.artifact(plan_id, "replay")
    if cached is None:
        report = service.domain.replay(*_succeeded(service, plan_id))
        cached = json.dumps(report, allow_nan=False)
        service.store.cache_artifact(plan_id, "replay", cached)
    return JSONResponse(json.loads(cached))


@router.get(
    "/plans/{plan_id}/preview",
    response_class=HTMLResponse,
    responses={200: {"content": {"text/html": {}}, "description": "standalone HTML"}, **CONFLICT},
)
def plan_preview(plan_id: str, service: ServiceDep) -> HTMLResponse:
    """A standalone HTML animation of a succeeded plan (works offline)."""
    cached = service.store.artifact(plan_id, "preview")
    if cached is None:
        cached = service.domain.preview(*_succeeded(service, plan_id))
        service.store.cache_artifact(plan_id, "preview", cached)
    return HTMLResponse(cached)
