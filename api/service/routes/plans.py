"""``/plans``: planning jobs, their events, replay reports and previews."""

from __future__ import annotations

import asyncio
import json
from typing import Annotated, Any, Literal

from fastapi import APIRouter, Header, Query, Response, status
from fastapi.responses import HTMLResponse, JSONResponse, StreamingResponse

from api.service import core
from api.service.context import EMPTY_BODY, MAX_KEPT_ARTIFACT_BYTES, NoBody, Service, ServiceDep
from api.service.events import final_status, sse_stream
from api.service.problems import ApiProblem, ProblemItem, item, not_found, problem_item, summary
from api.service.schemas import CancelPublic, PlanPublic, PlanRequest, joint_states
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


async def _resolve(
    service: Service, ref: dict[str, Any] | str, where: str, errors: list[ProblemItem]
) -> dict[str, Any] | None:
    if isinstance(ref, str):
        row = service.store.get_configuration(ref)  # stored ones were checked when stored
        if row is None:
            errors.append(item([where], f"no stored configuration with id {ref!r}"))
            return None
        configuration: dict[str, Any] = row["configuration"]
        return configuration
    check = await service.check(ref)
    if where == "goal" and check.problems and {p.code for p in check.problems} == {_TOPOLOGY_ONLY}:
        return check.configuration  # a topology-only goal: matched by its topology
    errors += [problem_item(p, (where,)) for p in check.problems]
    return check.configuration if check.valid else None


def _plan_row(service: Service, plan_id: str) -> dict[str, Any]:
    row = service.store.get_plan(plan_id)
    if row is None:
        raise not_found("plan", plan_id)
    return row


@router.post("/plans", status_code=status.HTTP_202_ACCEPTED, response_model=PlanPublic)
async def create_plan(request: PlanRequest, service: ServiceDep) -> Response:
    """Queue a planning job from ``start`` to ``goal``; answers at once (Location).

    Accepting checks the request (a configuration already checked is not checked
    again) and stores it; the planning is the workers'."""
    errors: list[ProblemItem] = []
    start = await _resolve(service, request.start, "start", errors)
    goal = await _resolve(service, request.goal, "goal", errors)
    limit = time_limit(service, request.time_limit_s, errors)
    if goal is not None and isinstance(request.goal_joint_states, list):
        errors += _goal_joint_state_problems(request.goal_joint_states, goal)
    if errors or start is None or goal is None:
        raise ApiProblem(
            "validation_error",
            summary(errors, "the plan request cannot be planned"),
            errors=errors,
        )
    options = request.model_dump(exclude={"start", "goal"})
    wanted = joint_states(request.goal_joint_states)  # in the library's spelling
    options.update(time_limit_s=limit, goal_joint_states=list(wanted))
    stored = {"start": start, "goal": goal, "options": options}
    plan_id = await service.plan_writer.create(stored)  # committed with its neighbours
    service.jobs.wake()
    view = service.store.plan_view_json(plan_id)
    assert view is not None
    headers = {"Location": f"/plans/{plan_id}"}
    return Response(view[1], status_code=202, media_type="application/json", headers=headers)


def time_limit(service: Service, requested: float | None, errors: list[ProblemItem]) -> float:
    """The request's time limit (None: the service's default), a problem when over the
    service's limit."""
    limit = requested or service.settings.default_time_limit_s
    if limit > service.settings.max_time_limit_s:
        errors.append(
            item(
                ["time_limit_s"],
                f"{limit:g} s is over the service's limit of "
                f"{service.settings.max_time_limit_s:g} s",
            )
        )
    return limit


def _goal_joint_state_problems(wanted: list[str], goal: dict[str, Any]) -> list[ProblemItem]:
    """Every id of ``goal_joint_states`` that is not a goal module (``"*"``: all)."""
    have = {m["id"] for m in goal.get("modules", [])}
    return [
        item(["goal_joint_states", i], f"the goal has no module {module_id!r}")
        for i, module_id in enumerate(wanted)
        if module_id != "*" and module_id not in have
    ]


