"""Every error the service returns is ``application/problem+json`` (RFC 9457).

A problem has ``type``, ``title``, ``status`` and ``detail``, plus a stable ``code``
(the project's error codes, ``topology.errors``, or one of :data:`SERVICE_CODES`) and,
where the error points into the request, ``errors``: one item per problem with its
place as a JSON pointer (``pointer``, RFC 9457's own example) and a JSONPath
(``path``). Domain errors become problems here and nowhere else.
"""

from __future__ import annotations

import json
import logging
from collections.abc import Iterable, Sequence
from typing import Any

from fastapi import FastAPI, Request
from fastapi.exceptions import RequestValidationError
from fastapi.responses import JSONResponse
from pydantic import BaseModel, ConfigDict, Field
from starlette.exceptions import HTTPException as StarletteHTTPException

from topology import errors as errs
from topology.problems import Problem as CoreProblem
from topology.problems import json_path, json_pointer

__all__ = [
    "MAX_ECHO_CHARS",
    "PROBLEM_TYPE_BASE",
    "SERVICE_CODES",
    "ApiProblem",
    "Problem",
    "ProblemItem",
    "clip",
    "install_problem_handlers",
    "item",
    "not_found",
    "problem_bytes",
    "problem_from_error",
    "problem_response",
    "summary",
]

PROBLEM_TYPE_BASE = "https://modur.dev/problems/"
MEDIA_TYPE = "application/problem+json"
#: Longest text an error body carries in one field: a value from the request is cut here.
MAX_ECHO_CHARS = 300
_log = logging.getLogger("modur.service")

# Service-level codes, beside the project's error codes (docs/api.md lists them all).
SERVICE_CODES: dict[str, tuple[int, str]] = {
    "malformed_request": (400, "Malformed request"),
    "host_not_allowed": (400, "The Host header names another service"),
    "forbidden_origin": (403, "A request from another site may not change anything"),
    "unauthorized": (401, "Missing or wrong bearer token"),
    "not_found": (404, "Not found"),
    "method_not_allowed": (405, "Method not allowed"),
    "not_acceptable": (406, "Not acceptable"),
    "plan_not_ready": (409, "The plan has no result yet"),
    "plan_finished": (409, "The plan has already finished"),
    "plan_not_succeeded": (409, "The plan did not succeed"),
    "execution_finished": (409, "The execution has already finished"),
    "module_busy": (409, "A module of the plan is in another execution"),
    "start_state_mismatch": (409, "The robot is not in the plan's start state"),
    "faults_latched": (409, "A module has latched faults: clear them explicitly first"),
    "execution_not_resumable": (409, "The execution cannot be resumed"),
    "plan_mismatch": (409, "The plan is not the resumed execution's"),
    "robot_unavailable": (503, "The robot's devices cannot be reached"),
    "unknown_module": (409, "The plan names modules the robot does not have"),
    "idempotency_key_in_progress": (409, "A request with this Idempotency-Key is running"),
    "idempotency_key_reused": (422, "Idempotency-Key reused with another request"),
    "payload_too_large": (413, "Request body too large"),
    "unsupported_media_type": (415, "Request body must be application/json"),
    "validation_error": (422, "The request does not match its schema"),
    "shutting_down": (503, "The service is shutting down"),
    "internal_error": (500, "Internal error"),
}

# HTTP status of each project error class (the most specific class listed wins).
_STATUS_OF: tuple[tuple[type[errs.ModurError], int], ...] = (
    (errs.InputError, 422),
    (errs.ConfigurationError, 422),
    (errs.InvalidProblem, 422),
    (errs.PlanningError, 422),
    (errs.ReplayError, 422),
    (errs.KinematicsError, 422),
    (errs.ExecutionError, 409),
    (errs.BridgeError, 503),
)


class ProblemItem(BaseModel):
    """One problem inside a request: what is wrong and where."""

    pointer: str = Field(description="JSON pointer (RFC 6901) into the request, '#/...'")
    path: str = Field(description="the same place as a JSONPath, '$...'")
    detail: str
    code: str | None = None


