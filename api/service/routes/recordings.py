"""``/executions/{id}/recording`` and ``/report``: what happened in an execution, as an
MCAP file for Foxglove and as tracking plots (docs/recordings.md)."""

from __future__ import annotations

import json
import shutil
import tempfile
import threading
from pathlib import Path
from typing import Any

from fastapi import APIRouter
from fastapi.responses import FileResponse, JSONResponse

from api.service.context import Service, ServiceDep
from api.service.problems import ApiProblem, not_found
from api.service.store import EXECUTION_TERMINAL

__all__ = ["router"]

router = APIRouter(tags=["executions"])
_NOT_FOUND: dict[int | str, dict[str, Any]] = {
    404: {"description": "no such execution, not ended yet, or not recorded"}
}
_REPORT_LOCK = threading.Lock()  # one report is built at a time
_MEDIA = {".png": "image/png", ".md": "text/markdown; charset=utf-8", ".json": "application/json"}


def recording_file(service: Service, execution_id: str) -> Path:
    """The finished recording of an execution that has ended.

    Raises:
        ApiProblem: no such execution, not ended yet, or not recorded (404).
    """
    row = service.store.get_execution(execution_id)
    if row is None:
        raise not_found("execution", execution_id)
    if row["status"] not in EXECUTION_TERMINAL:
        raise ApiProblem(
            "not_found",
            f"execution {execution_id} is {row['status']}: its recording is written when it ends",
            status=404,
        )
    path = service.executions.recording_path(execution_id)
    if path is None or not path.is_file():
        raise ApiProblem("not_found", f"execution {execution_id} has no recording", status=404)
    return path


@router.get(
    "/executions/{execution_id}/recording",
    response_class=FileResponse,
    responses={
        200: {
            "content": {"application/octet-stream": {}},
            "description": "the execution as an MCAP file (opens in Foxglove)",
        },
        **_NOT_FOUND,
    },
)
def get_recording(execution_id: str, service: ServiceDep) -> FileResponse:
    """The execution's recording: an MCAP file that opens in Foxglove."""
    path = recording_file(service, execution_id)
    return FileResponse(
        path, media_type="application/octet-stream", filename=f"modur-{execution_id}.mcap"
    )


def _report_dir(service: Service, execution_id: str) -> Path:
    """The report's folder beside the recording, built once."""
    from api.recording.report import load_run, write_report

    recording = recording_file(service, execution_id)
    folder = recording.with_name(recording.stem + ".report")
    with _REPORT_LOCK:
        if not (folder / "summary.json").is_file():
            building = Path(tempfile.mkdtemp(prefix=recording.stem, dir=recording.parent))
            try:
                write_report(load_run(recording), building)
                building.rename(folder)
            except BaseException:
                shutil.rmtree(building, ignore_errors=True)
                raise
    return folder


@router.get("/executions/{execution_id}/report", responses=_NOT_FOUND)
def get_report(execution_id: str, service: ServiceDep) -> JSONResponse:
    """How the execution tracked its plan: RMSE and peak error per SLG, time in each
    phase, and links to one PNG per module (planned, commanded and measured angles)."""
    folder = _report_dir(service, execution_id)
    summary = json.loads((folder / "summary.json").read_text())
    base = f"/executions/{execution_id}/report"
    summary["source"] = f"/executions/{execution_id}/recording"
    summary["links"] = {
        "figures": {mid: f"{base}/{name}" for mid, name in summary.get("figures", {}).items()},
        "markdown": f"{base}/summary.md",
    }
    return JSONResponse(summary)


@router.get(
    "/executions/{execution_id}/report/{name}",
    response_class=FileResponse,
    responses={200: {"content": {"image/png": {}, "text/markdown": {}}}, **_NOT_FOUND},
)
def get_report_file(execution_id: str, name: str, service: ServiceDep) -> FileResponse:
    """A file of the report: a module's PNG, ``summary.md`` or ``summary.json``."""
    folder = _report_dir(service, execution_id)
    summary = json.loads((folder / "summary.json").read_text())
    allowed = {"summary.md", "summary.json", *summary.get("figures", {}).values()}
    if name not in allowed:
        raise ApiProblem(
            "not_found", f"the report of {execution_id} has no file {name!r}", status=404
        )
    path = folder / name
    return FileResponse(path, media_type=_MEDIA.get(path.suffix, "application/octet-stream"))
