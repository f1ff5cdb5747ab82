"""A real Dask cluster for tests: a scheduler and workers, each its own process on loopback."""

from __future__ import annotations

import json
import os
import signal
import subprocess
import sys
import time
from collections.abc import Iterator
from contextlib import contextmanager
from dataclasses import dataclass, field
from pathlib import Path

__all__ = ["Cluster", "dask_cluster"]

ROOT = Path(__file__).resolve().parent.parent
_LOOPBACK = ["--host", "127.0.0.1", "--dashboard-address", ":0"]
_SCHEDULER = [sys.executable, "-m", "distributed.cli.dask_scheduler", *_LOOPBACK, "--port", "0"]
# one thread, no nanny (a killed worker stays dead), no memory limit
_WORKER = [sys.executable, "-m", "distributed.cli.dask_worker", *_LOOPBACK, "--nthreads", "1"]
_WORKER += ["--no-nanny", "--memory-limit", "0"]


@dataclass
class Cluster:
    address: str
    workers: list[subprocess.Popen[bytes]] = field(default_factory=list)

    def worker_pids(self) -> dict[str, int]:
        """Worker address -> process id, from the scheduler."""
        from distributed import Client

        with Client(self.address, timeout="10s") as client:
            pids: dict[str, int] = client.run(os.getpid)
        return pids


def _wait_for(path: Path, proc: subprocess.Popen[bytes], timeout_s: float) -> dict[str, str]:
    deadline = time.monotonic() + timeout_s
    while time.monotonic() < deadline:
        if proc.poll() is not None:
            raise RuntimeError(f"the Dask scheduler exited with {proc.returncode}")
        if path.is_file():
            try:
                data: dict[str, str] = json.loads(path.read_text())
                return data
            except ValueError:
                pass  # being written
        time.sleep(0.1)
    raise RuntimeError(f"the Dask scheduler wrote no {path.name} within {timeout_s} s")


@contextmanager
def dask_cluster(tmp: Path, *, workers: int = 2) -> Iterator[Cluster]:
    """Start ``dask scheduler`` and ``workers`` single-threaded ``dask worker`` processes
    (no nanny: a killed worker stays dead) on 127.0.0.1; stop them all on exit."""
    info = tmp / "scheduler.json"
    env = {**os.environ, "PYTHONPATH": str(ROOT), "DASK_DISTRIBUTED__WORKER__DAEMON": "False"}
    logs = (tmp / "dask.log").open("wb")
    procs: list[subprocess.Popen[bytes]] = []
    try:
        scheduler = subprocess.Popen(
            [*_SCHEDULER, "--scheduler-file", str(info)],
            stdout=logs,
            stderr=logs,
            cwd=ROOT,
            env=env,
        )
        procs.append(scheduler)
        address = _wait_for(info, scheduler, 60.0)["address"]
        cluster = Cluster(address)
        for _ in range(workers):
            worker = subprocess.Popen(
                [*_WORKER, address],
                stdout=logs,
                stderr=logs,
                cwd=ROOT,
                env=env,
            )
            procs.append(worker)
            cluster.workers.append(worker)
        deadline = time.monotonic() + 60.0
        while len(cluster.worker_pids()) < workers:
            if time.monotonic() > deadline:
                raise RuntimeError(f"{workers} Dask workers did not join within 60 s")
            time.sleep(0.2)
        yield cluster
    finally:
        for proc in reversed(procs):
            if proc.poll() is None:
                proc.send_signal(signal.SIGTERM)
        for proc in procs:
            try:
                proc.wait(timeout=10)
            except subprocess.TimeoutExpired:
                proc.kill()
                proc.wait()
        logs.close()
