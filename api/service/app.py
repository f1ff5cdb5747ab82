"""The FastAPI application: ``create_app(settings)`` builds it, its lifespan runs it.

Start-up opens the store, recovers what a previous process left (plans re-queued
or failed, executions marked interrupted, the robot read back), connects the robot
and starts the planning workers; shutdown stops them in the reverse order.
"""

from __future__ import annotations

import contextlib
import json
import logging
from collections.abc import AsyncIterator, Callable
from typing import Any

from fastapi import FastAPI
from fastapi.openapi.utils import get_openapi
from starlette.types import ASGIApp, Message, Receive, Scope, Send

from api.service.context import Service
from api.service.domain import Domain, default_domain
from api.service.events import EventHub
from api.service.executions import ExecutionManager
from api.service.idempotency import IdempotencyMiddleware
from api.service.jobs import PlanningJobs
from api.service.problems import Problem, ProblemItem, install_problem_handlers
from api.service.robot import RobotBackend
from api.service.routes import configurations, executions, plans, realize, system
from api.service.settings import ServiceSettings
from api.service.store import Store
from topology.document import configuration_json_schema
from topology.errors import ModurError

__all__ = ["RobotFactory", "create_app"]

_log = logging.getLogger("modur.service")
RobotFactory = Callable[[ServiceSettings, Store, Domain], RobotBackend]


def create_app(
    settings: ServiceSettings,
    *,
    domain: Domain | None = None,
    robot_factory: RobotFactory | None = None,
) -> FastAPI:
    """The service for ``settings`` (checked here: beyond loopback needs a token).

    ``domain`` and ``robot_factory`` default to the project's planner, simulator and
    hardware bridge (simulated modules unless hardware ports are named).

    Raises:
        InputError: unusable settings.
    """
    settings.check()

    @contextlib.asynccontextmanager
    async def lifespan(app: FastAPI) -> AsyncIterator[None]:
        try:
            service = _start(settings, domain or default_domain(), robot_factory)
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
    )
    app.state.service = None
    app.state.startup_error = None
    install_problem_handlers(app)
    for module in (configurations, realize, plans, executions, system):
        app.include_router(module.router)
    app.add_middleware(IdempotencyMiddleware, store=lambda: _store_of(app))
    app.add_middleware(_StartupMessages, state=app.state)
    app.openapi = lambda: _openapi(app)  # type: ignore[method-assign]
    return app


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


def _start(
    settings: ServiceSettings, domain: Domain, robot_factory: RobotFactory | None
) -> Service:
    store = Store(settings.db_path)
    try:
        return _start_on(store, settings, domain, robot_factory)
    except BaseException:
        store.close()
        raise


def _start_on(
    store: Store, settings: ServiceSettings, domain: Domain, robot_factory: RobotFactory | None
) -> Service:
    hub = EventHub()
    store.idempotency_clear_pending()
    requeued, failed = store.recover_plans(settings.max_attempts)
    if requeued or failed:
        _log.info("recovered plans: %d queued again, %d failed", len(requeued), len(failed))
    if robot_factory is None:
        from api.service.bridge_robot import robot_from_settings

        robot_factory = robot_from_settings
    robot = robot_factory(settings, store, domain)
    try:
        return _start_parts(store, hub, settings, domain, robot)
    except BaseException:
        robot.close()
        raise


def _start_parts(
    store: Store, hub: EventHub, settings: ServiceSettings, domain: Domain, robot: RobotBackend
) -> Service:
    if domain.example_start is not None:
        domain.check_configuration(domain.example_start())  # loads the kinematics' code
    manager = ExecutionManager(
        store, hub, robot, domain, start_tolerance_deg=settings.start_tolerance_deg
    )
    interrupted = manager.recover()
    if interrupted:
        _log.info("executions interrupted by the restart: %s", ", ".join(interrupted))
    jobs = PlanningJobs(
        store,
        hub,
        domain.plan,
        workers=settings.workers,
        max_attempts=settings.max_attempts,
        warm_up=domain.warm_up,
    )
    jobs.start()
    return Service(settings, store, hub, domain, jobs, manager, robot)


def _stop(service: Service) -> None:
    service.hub.close()
    for step in (service.executions.stop, service.jobs.stop, service.robot.close):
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
    "409": "conflict: the Idempotency-Key's first request is still running, or the "
    "resource's state does not allow this",
    "413": "request body over 4 MiB",
}


def _openapi(app: FastAPI) -> dict[str, Any]:
    """FastAPI's schema with every error response as problem+json (RFC 9457)."""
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
            if operation.get("security") or "401" in responses:
                responses.setdefault("401", {"description": "bearer token missing or wrong"})
            for code, response in responses.items():
                if code.isdigit() and int(code) >= 400:
                    response["content"] = _PROBLEM_CONTENT
    components["Problem"].pop("$defs", None)
    _add_configuration_schema(schema)
    app.openapi_schema = schema
    return schema


_CONFIG_REF = {"$ref": "#/components/schemas/Configuration"}


def _add_configuration_schema(schema: dict[str, Any]) -> None:
    """The configuration file's JSON Schema for the bodies that carry configurations."""
    config = configuration_json_schema()
    text = json.dumps(config).replace('"#/$defs/', '"#/components/schemas/')
    config = json.loads(text)
    components = schema["components"]["schemas"]
    for name, sub in config.pop("$defs", {}).items():
        components.setdefault(name, sub)
    config.pop("$schema", None)
    components["Configuration"] = config
    paths = schema["paths"]
    for path in ("/configurations", "/configurations/validate"):
        body = paths[path]["post"]["requestBody"]["content"]["application/json"]
        body["schema"] = _CONFIG_REF
    request = components["PlanRequest"]["properties"]
    for end in ("start", "goal"):
        request[end]["anyOf"] = [_CONFIG_REF, {"type": "string", "minLength": 1}]
    for name in ("ConfigurationPublic",):
        components[name]["properties"]["configuration"] = _CONFIG_REF
