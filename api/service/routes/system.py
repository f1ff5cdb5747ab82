"""``/robot`` and ``/health``."""

from __future__ import annotations

from importlib.metadata import PackageNotFoundError, version

from fastapi import APIRouter

from api.service.context import ServiceDep
from api.service.schemas import HealthPublic, ModuleReadingPublic, RobotPublic

__all__ = ["router"]

router = APIRouter(tags=["system"])


def _version() -> str:
    try:
        return version("modur")
    except PackageNotFoundError:
        return "unknown"


@router.get("/robot", response_model=RobotPublic)
def get_robot(service: ServiceDep) -> RobotPublic:
    """The robot now: SLG angles measured by the devices, topology from the journal."""
    readings = service.executions.remember_measured()
    config = service.executions.robot_configuration(readings)
    return RobotPublic(
        modules={
            m: ModuleReadingPublic(
                slg_deg=None if r.slg_deg is None else list(r.slg_deg), ok=r.ok, detail=r.detail
            )
            for m, r in sorted(readings.items())
        },
        configuration=config,
        topology_source="execution journal" if config is not None else "unknown",
        last_execution=service.store.last_execution_id(),
        busy_modules=service.executions.busy_modules(),
    )


@router.get("/health", response_model=HealthPublic)
def health(service: ServiceDep) -> HealthPublic:
    """Liveness and a summary: modules served, planning workers and queue."""
    running = service.jobs.running()
    queued = len(service.store.queued_plans())
    return HealthPublic(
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
