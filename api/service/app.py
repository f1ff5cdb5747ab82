"""The FastAPI application: ``create_app(settings)`` builds it, its lifespan runs it.

Start-up opens the store, recovers what a previous process left (plans re-queued
or failed, executions marked interrupted, the robot read back), connects the robot
and starts the planning workers; shutdown stops them in the reverse order.
"""

from __future__ import annotations

import asyncio
import contextlib
import json
import logging
from collections.abc import AsyncIterator
from typing import Any

from fastapi import FastAPI, Request, Response
from fastapi.openapi.utils import get_openapi
from starlette.routing import Route
from starlette.types import ASGIApp, Message, Receive, Scope, Send

from api.service import core
from api.service.context import Service
from api.service.domain import PROJECT_PLANNER, Planner, RobotFactory
from api.service.events import EventHub
from api.service.executions import ExecutionManager
from api.service.group_commit import PlanWriter
from api.service.guard import RequestGuard
from api.service.idempotency import IdempotencyMiddleware
from api.service.jobs import PlanningJobs
from api.service.problems import Problem, ProblemItem, install_problem_handlers
from api.service.robot import RobotBackend
from api.service.routes import (
    configurations,
    executions,
    motions,
    operator,
    plans,
    realize,
    recordings,
    system,
)
from api.service.settings import ServiceSettings
from api.service.store import Store
from topology.errors import ModurError

__all__ = ["create_app"]

_log = logging.getLogger("modur.service")


def create_app(
    settings: ServiceSettings,
    *,
    planner: Planner = PROJECT_PLANNER,
    robot: RobotFactory | None = None,
) -> FastAPI:
    """The service for ``settings`` (checked here: beyond loopback needs a token).

    ``planner`` is what the planning workers run (the project's planner by default);
    ``robot`` builds the robot at start-up (by default the hardware bridge's: simulated
    modules unless hardware ports are named).

    Raises:
        InputError: unusable settings.
    """
    settings.check()

    @contextlib.asynccontextmanager
    async def lifespan(app: FastAPI) -> AsyncIterator[None]:
        try:
            service = _start(settings, planner, robot)
        except (ModurError, OSError) as exc:
            app.state.startup_error = exc  # reported in one line, not as a traceback
            raise
        app.state.service = service
        try:
            yield
        finally:
            app.state.service = None
            _stop(service)

    app = FastAPI(
        title="MODUR planner service",
        version="1",
        summary="Plan, simulate and execute MODUR reconfigurations.",
        lifespan=lifespan,
        separate_input_output_schemas=False,  # one schema per model, as the files have
    )
    app.state.service = None
    app.state.startup_error = None
    install_problem_handlers(app)
    # Routers are tried in this order, each route a few microseconds: /health and
    # /robot, polled the most, come first.
    for module in (
        system,
        configurations,
        realize,
        plans,
        motions,
        executions,
        recordings,
        operator,
    ):
        app.include_router(module.router)
    app.add_middleware(IdempotencyMiddleware, store=lambda: _store_of(app))
    app.add_middleware(RequestGuard, allowed_hosts=settings.host_allowlist())
    app.add_middleware(_StartupMessages, state=app.state)
    app.openapi = lambda: _openapi(app, with_token=settings.token is not None)  # type: ignore[method-assign]
    _serve_openapi_as_bytes(app)
    return app


def _serve_openapi_as_bytes(app: FastAPI) -> None:
    """``/openapi.json`` answered from its JSON text, encoded once (FastAPI's own route
    encodes the whole document on every request). The document is made on the first
    request, off the event loop: it takes a few hundred milliseconds, which would hold
    every other request in flight."""
    encoded: list[asyncio.Future[bytes]] = []

    def make() -> bytes:
        return json.dumps(app.openapi(), separators=(",", ":")).encode()

    async def openapi_json(request: Request) -> Response:
        if encoded and encoded[0].done() and encoded[0].exception() is not None:
            encoded.clear()  # a failure is answered once, the next request tries again
        if not encoded:  # one making for every request that comes meanwhile
            encoded.append(asyncio.ensure_future(asyncio.to_thread(make)))
        return Response(await asyncio.shield(encoded[0]), media_type="application/json")

    path = app.openapi_url or "/openapi.json"
    app.router.routes[:] = [
        Route(path, openapi_json, include_in_schema=False)
        if getattr(route, "path", None) == path
        else route
        for route in app.router.routes
    ]


class _StartupMessages:
    """A start-up that fails on a project error (a port that will not open, a database
    from newer software) is reported as its message, not as a traceback."""

    def __init__(self, app: ASGIApp, state: Any) -> None:
        self.app, self.state = app, state

    async def __call__(self, scope: Scope, receive: Receive, send: Send) -> None:
        if scope["type"] != "lifespan":
            await self.app(scope, receive, send)
            return

        async def clean(message: Message) -> None:
            error = self.state.startup_error
            if message["type"] == "lifespan.startup.failed" and error is not None:
                lines = [f"cannot start: {error}"]
                lines += [f"  - {p}" for p in getattr(error, "problems", [])]
                message = {**message, "message": "\n".join(lines)}
            await send(message)

        await self.app(scope, receive, clean)


