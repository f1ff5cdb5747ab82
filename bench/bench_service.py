"""Service figures: GET /plans/{id} throughput and latency while planning jobs run, and
the time to answer POST /plans.

Starts ``modur serve`` (the product, simulated modules, a temporary database) on a
free loopback port, keeps its planning worker busy with the paper's transition
(seeds in turn, back to back), and measures from client threads on keep-alive
HTTP/1.1 connections. Prints the median of several runs and every run.

    .venv/bin/python bench/bench_service.py [--runs 5] [--requests 3000] [--clients 4]
"""

from __future__ import annotations

import argparse
import http.client
import json
import os
import statistics
import subprocess
import sys
import tempfile
import threading
import time
from pathlib import Path
from typing import Any

ROOT = Path(__file__).resolve().parent.parent
EXAMPLES = ROOT / "examples" / "paper_transition"
MODUR = Path(sys.executable).with_name("modur")


class Client:
    """One keep-alive HTTP/1.1 connection."""

    def __init__(self, host: str, port: int) -> None:
        self.conn = http.client.HTTPConnection(host, port, timeout=30)

    def request(
        self, method: str, path: str, body: Any = None
    ) -> tuple[int, dict[str, str], bytes]:
        data = None if body is None else json.dumps(body).encode()
        headers = {"content-type": "application/json"} if data is not None else {}
        for attempt in (1, 2):
            try:
                self.conn.request(method, path, body=data, headers=headers)
                response = self.conn.getresponse()
                return response.status, dict(response.getheaders()), response.read()
            except (http.client.RemoteDisconnected, ConnectionResetError, BrokenPipeError):
                # the server closed an idle keep-alive connection: open a new one
                self.conn.close()
                if attempt == 2:
                    raise
        raise AssertionError("unreachable")

    def json(self, method: str, path: str, body: Any = None) -> Any:
        return json.loads(self.request(method, path, body)[2])


def start_server(db: Path) -> tuple[subprocess.Popen[str], str, int]:
    proc = subprocess.Popen(
        [str(MODUR), "serve", "--port", "0", "--db", str(db)],
        stdout=subprocess.PIPE,
        stderr=subprocess.PIPE,
        text=True,
    )
    assert proc.stdout is not None
    line = proc.stdout.readline()
    if "listening on" not in line:
        proc.kill()
        raise SystemExit(f"modur serve did not start: {line!r}")
    url = line.split("listening on http://", 1)[1].split()[0]
    host, port = url.rsplit(":", 1)
    return proc, host, int(port)


def percentile(values: list[float], q: float) -> float:
    ordered = sorted(values)
    return ordered[min(len(ordered) - 1, round(q * (len(ordered) - 1)))]


class KeepBusy(threading.Thread):
    """Keeps planning jobs queued so that the worker process never idles."""

    def __init__(self, host: str, port: int, start: Any, goal: Any) -> None:
        super().__init__(daemon=True)
        self.client = Client(host, port)
        self.body = {"start": start, "goal": goal}
        self.stop = threading.Event()
        self.submitted: list[str] = []
        self.busy_samples: list[bool] = []

    def run(self) -> None:
        seed = 100
        while not self.stop.is_set():
            health = self.client.json("GET", "/health")["planning"]
            self.busy_samples.append(health["running"] >= 1)
            if health["queued"] < 2:
                seed += 1
                plan = self.client.json("POST", "/plans", {**self.body, "seed": seed})
                self.submitted.append(plan["id"])
            time.sleep(0.05)


