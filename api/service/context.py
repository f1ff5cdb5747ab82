"""The running service's parts, and the request dependencies that reach them."""

from __future__ import annotations

import hmac
from dataclasses import dataclass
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

__all__ = ["Authorized", "Service", "ServiceDep", "get_service", "require_token"]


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


def get_service(request: Request) -> Service:
    service: Service | None = getattr(request.app.state, "service", None)
    if service is None:
        raise ApiProblem("shutting_down", "the service is not running")
    return service


ServiceDep = Annotated[Service, Depends(get_service)]
_bearer = HTTPBearer(auto_error=False, description="required when the service has a token")


def require_token(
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
