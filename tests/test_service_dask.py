"""``modur serve --dask``: planning jobs on a real Dask cluster (scheduler and workers in
processes of their own), with progress, cancellation and a worker lost mid-job."""

from __future__ import annotations

import os
import signal
import time
from collections.abc import Iterator
from pathlib import Path

import pytest

from tests.dask_cluster import Cluster, dask_cluster
from tests.service_doubles import paper_start
from tests.service_fixtures import JSON, moved_goal, wait_final, wait_status
from tests.service_server import Server


@pytest.fixture
def cluster(tmp_path: Path) -> Iterator[Cluster]:
    with dask_cluster(tmp_path) as running:
        yield running


@pytest.fixture
def server(tmp_path: Path, cluster: Cluster) -> Iterator[Server]:
    started = Server(tmp_path / "db.sqlite3", "--dask", cluster.address, "--workers", "2")
    yield started
    if started.proc.poll() is None:
        started.stop(signal.SIGKILL)


def _plan(server: Server, expansions: int) -> str:
    r = server.http.post(
        "/plans",
        json={"start": paper_start(), "goal": moved_goal(), "max_expansions": expansions},
    )
    assert r.status_code == 202, r.text
    return str(r.headers["location"])


def test_a_plan_runs_on_a_worker_and_reports_progress(server: Server, cluster: Cluster) -> None:
    location = _plan(server, 60)  # the test planner: 10 ms an expansion
    events: list[str] = []
    # a read may wait for the 15 s keep-alive while the job is queued on a busy machine
    with server.http.stream("GET", location + "/events", timeout=60.0) as stream:
        for line in stream.iter_lines():
            if line.startswith("event: "):
                events.append(line[7:])
            if line.startswith("data: ") and '"status":"succeeded"' in line:
                break
    done = wait_final(server.http, location)
    assert done["status"] == "succeeded", done
    assert "progress" in events  # reports crossed the cluster's queue
    assert done["plan"]["stats"]["worker"] in cluster.worker_pids()
    code, err = server.stop(signal.SIGTERM)
    assert code == 0 and "Traceback" not in err, err


def test_cancel_stops_a_job_running_on_a_worker(server: Server) -> None:
    location = _plan(server, 100_000)  # 1000 s if nothing stops it
    wait_status(server.http, location, "running", timeout_s=60)
    time.sleep(0.5)
    asked = time.monotonic()
    assert server.http.post(location + "/cancel", headers=JSON).status_code in (200, 202)
    done = wait_final(server.http, location, timeout_s=30)
    # the worker looks at the job's Event every 0.2 s: well within the limit on a busy host
    assert done["status"] == "cancelled", done
    assert time.monotonic() - asked < 10


def test_a_worker_killed_mid_job_runs_the_job_elsewhere(server: Server, cluster: Cluster) -> None:
    from distributed import Client

    pids = cluster.worker_pids()
    location = _plan(server, 400)  # about 4 s
    wait_status(server.http, location, "running", timeout_s=60)
    with Client(cluster.address, timeout="10s") as client:
        deadline = time.monotonic() + 60
        busy: list[str] = []
        while not busy and time.monotonic() < deadline:
            busy = [w for w, keys in client.processing().items() if keys]
            time.sleep(0.05)
    assert busy, "the job never reached a worker"
    time.sleep(0.5)
    os.kill(pids[busy[0]], signal.SIGKILL)
    done = wait_final(server.http, location, timeout_s=120)
    assert done["status"] == "succeeded", done  # run again, never stuck running
    assert done["plan"]["stats"]["worker"] == (set(pids) - {busy[0]}).pop()