class Problem(BaseModel):
    """An RFC 9457 problem details object with MODUR's stable ``code`` (and, as RFC 9457
    allows, members of its own, such as an interrupted execution's
    ``last_confirmed_step``)."""

    model_config = ConfigDict(extra="allow")

    type: str
    title: str
    status: int
    detail: str
    code: str
    instance: str | None = None
    errors: list[ProblemItem] | None = None


def clip(text: str, limit: int = MAX_ECHO_CHARS) -> str:
    """``text`` as an error body may carry it: at most ``limit`` characters (a longer
    one is cut and says how long it was), and encodable (a lone surrogate becomes ?)."""
    if len(text) > limit:
        text = f"{text[:limit]}... ({len(text)} characters)"
    return text.encode("utf-8", "replace").decode("utf-8")


def item(location: Sequence[str | int], detail: str, code: str | None = None) -> ProblemItem:
    """A problem item at ``location`` (keys and indices from the request body's root):
    its pointer as a URI fragment (``#`` and the RFC 6901 pointer), and its JSONPath."""
    return ProblemItem(
        pointer=clip("#" + json_pointer(location)),
        path=clip(json_path(location)),
        detail=clip(detail),
        code=code,
    )


class ApiProblem(Exception):
    """Raised by routes: becomes the problem response with ``code`` (a SERVICE_CODES key)."""

    def __init__(
        self,
        code: str,
        detail: str,
        *,
        errors: Iterable[ProblemItem] | None = None,
        headers: dict[str, str] | None = None,
        status: int | None = None,
    ) -> None:
        super().__init__(detail)
        default_status, self.title = SERVICE_CODES[code]
        self.status = status or default_status
        self.code = code
        self.detail = detail
        self.errors = list(errors) if errors is not None else None
        self.headers = headers or {}


def not_found(what: str, ident: str) -> ApiProblem:
    """``404 not_found`` for ``what`` (``"plan"``) ``ident``; an id no resource could
    have (over 64 characters) is not repeated: ``instance`` already carries it."""
    shown = ident if len(ident) <= 64 else f"with that id ({len(ident)} characters)"
    return ApiProblem("not_found", f"no {what} {shown}", status=404)


def problem_response(
    status: int,
    code: str,
    title: str,
    detail: str,
    *,
    errors: list[ProblemItem] | None = None,
    instance: str | None = None,
    headers: dict[str, str] | None = None,
) -> JSONResponse:
    """The problem+json response itself."""
    body = Problem(
        type=PROBLEM_TYPE_BASE + code,
        title=title,
        status=status,
        detail=clip(detail, 2 * MAX_ECHO_CHARS),
        code=code,
        instance=None if instance is None else clip(instance),
        errors=errors,
    ).model_dump(exclude_none=True)
    return JSONResponse(body, status_code=status, media_type=MEDIA_TYPE, headers=headers)


def problem_bytes(status: int, code: str, detail: str) -> bytes:
    """A service problem as JSON bytes, for the layers below the routes."""
    body = {
        "type": PROBLEM_TYPE_BASE + code,
        "title": SERVICE_CODES[code][1],
        "status": status,
        "detail": clip(detail, 2 * MAX_ECHO_CHARS),
        "code": code,
    }
    return json.dumps(body, separators=(",", ":")).encode()


def summary(items: Sequence[ProblemItem], what: str) -> str:
    """A problem's ``detail`` over ``items``: where they are, not what they say again
    (each item's own ``detail`` says that)."""
    places = ", ".join(i.path for i in items[:5]) + (", ..." if len(items) > 5 else "")
    count = f"{len(items)} problem" + ("s" if len(items) != 1 else "")
    return f"{what}: {count} at {places}" if items else what


def status_of(error: errs.ModurError) -> int:
    """The HTTP status a project error maps to (4xx for anything a user caused)."""
    for cls, status in _STATUS_OF:
        if isinstance(error, cls):
            return status
    return 500


