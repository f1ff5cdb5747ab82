"""The running service's parts, and the request dependencies that reach them."""

from __future__ import annotations

import asyncio
import hashlib
import hmac
import json
import threading
from collections import OrderedDict
from dataclasses import dataclass, field
from typing import Annotated, Any, Generic, TypeVar

from fastapi import Depends, Request
from fastapi.security import HTTPAuthorizationCredentials, HTTPBearer

from api.service.core import ConfigurationCheck, check_configuration
from api.service.events import EventHub
from api.service.executions import ExecutionManager
from api.service.group_commit import PlanWriter
from api.service.jobs import PlanningJobs
from api.service.problems import ApiProblem, item
from api.service.robot import ModuleReading, RobotBackend
from api.service.settings import ServiceSettings
from api.service.store import Store

__all__ = [
    "EMPTY_BODY",
    "Authorized",
    "Lru",
    "NoBody",
    "Service",
    "ServiceDep",
    "get_service",
    "no_body",
    "require_token",
]

V = TypeVar("V")
#: A configuration document longer than this (as JSON) is checked every time: the
#: cache of checks holds at most 256 documents of at most this size.
MAX_CACHED_DOCUMENT_CHARS = 32_768
#: Replay reports and previews kept encoded in memory (each at most
#: :data:`MAX_KEPT_ARTIFACT_BYTES`; a larger one is read from the store every time).
ARTIFACTS_KEPT = 32
MAX_KEPT_ARTIFACT_BYTES = 1024 * 1024


class Lru(Generic[V]):
    """A small least-recently-used map (thread-safe): bodies of answers that no longer
    change, checks of documents already checked."""

    def __init__(self, capacity: int = 512) -> None:
        self._capacity = capacity
        self._items: OrderedDict[str, V] = OrderedDict()
        self._lock = threading.Lock()

    def get(self, key: str) -> V | None:
        with self._lock:
            value = self._items.get(key)
            if value is not None:
                self._items.move_to_end(key)
            return value

    def put(self, key: str, value: V) -> None:
        with self._lock:
            self._items[key] = value
            self._items.move_to_end(key)
            while len(self._items) > self._capacity:
                self._items.popitem(last=False)


@dataclass
class Service:
    """Everything a route may use; built by the app's lifespan."""

    settings: ServiceSettings
    store: Store
    hub: EventHub
    jobs: PlanningJobs
    executions: ExecutionManager
    robot: RobotBackend
    plan_writer: PlanWriter
    finished_plans: Lru[bytes] = field(default_factory=Lru)
    finished_executions: Lru[bytes] = field(default_factory=Lru)
    checks: Lru[ConfigurationCheck] = field(default_factory=lambda: Lru(256))
    robot_body: tuple[tuple[float, int], bytes] | None = None  # GET /robot's, and its key
    robot_reading: asyncio.Future[tuple[float, dict[str, ModuleReading]]] | None = None
    """The reading of the devices in flight for GET /robot (one at a time)."""
    health_body: tuple[tuple[int, int], bytes] | None = None  # GET /health's, and its key
    artifacts: Lru[bytes] = field(default_factory=lambda: Lru(ARTIFACTS_KEPT))
    """Replay reports and previews of succeeded plans (they never change), encoded."""

    async def check(self, document: Any) -> ConfigurationCheck:
        """:func:`api.service.core.check_configuration`, off the event loop, once per
        distinct document (a configuration is a value: the same text, the same check)."""
        text = json.dumps(document, sort_keys=True, separators=(",", ":"))
        key = hashlib.sha256(text.encode()).hexdigest()
        check = self.checks.get(key)
        if check is None:
            check = await asyncio.to_thread(check_configuration, document)
            if len(text) <= MAX_CACHED_DOCUMENT_CHARS:  # the cache stays small
                self.checks.put(key, check)
        return check


async def get_service(request: Request) -> Service:
    # async: a plain function dependency would cost every request a thread hop
    service: Service | None = getattr(request.app.state, "service", None)
    if service is None:
        raise ApiProblem("shutting_down", "the service is not running")
    return service


ServiceDep = Annotated[Service, Depends(get_service)]
_bearer = HTTPBearer(auto_error=False, description="required when the service has a token")


async def require_token(
    service: ServiceDep,
    credentials: Annotated[HTTPAuthorizationCredentials | None, Depends(_bearer)],
) -> None:
    """Routes that move or stop the robot: the bearer token, when one is configured."""
    token = service.settings.token
    if token is None:
        return
    given = credentials.credentials if credentials is not None else ""
    if credentials is None or not hmac.compare_digest(given.encode(), token.encode()):
        raise ApiProblem(
            "unauthorized",
            "this route moves the robot: send 'Authorization: Bearer <token>'"
            if credentials is None
            else "the bearer token is wrong",
            headers={"WWW-Authenticate": 'Bearer realm="modur"'},
        )


Authorized = Depends(require_token)


async def no_body(request: Request) -> None:
    """Routes that take nothing (``/estop``, ``/cancel``, ``/abort``): the body, which
    must still say ``Content-Type: application/json``, is empty or ``{}``."""
    body = (await request.body()).strip()
    if body and body.replace(b" ", b"") != b"{}":
        raise ApiProblem(
            "validation_error",
            "this route takes no body: send {} or nothing",
            errors=[item([], "expected {} or no body")],
        )


NoBody = Depends(no_body)
#: The OpenAPI of a route that takes nothing: a JSON body, ``{}``.
EMPTY_BODY: dict[str, Any] = {
    "requestBody": {
        "required": True,
        "description": "nothing: {} (or no body), sent as application/json",
        "content": {"application/json": {"schema": {"type": "object", "maxProperties": 0}}},
    }
}
