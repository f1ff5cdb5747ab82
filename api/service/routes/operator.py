"""The operator page at ``/`` and what it reads besides the API's other routes: the
lists of plans and executions, and the robot drawn from its measured angles.

The page (``api/service/static/operator.html``) is one static file, script and style
inline, served by the service itself: it works offline and asks nothing of another
origin, so the request guard's rules hold for it as for any client (its POSTs say
``Content-Type: application/json`` and carry the bearer token the operator typed).
"""

from __future__ import annotations

import asyncio
from importlib import resources
from typing import Annotated, Any

from fastapi import APIRouter, Query, Response
from fastapi.responses import HTMLResponse

from api.service.context import Service, ServiceDep
from api.service.problems import not_found
from topology.convert import configuration_from_document
from topology.document import document_from_data

__all__ = ["router"]

router = APIRouter(tags=["operator"])
Limit = Annotated[int, Query(ge=1, le=500, description="at most this many, newest first")]


@router.get("/", response_class=HTMLResponse, include_in_schema=False)
def operator_page() -> HTMLResponse:
    """The operator page: robot, plans, executions, emergency stop."""
    page = resources.files("api.service.static").joinpath("operator.html").read_text("utf-8")
    return HTMLResponse(page, headers={"Cache-Control": "no-cache"})


@router.get("/configurations")
def list_configurations(service: ServiceDep, limit: Limit = 50) -> list[dict[str, Any]]:
    """Stored configurations, newest first: ``[{"id", "key", "created_at"}]``."""
    return service.store.recent("configurations", limit)


@router.get("/plans")
def list_plans(service: ServiceDep, limit: Limit = 50) -> list[dict[str, Any]]:
    """Plans, newest first: ``[{"id", "status", "created_at", "updated_at"}]``."""
    return service.store.recent("plans", limit)


@router.get("/executions")
def list_executions(service: ServiceDep, limit: Limit = 50) -> list[dict[str, Any]]:
    """Executions, newest first: ``[{"id", "plan_id", "status", "steps_total",
    "steps_done", "created_at", "updated_at"}]``."""
    return service.store.recent("executions", limit)


@router.get("/robot/preview", response_class=HTMLResponse)
async def robot_preview(service: ServiceDep) -> Response:
    """The robot drawn in 3-D from the angles its devices measure now, on the topology
    the execution journal knows (the preview's renderer, one frame); ``404`` while the
    configuration is unknown."""
    return HTMLResponse(await asyncio.to_thread(_robot_page, service))


def _robot_page(service: Service) -> str:
    from api.preview import render_html
    from kinematics.replay.preview_frames import state_frames

    manager = service.executions
    readings = manager.fresh_readings() or manager.readings()
    config = manager.robot_configuration(readings)
    if config is None:
        raise not_found("robot configuration", "(no execution has named the start yet)")
    # a ModurError (measured angles that form no shape) is answered as its problem
    data = state_frames(configuration_from_document(document_from_data(config))).to_json()
    data["caption"] = "the robot, as measured"
    return render_html(data, title="MODUR robot")