def problem_from_error(error: errs.ModurError, *, root: Sequence[str | int] = ()) -> dict[str, Any]:
    """A project error as a problem body (also used for a plan's ``error`` field).

    The error's problem records (``records``: place, code, message) become ``errors``
    items located under ``root``; an error without records has its problem lines as
    items at ``root``.
    """
    records: list[CoreProblem] = list(getattr(error, "records", []) or [])
    lines = [] if records else list(getattr(error, "problems", []) or [])
    items = [problem_item(r, root) for r in records] + [item(list(root), str(p)) for p in lines]
    body = Problem(
        type=PROBLEM_TYPE_BASE + error.code,
        title=type(error).__name__,
        status=status_of(error),
        detail=clip(str(error), 2 * MAX_ECHO_CHARS),
        code=error.code,
        errors=items or None,
    )
    return body.model_dump(exclude_none=True)


def problem_item(problem: CoreProblem, root: Sequence[str | int] = ()) -> ProblemItem:
    """A problem record of the core as an item, its place under ``root``."""
    return item([*root, *problem.location], problem.message, problem.code)


def _validation_items(exc: RequestValidationError) -> list[ProblemItem]:
    out = []
    for err in exc.errors():
        loc = list(err.get("loc", ()))
        if loc and loc[0] == "body":
            loc = loc[1:]
        out.append(item([p for p in loc if isinstance(p, str | int)], str(err.get("msg"))))
    return out


def install_problem_handlers(app: FastAPI) -> None:
    """Make every error response of ``app`` a problem+json document."""

    @app.exception_handler(ApiProblem)
    async def _api_problem(request: Request, exc: ApiProblem) -> JSONResponse:
        return problem_response(
            exc.status,
            exc.code,
            exc.title,
            exc.detail,
            errors=exc.errors,
            instance=request.url.path,
            headers=exc.headers,
        )

    @app.exception_handler(errs.ModurError)
    async def _modur_error(request: Request, exc: errs.ModurError) -> JSONResponse:
        body = problem_from_error(exc)
        body["instance"] = request.url.path
        return JSONResponse(body, status_code=body["status"], media_type=MEDIA_TYPE)

    @app.exception_handler(RequestValidationError)
    async def _invalid(request: Request, exc: RequestValidationError) -> JSONResponse:
        items = _validation_items(exc)
        if any(e.get("type") == "json_invalid" for e in exc.errors()):
            return problem_response(
                400,
                "malformed_request",
                SERVICE_CODES["malformed_request"][1],
                "the request body is not valid JSON",
                errors=items,
                instance=request.url.path,
            )
        return problem_response(
            422,
            "validation_error",
            SERVICE_CODES["validation_error"][1],
            summary(items, "the request does not match its schema"),
            errors=items,
            instance=request.url.path,
        )

    @app.exception_handler(StarletteHTTPException)
    async def _http(request: Request, exc: StarletteHTTPException) -> JSONResponse:
        code = {401: "unauthorized", 404: "not_found", 405: "method_not_allowed"}.get(
            exc.status_code, "malformed_request" if exc.status_code < 500 else "internal_error"
        )
        detail = exc.detail if isinstance(exc.detail, str) else SERVICE_CODES[code][1]
        if exc.status_code == 404 and detail == "Not Found":
            detail = f"no route {request.method} {request.url.path}"
        if exc.status_code == 405:
            detail = f"{request.method} is not allowed on {request.url.path}"
        return problem_response(
            exc.status_code,
            code,
            SERVICE_CODES[code][1],
            detail,
            instance=request.url.path,
            headers=getattr(exc, "headers", None),
        )

    @app.exception_handler(Exception)
    async def _unexpected(request: Request, exc: Exception) -> JSONResponse:
        _log.exception("unhandled error on %s %s", request.method, request.url.path)
        return problem_response(
            500,
            "internal_error",
            SERVICE_CODES["internal_error"][1],
            f"unexpected {type(exc).__name__}; the service log has the details",
            instance=request.url.path,
        )
