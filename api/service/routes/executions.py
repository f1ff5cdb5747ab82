"""``/executions`` and ``/estop``: running plans on the robot, and stopping it."""

from __future__ import annotations

from typing import Annotated, Any

from fastapi import APIRouter, Header, Response, status
from fastapi.responses import JSONResponse, StreamingResponse

from api.service.context import EMPTY_BODY, Authorized, NoBody, Service, ServiceDep
from api.service.events import final_status, sse_stream
from api.service.problems import ApiProblem, not_found
from api.service.routes.plans import _SSE_HEADERS, SSE_RESPONSE, AfterQuery, _event_id
from api.service.schemas import (
    ClearFaultsRequest,
    ExecutionPublic,
    ExecutionRequest,
    FaultsClearedPublic,
    StopPublic,
)
from api.service.store import EXECUTION_TERMINAL
from api.service.store_views import execution_links

__all__ = ["router"]

router = APIRouter(tags=["executions"])
_AUTH: dict[int | str, dict[str, Any]] = {401: {"description": "bearer token missing or wrong"}}
_CONFLICT: dict[int | str, dict[str, Any]] = {
    409: {"description": "the plan, the execution or the robot does not allow this"}
}
_UNAVAILABLE: dict[int | str, dict[str, Any]] = {
    503: {"description": "the robot's devices cannot be reached"}
}


def _row(service: Service, execution_id: str) -> dict[str, Any]:
    row = service.store.get_execution(execution_id)
    if row is None:
        raise not_found("execution", execution_id)
    return row


def _public(row: dict[str, Any]) -> ExecutionPublic:
    keys = ExecutionPublic.model_fields
    fields = {k: v for k, v in row.items() if k in keys}
    return ExecutionPublic(**{**fields, "links": execution_links(row["id"])})


@router.post(
    "/executions",
    status_code=status.HTTP_202_ACCEPTED,
    response_model=ExecutionPublic,
    dependencies=[Authorized],
    responses={**_AUTH, **_CONFLICT, **_UNAVAILABLE},
)
def create_execution(
    request: ExecutionRequest, service: ServiceDep, response: Response
) -> ExecutionPublic:
    """Execute a succeeded plan, after checking the robot is in its start state; or,
    with ``resume``, the rest of an execution's plan from the last state its journal
    confirmed, after checking the robot is there."""
    execution_id = service.executions.start(request.plan_id, request.resume)
    response.headers["Location"] = f"/executions/{execution_id}"
    return _public(_row(service, execution_id))


@router.get("/executions/{execution_id}", response_model=ExecutionPublic)
async def get_execution(execution_id: str, service: ServiceDep) -> Response:
    """An execution: status, steps done and the journal of confirmed steps."""
    # answered on the event loop from the stored JSON text; a finished execution's
    # body never changes, so it is kept
    body = service.finished_executions.get(execution_id)
    if body is None:
        view = service.store.execution_json(execution_id)
        if view is None:
            raise not_found("execution", execution_id)
        status_now, body = view
        if status_now in EXECUTION_TERMINAL:
            service.finished_executions.put(execution_id, body)
    return Response(body, media_type="application/json")


@router.post(
    "/executions/{execution_id}/abort",
    response_model=ExecutionPublic,
    dependencies=[Authorized, NoBody],
    openapi_extra=EMPTY_BODY,
    responses={
        **_AUTH,
        **_CONFLICT,
        202: {"model": ExecutionPublic, "description": "abort requested"},
    },
)
def abort_execution(execution_id: str, service: ServiceDep) -> JSONResponse:
    """Stop an execution (202 while its motors stop; 200 once it has ended)."""
    row = _row(service, execution_id)
    if row["status"] in ("succeeded", "failed", "interrupted"):
        raise ApiProblem("execution_finished", f"execution {execution_id} has {row['status']}")
    service.executions.abort(execution_id)
    row = _row(service, execution_id)
    code = 200 if row["status"] in EXECUTION_TERMINAL else 202
    return JSONResponse(_public(row).model_dump(), status_code=code)


@router.get(
    "/executions/{execution_id}/events", responses=SSE_RESPONSE, response_class=StreamingResponse
)
def execution_events(
    execution_id: str,
    service: ServiceDep,
    last_event_id: Annotated[str | None, Header()] = None,
    after: AfterQuery = None,
) -> StreamingResponse:
    """The execution's events as SSE (``status``, ``step``); ends after a final status."""
    _row(service, execution_id)
    stream = sse_stream(
        service.store,
        service.hub,
        f"execution:{execution_id}",
        after_id=after if after is not None else _event_id(last_event_id),
        is_final=final_status(EXECUTION_TERMINAL),
    )
    return StreamingResponse(stream, media_type="text/event-stream", headers=_SSE_HEADERS)


@router.post(
    "/estop",
    response_model=StopPublic,
    dependencies=[Authorized, NoBody],
    responses=_AUTH,
    openapi_extra=EMPTY_BODY,
)
def emergency_stop(service: ServiceDep) -> StopPublic:
    """Every relay of every module off, and every running execution aborted."""
    stopped, failed, aborted = service.executions.estop()
    return StopPublic(stopped=stopped, failed=failed, aborted_executions=aborted)


@router.post(
    "/robot/clear-faults",
    response_model=FaultsClearedPublic,
    dependencies=[Authorized],
    responses={**_AUTH, **_CONFLICT, **_UNAVAILABLE},
)
def clear_faults(request: ClearFaultsRequest, service: ServiceDep) -> FaultsClearedPublic:
    """Clear the modules' latched faults (emergency stop, dead-man, stall, sensor): the
    only thing that does. Only once the cause is removed; journalled in ``GET /robot``."""
    return FaultsClearedPublic(**service.executions.clear_faults(request.modules))
