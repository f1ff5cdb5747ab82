"""``/robot`` and ``/health``."""

from __future__ import annotations

import asyncio
import functools
import json
from importlib.metadata import PackageNotFoundError, version

from fastapi import APIRouter, Response

from api.service.context import ServiceDep
from api.service.schemas import HealthPublic, ModuleReadingPublic, RobotPublic

__all__ = ["router"]

router = APIRouter(tags=["system"])


@functools.cache
def _version() -> str:
    try:
        return version("modur")
    except PackageNotFoundError:
        return "unknown"


@router.get("/robot", response_model=RobotPublic)
async def get_robot(service: ServiceDep) -> Response:
    """The robot now: SLG angles the devices measured at most 0.25 s ago, topology from
    the execution journal."""
    manager = service.executions
    readings = manager.fresh_readings()
    if readings is None:  # reading the devices is I/O: off the event loop
        readings = await asyncio.to_thread(manager.readings)
    key = manager.state_key()
    cached = service.robot_body
    if cached is not None and cached[0] == key:
        return Response(cached[1], media_type="application/json")
    config = manager.robot_configuration(readings)
    body = {  # RobotPublic's shape; the configuration is a checked document already
        "modules": {
            m: ModuleReadingPublic(
                slg_deg=None if r.slg_deg is None else list(r.slg_deg),
                ok=r.ok,
                detail=r.detail,
                faults=list(r.faults),
            ).model_dump()
            for m, r in sorted(readings.items())
        },
        "configuration": config,
        "topology_source": "execution journal" if config is not None else "unknown",
        "last_execution": service.store.last_execution_id(),
        "busy_modules": service.executions.busy_modules(),
        "fault_clearings": manager.fault_clearings(),
    }
    encoded = json.dumps(body, allow_nan=False).encode()
    if key is not None:
        service.robot_body = (key, encoded)
    return Response(encoded, media_type="application/json")


@router.get("/health", response_model=HealthPublic)
async def health(service: ServiceDep) -> Response:
    """Liveness and a summary: modules served, planning workers and queue."""
    running = service.jobs.running()
    queued = service.store.count_queued()
    body = HealthPublic(
        status="ok",
        version=_version(),
        schema_version=service.store.schema_version(),
        modules=list(service.robot.module_ids),
        robot=service.robot.kind,
        planning={
            "workers": service.settings.workers,
            "running": len(running),
            "queued": queued,
        },
        problems=[],
    )
    return Response(body.model_dump_json(), media_type="application/json")