def _store_of(app: FastAPI) -> Store | None:
    service: Service | None = app.state.service
    return None if service is None else service.store


def _start(settings: ServiceSettings, planner: Planner, robot: RobotFactory | None) -> Service:
    store = Store(settings.db_path)
    try:
        return _start_on(store, settings, planner, robot)
    except BaseException:
        store.close()
        raise


def _start_on(
    store: Store, settings: ServiceSettings, planner: Planner, robot_factory: RobotFactory | None
) -> Service:
    hub = EventHub()
    store.idempotency_clear_pending()
    requeued, failed = store.recover_plans(settings.max_attempts)
    if requeued or failed:
        _log.info("recovered plans: %d queued again, %d failed", len(requeued), len(failed))
    if robot_factory is None:
        from api.service.bridge_robot import robot_from_settings

        robot_factory = robot_from_settings
    robot = robot_factory(settings, store)
    try:
        return _start_parts(store, hub, settings, planner, robot)
    except BaseException:
        robot.close()
        raise


def _start_parts(
    store: Store, hub: EventHub, settings: ServiceSettings, planner: Planner, robot: RobotBackend
) -> Service:
    example = core.example_start()
    core.check_configuration(example)  # loads the kinematics' code before the first request
    manager = ExecutionManager(
        store,
        hub,
        robot,
        start_tolerance_deg=settings.start_tolerance_deg,
        example_start=example,
        recordings=settings.db_path.with_name(settings.db_path.stem + "-recordings"),
    )
    interrupted = manager.recover()
    if interrupted:
        _log.info("executions interrupted by the restart: %s", ", ".join(interrupted))
    kw: dict[str, Any] = {"workers": settings.workers, "max_attempts": settings.max_attempts}
    if settings.dask:
        from api.service.dask_jobs import DaskPlanningJobs

        jobs: PlanningJobs = DaskPlanningJobs(
            store, hub, planner.plan, address=settings.dask, warm_up=planner.warm_up, **kw
        )
    else:
        jobs = PlanningJobs(store, hub, planner.plan, warm_up=planner.warm_up, **kw)
    jobs.start()
    return Service(settings, store, hub, jobs, manager, robot, PlanWriter(store))


def _stop(service: Service) -> None:
    service.hub.close()
    steps = (service.plan_writer.close, service.executions.stop, service.jobs.stop)
    for step in (*steps, service.robot.close):
        try:
            step()
        except Exception:
            _log.exception("error while stopping the service")
    service.store.close()


# ------------------------------------------------------------------ OpenAPI
_PROBLEM_REF = {"$ref": "#/components/schemas/Problem"}
_PROBLEM_CONTENT = {"application/problem+json": {"schema": _PROBLEM_REF}}
_COMMON_ERRORS = {
    "400": "malformed request (for example a body that is not JSON)",
    "404": "no such resource",
    "422": "the request does not match its schema, or names invalid configurations",
    "500": "internal error (a bug: please report it)",
}
_POST_ERRORS = {
    "403": "a browser request from another site (Origin) may not change anything",
    "409": "conflict: the Idempotency-Key's first request is still running, or the "
    "resource's state does not allow this",
    "413": "request body over 4 MiB",
    "415": "the request's Content-Type is not application/json",
}


def _openapi(app: FastAPI, *, with_token: bool) -> dict[str, Any]:
    """FastAPI's schema with every error response as problem+json (RFC 9457); the
    bearer scheme is declared on the robot's routes exactly when a token is set."""
    if app.openapi_schema is not None:
        return app.openapi_schema
    schema = get_openapi(
        title=app.title, version=app.version, summary=app.summary, routes=app.routes
    )
    components = schema.setdefault("components", {}).setdefault("schemas", {})
    components["Problem"] = Problem.model_json_schema(ref_template="#/components/schemas/{model}")
    components["ProblemItem"] = ProblemItem.model_json_schema()
    components.pop("HTTPValidationError", None)
    components.pop("ValidationError", None)
    for methods in schema.get("paths", {}).values():
        for method, operation in methods.items():
            responses = operation.setdefault("responses", {})
            for code, description in _COMMON_ERRORS.items():
                responses.setdefault(code, {"description": description})
            if method == "post":
                for code, description in _POST_ERRORS.items():
                    responses.setdefault(code, {"description": description})
            if not with_token:
                operation.pop("security", None)
                responses.pop("401", None)
            elif operation.get("security"):
                responses.setdefault("401", {"description": "bearer token missing or wrong"})
            for code, response in responses.items():
                if code.isdigit() and int(code) >= 400:
                    response["content"] = _PROBLEM_CONTENT
    components["Problem"].pop("$defs", None)
    if not with_token:
        schema["components"].pop("securitySchemes", None)
    app.openapi_schema = schema
    return schema