@router.get("/plans/{plan_id}", response_model=PlanPublic)
async def get_plan(plan_id: str, service: ServiceDep) -> Response:
    """A planning job: status, plan once succeeded, error once failed, statistics."""
    # The hot route: answered on the event loop from the stored JSON text (a terminal
    # plan never changes, so its body is cached); the shape is PlanPublic's.
    body = service.finished_plans.get(plan_id)
    if body is None:
        view = service.store.plan_view_json(plan_id)
        if view is None:
            raise not_found("plan", plan_id)
        status_now, body = view
        if status_now in PLAN_TERMINAL:
            service.finished_plans.put(plan_id, body)
    return Response(body, media_type="application/json")


@router.post(
    "/plans/{plan_id}/cancel",
    response_model=CancelPublic,
    dependencies=[NoBody],
    openapi_extra=EMPTY_BODY,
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
    after: AfterQuery = None,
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


#: The largest event id (SQLite's integer): a ``Last-Event-ID`` or ``after`` beyond it.
MAX_EVENT_ID = 2**63 - 1
AfterQuery = Annotated[
    int | None, Query(ge=0, le=MAX_EVENT_ID, description="resume after this event id")
]


def _event_id(value: str | None) -> int:
    if value is None:
        return 0
    text = value.strip()
    if not text.isascii() or not text.isdigit():
        shown = text if len(text) <= 40 else text[:40] + "..."
        raise ApiProblem("malformed_request", f"Last-Event-ID {shown!r} is not an event id")
    number = int(text) if len(text) <= 20 else MAX_EVENT_ID + 1
    if number > MAX_EVENT_ID:
        raise ApiProblem("malformed_request", f"Last-Event-ID is over {MAX_EVENT_ID}")
    return number


_SSE_HEADERS = {"Cache-Control": "no-cache", "X-Accel-Buffering": "no"}


def _succeeded(service: Service, plan_id: str) -> tuple[dict[str, Any], dict[str, Any]]:
    """The plan document of a succeeded plan, and its request's options."""
    row = service.store.get_plan(plan_id, with_request=True)
    if row is None:
        raise not_found("plan", plan_id)
    if row["status"] in ("queued", "running"):
        raise ApiProblem("plan_not_ready", f"plan {plan_id} is still {row['status']}")
    if row["status"] != "succeeded":
        raise ApiProblem("plan_not_succeeded", f"plan {plan_id} {row['status']}: no plan")
    return row["plan"], row["request"].get("options", {})


@router.get("/plans/{plan_id}/replay", responses=CONFLICT)
async def plan_replay(plan_id: str, service: ServiceDep) -> Response:
    """The simulator's replay report of a succeeded plan (``ok``, ``steps``)."""
    return Response(await _artifact(service, plan_id, "replay"), media_type="application/json")


async def _artifact(service: Service, plan_id: str, name: Literal["replay", "preview"]) -> bytes:
    """A succeeded plan's replay report or preview, encoded: made on the first request
    (off the event loop) and stored, then kept in memory (it never changes)."""
    key = f"{name} {plan_id}"
    encoded = service.artifacts.get(key)
    if encoded is None:
        text = service.store.artifact(plan_id, name)
        if text is None:
            make = _replay_text if name == "replay" else _preview_text
            text = await asyncio.to_thread(make, service, plan_id)
        encoded = text.encode()
        if len(encoded) <= MAX_KEPT_ARTIFACT_BYTES:
            service.artifacts.put(key, encoded)
    return encoded


def _replay_text(service: Service, plan_id: str) -> str:
    text = json.dumps(core.replay_report(*_succeeded(service, plan_id)), allow_nan=False)
    service.store.cache_artifact(plan_id, "replay", text)
    return text


def _preview_text(service: Service, plan_id: str) -> str:
    text = core.preview_html(*_succeeded(service, plan_id))
    service.store.cache_artifact(plan_id, "preview", text)
    return text


@router.get(
    "/plans/{plan_id}/preview",
    response_class=HTMLResponse,
    responses={200: {"content": {"text/html": {}}, "description": "standalone HTML"}, **CONFLICT},
)
async def plan_preview(plan_id: str, service: ServiceDep) -> HTMLResponse:
    """A standalone HTML animation of a succeeded plan (works offline)."""
    return HTMLResponse(await _artifact(service, plan_id, "preview"))