def measure_get(
    host: str, port: int, plan_id: Any, requests: int, clients: int
) -> dict[str, float]:
    """``plan_id``: an id, or a callable giving the id to ask for at each request."""
    ident = plan_id if callable(plan_id) else (lambda: plan_id)
    latencies: list[list[float]] = [[] for _ in range(clients)]
    per_client = requests // clients
    barrier = threading.Barrier(clients + 1)

    def work(k: int) -> None:
        client = Client(host, port)
        client.request("GET", f"/plans/{ident()}")  # connect before the clock starts
        barrier.wait()
        for _ in range(per_client):
            t0 = time.perf_counter()
            status, _, _ = client.request("GET", f"/plans/{ident()}")
            latencies[k].append(time.perf_counter() - t0)
            assert status == 200

    threads = [threading.Thread(target=work, args=(k,)) for k in range(clients)]
    for thread in threads:
        thread.start()
    barrier.wait()
    t0 = time.perf_counter()
    for thread in threads:
        thread.join()
    wall = time.perf_counter() - t0
    flat = [x for lat in latencies for x in lat]
    return {
        "rps": len(flat) / wall,
        "p50_ms": 1e3 * percentile(flat, 0.50),
        "p99_ms": 1e3 * percentile(flat, 0.99),
    }


def measure_post(host: str, port: int, body: Any, count: int) -> dict[str, float]:
    client = Client(host, port)
    times = []
    ids = []
    for i in range(count):
        t0 = time.perf_counter()
        status, headers, data = client.request("POST", "/plans", {**body, "seed": 10_000 + i})
        times.append(time.perf_counter() - t0)
        assert status == 202 and headers.get("location"), (status, data[:200])
        ids.append(json.loads(data)["id"])
    for plan_id in ids:  # do not leave a long queue behind
        client.request("POST", f"/plans/{plan_id}/cancel")
    return {"p50_ms": 1e3 * statistics.median(times), "p99_ms": 1e3 * percentile(times, 0.99)}


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--runs", type=int, default=5)
    parser.add_argument("--requests", type=int, default=3000, help="GETs per run")
    parser.add_argument("--clients", type=int, default=4, help="client threads")
    parser.add_argument("--posts", type=int, default=40, help="POSTs per run")
    args = parser.parse_args()
    load = " ".join(f"{x:.2f}" for x in os.getloadavg())
    start = json.loads((EXAMPLES / "start.json").read_text())
    goal = json.loads((EXAMPLES / "goal.json").read_text())
    with tempfile.TemporaryDirectory() as tmp:
        proc, host, port = start_server(Path(tmp) / "bench.sqlite3")
        try:
            client = Client(host, port)
            first = client.json("POST", "/plans", {"start": start, "goal": goal})
            while client.json("GET", f"/plans/{first['id']}")["status"] in ("queued", "running"):
                time.sleep(0.1)
            busy = KeepBusy(host, port, start, goal)
            busy.start()
            time.sleep(1.0)
            gets = [
                measure_get(host, port, first["id"], args.requests, args.clients)
                for _ in range(args.runs)
            ]
            live = [  # the latest submitted plan: queued or running, read from the store
                measure_get(host, port, lambda: busy.submitted[-1], args.requests, args.clients)
                for _ in range(args.runs)
            ]
            busy.stop.set()
            busy.join()
            for plan_id in busy.submitted:
                client.request("POST", f"/plans/{plan_id}/cancel")
            posts = [
                measure_post(host, port, {"start": start, "goal": goal}, args.posts)
                for _ in range(args.runs)
            ]
        finally:
            proc.terminate()
            proc.wait(timeout=30)
    busy_share = sum(busy.busy_samples) / max(1, len(busy.busy_samples))
    print(f"machine: {_cpu()}, {os.cpu_count()} cores; {args.runs} runs; load {load}")
    samples = len(busy.busy_samples)
    print(f"planning worker busy in {100 * busy_share:.0f}% of {samples} samples (GET runs)")
    table = (
        ("GET finished plan", gets),
        ("GET queued/running", live),
        ("POST /plans", posts),
    )
    for name, runs in table:
        for key in runs[0]:
            values = [r[key] for r in runs]
            shown = ", ".join(f"{v:.1f}" for v in values)
            print(f"{name:19s} {key:7s} median {statistics.median(values):8.1f}   runs: {shown}")
    return 0


def _cpu() -> str:
    try:
        for line in Path("/proc/cpuinfo").read_text().splitlines():
            if line.startswith("model name"):
                return line.split(":", 1)[1].strip()
    except OSError:
        pass
    return "unknown CPU"


if __name__ == "__main__":
    sys.exit(main())
