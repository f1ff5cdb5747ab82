"""``/robot`` and ``/health``."""

from __future__ import annotations

import asyncio
import functools
import json
import time
from importlib.metadata import PackageNotFoundError, version
from typing import Any

from fastapi import APIRouter, Response

from api.service.context import Service, ServiceDep
from api.service.executions import READING_MAX_AGE_S, ExecutionManager
from api.service.robot import ModuleReading
from api.service.schemas import HealthPublic, ModuleReadingPublic, RobotPublic

__all__ = ["router"]

router = APIRouter(tags=["system"])
#: From this age on, a request for the robot starts a new reading of the devices in the
#: background (answering with the latest, up to :data:`READING_MAX_AGE_S` old).
REFRESH_AFTER_S = READING_MAX_AGE_S - 0.1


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
    latest = await _recent_reading(service)
    key = (latest[0], manager.version)  # before the body: a later change is a new key
    cached = service.robot_body
    if cached is not None and cached[0] == key:
        return Response(cached[1], media_type="application/json")
    readings = latest[1]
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
    service.robot_body = (key, encoded)
    return Response(encoded, media_type="application/json")


async def _recent_reading(service: Service) -> tuple[float, dict[str, ModuleReading]]:
    """A reading at most :data:`READING_MAX_AGE_S` old, and when it was made.

    Reading the devices is I/O, done off the event loop and once for every request
    that wants it at the same time. A reading older than :data:`REFRESH_AFTER_S` is
    still answered with while a new one is made in the background, so that under a
    steady stream of requests none of them waits for the devices; only a request
    after a quiet spell (or a fault clearing) waits for a new reading.
    """
    manager = service.executions
    latest = manager.latest_reading()
    age_s = None if latest is None else time.monotonic() - latest[0]
    if latest is not None and age_s is not None and age_s <= REFRESH_AFTER_S:
        return latest
    pending = service.robot_reading
    if pending is None or pending.done():
        pending = asyncio.ensure_future(asyncio.to_thread(_read_now, manager))
        pending.add_done_callback(_retrieved)
        service.robot_reading = pending
    if latest is not None and age_s is not None and age_s <= READING_MAX_AGE_S:
        return latest
    return await asyncio.shield(pending)  # one request leaving does not cancel the rest


def _read_now(manager: ExecutionManager) -> tuple[float, dict[str, ModuleReading]]:
    readings = manager.remember_measured()
    latest = manager.latest_reading()
    return latest if latest is not None and latest[1] is readings else (time.monotonic(), readings)


def _retrieved(future: asyncio.Future[Any]) -> None:
    """A background reading's failure is seen by the next request that waits for one."""
    if not future.cancelled():
        future.exception()


@router.get("/health", response_model=HealthPublic)
async def health(service: ServiceDep) -> Response:
    """Liveness and a summary: modules served, planning workers and queue."""
    key = (len(service.jobs.running()), service.store.count_queued())
    cached = service.health_body
    if cached is not None and cached[0] == key:  # the rest is fixed while the service runs
        return Response(cached[1], media_type="application/json")
    running, queued = key
    body = HealthPublic(
        status="ok",
        version=_version(),
        schema_version=service.store.schema_version(),
        modules=list(service.robot.module_ids),
        robot=service.robot.kind,
        planning={
            "workers": service.settings.workers,
            "running": running,
            "queued": queued,
        },
        problems=[],
    )
    encoded = body.model_dump_json().encode()
    service.health_body = (key, encoded)
    return Response(encoded, media_type="application/json")
