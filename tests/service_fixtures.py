"""Shared pieces of the service tests: an app on a temporary database, polling."""

from __future__ import annotations

import copy
import time
from collections.abc import Iterator
from contextlib import contextmanager
from pathlib import Path
from typing import Any

import numpy as np
from fastapi.testclient import TestClient

from api.service import ServiceSettings, create_app
from kinematics.module import pose_to_slg, slg_to_pose
from tests.service_doubles import TRIVIAL_PLANNER, paper_start

TERMINAL = {"succeeded", "failed", "cancelled", "aborted", "interrupted"}
#: Every POST says it is JSON, also one without a body (``/estop``, ``/cancel``).
JSON = {"content-type": "application/json"}
#: The Host the test client names (the service answers only to its own names).
BASE_URL = "http://127.0.0.1"


@contextmanager
def service_client(db_path: Path, **settings: Any) -> Iterator[TestClient]:
    app = create_app(ServiceSettings(db_path=db_path, **settings), planner=TRIVIAL_PLANNER)
    with TestClient(app, base_url=BASE_URL, raise_server_exceptions=False) as client:
        yield client


# The waits are long because a loaded machine spawns the planning and bridge processes
# slowly; they end as soon as the status is there.
def wait_final(client: Any, url: str, timeout_s: float = 60.0) -> dict[str, Any]:
    deadline = time.monotonic() + timeout_s
    while True:
        body: dict[str, Any] = client.get(url).json()
        if body["status"] in TERMINAL or time.monotonic() > deadline:
            return body
        time.sleep(0.05)


def wait_status(client: Any, url: str, status: str, timeout_s: float = 60.0) -> dict[str, Any]:
    deadline = time.monotonic() + timeout_s
    while True:
        body: dict[str, Any] = client.get(url).json()
        if body["status"] == status or body["status"] in TERMINAL or time.monotonic() > deadline:
            return body
        time.sleep(0.02)


def moved_goal(by_deg: float = 3.0) -> dict[str, Any]:
    """The paper's start with M_C's free connector C lifted by ``by_deg`` (phi_C), a
    valid shape (the six angles derived from the pose): a one-step rotation."""
    goal = copy.deepcopy(paper_start())
    for m in goal["modules"]:
        if m["id"] == "M_C":
            pose, _ = slg_to_pose(np.radians(m["slg_deg"]), "D")
            pose[3] += np.radians(by_deg)
            m["slg_deg"] = [round(float(x), 6) for x in np.degrees(pose_to_slg(pose, "D"))]
    return goal


def plan_request(**extra: Any) -> dict[str, Any]:
    return {"start": paper_start(), "goal": moved_goal(), **extra}
