"""The running service's parts, and the request dependencies that reach them."""

from __future__ import annotations

import hmac
import threading
from collections import OrderedDict
from dataclasses import dataclass, field
from typing import Annotated

from fastapi import Depends, Request
from fastapi.security import HTTPAuthorizationCredentials, HTTPBearer

from api.service.domain import Domain
from api.service.events import EventHub
from api.service.executions import ExecutionManager
from api.service.jobs import PlanningJobs
from api.service.problems import ApiProblem
from api.service.robot import RobotBackend
from api.service.settings import ServiceSettings
from api.service.store import Store

__all__ = ["Authorized", "LruBytes", "Service", "ServiceDep", "get_service", "require_token"]


class LruBytes:
    """A small least-recently-used map of response bodies (thread-safe)."""

    def __init__(self, capacity: int = 512) -> None:
        self._capacity = capacity
        self._items: OrderedDict[str, bytes] = OrderedDict()
        self._lock = threading.Lock()

    def get(self, key: str) -> bytes | None:
        with self._lock:
            value = self._items.get(key)
            if value is not None:
                self._items.move_to_end(key)
            return value

    def put(self, key: str, value: bytes) -> None:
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
    domain: Domain
    jobs: PlanningJobs
    executions: ExecutionManager
    robot: RobotBackend
    finished_plans: LruBytes = field(default_factory=LruBytes)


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
