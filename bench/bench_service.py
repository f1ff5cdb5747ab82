"""Service figures: every GET route and POST /plans under 50 concurrent keep-alive
clients on loopback, beside a hello-world FastAPI app measured in the same run.

Starts ``modur serve`` (the product: the real planner, simulated modules, a temporary
database) and a one-route FastAPI app on the same uvicorn, both on free loopback
ports. Prepares a stored configuration, a succeeded plan of the paper's transition and
its execution on the simulated modules, then, for each route in turn, keeps
``--clients`` HTTP/1.1 connections busy (an asyncio client in this process, so the
client costs the same for every route) and records every request's latency. The
planning worker is left busy with the queue POST /plans builds up. Prints the median
of ``--runs`` runs of each figure, every run, and the load average before and after.

    .venv/bin/python bench/bench_service.py [--runs 3] [--requests 3000] [--clients 50]
"""

from __future__ import annotations

import argparse
import asyncio
import json
import os
import statistics
import subprocess
import sys
import tempfile
import time
from collections.abc import Callable
from pathlib import Path
from typing import Any

ROOT = Path(__file__).resolve().parent.parent
EXAMPLES = ROOT / "examples" / "paper_transition"
MODUR = Path(sys.executable).with_name("modur")
JSON_HEADERS = {"content-type": "application/json"}
HELLO = """
import socket, sys
import uvicorn
from fastapi import FastAPI
app = FastAPI()
@app.get("/")
async def hello() -> dict[str, str]:
    return {"hello": "world"}
sock = socket.socket(socket.AF_INET, socket.SOCK_STREAM, socket.IPPROTO_TCP)
sock.bind(("127.0.0.1", 0)); sock.listen(2048)
print(f"listening on http://127.0.0.1:{sock.getsockname()[1]}", flush=True)
uvicorn.Server(uvicorn.Config(app, log_level="warning", access_log=False)).run(sockets=[sock])
"""


class Connection:
    """One keep-alive HTTP/1.1 connection (asyncio streams)."""

    def __init__(self, port: int) -> None:
        self.port = port
        self.reader: asyncio.StreamReader | None = None
        self.writer: asyncio.StreamWriter | None = None

    async def request(
        self, method: str, path: str, body: Any = None
    ) -> tuple[int, dict[str, str], bytes]:
        if self.writer is None:
            self.reader, self.writer = await asyncio.open_connection("127.0.0.1", self.port)
        assert self.reader is not None
        data = b"" if body is None else json.dumps(body).encode()
        head = f"{method} {path} HTTP/1.1\r\nhost: 127.0.0.1\r\ncontent-length: {len(data)}\r\n"
        if method == "POST":
            head += "content-type: application/json\r\n"
        self.writer.write(head.encode() + b"\r\n" + data)
        status_line = await self.reader.readline()
        headers: dict[str, str] = {}
        while (line := await self.reader.readline()) not in (b"\r\n", b""):
            name, _, value = line.decode("latin-1").partition(":")
            headers[name.strip().lower()] = value.strip()
        content = await self.reader.readexactly(int(headers.get("content-length", "0")))
        return int(status_line.split()[1]), headers, content

    async def json(self, method: str, path: str, body: Any = None) -> Any:
        return json.loads((await self.request(method, path, body))[2])

    def close(self) -> None:
        if self.writer is not None:
            self.writer.close()


def start(command: list[str]) -> tuple[subprocess.Popen[str], int]:
    proc = subprocess.Popen(command, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
    assert proc.stdout is not None
    line = proc.stdout.readline()
    if "listening on" not in line:
        proc.kill()
        raise SystemExit(f"{command[0]} did not start: {line!r} {proc.stderr.read()!r}")  # type: ignore[union-attr]
    return proc, int(line.split("listening on http://", 1)[1].split()[0].rsplit(":", 1)[1])


def percentile(values: list[float], q: float) -> float:
    ordered = sorted(values)
    return ordered[min(len(ordered) - 1, round(q * (len(ordered) - 1)))]


async def load(
    port: int,
    method: str,
    path: Callable[[int], str],
    body: Callable[[int], Any],
    requests: int,
    clients: int,
    expect: int,
) -> tuple[dict[str, float], list[bytes]]:
    """``requests`` requests over ``clients`` connections: requests/s, p50, p99."""
    connections = [Connection(port) for _ in range(clients)]
    await asyncio.gather(*(c.request("GET", "/health") for c in connections))  # connect first
    latencies: list[float] = []
    bodies: list[bytes] = []
    counter = iter(range(requests))

    async def work(conn: Connection) -> None:
        for i in counter:
            t0 = time.perf_counter()
            status, _, content = await conn.request(method, path(i), body(i))
            latencies.append(time.perf_counter() - t0)
            assert status == expect, (status, content[:300])
            if method == "POST":
                bodies.append(content)

    t0 = time.perf_counter()
    await asyncio.gather(*(work(c) for c in connections))
    wall = time.perf_counter() - t0
    for c in connections:
        c.close()
    figures = {
        "rps": len(latencies) / wall,
        "p50_ms": 1e3 * percentile(latencies, 0.50),
        "p99_ms": 1e3 * percentile(latencies, 0.99),
    }
    return figures, bodies


async def prepare(port: int) -> dict[str, str]:
    """A stored configuration, a succeeded plan and a finished execution of it."""
    conn = Connection(port)
    start_doc = json.loads((EXAMPLES / "start.json").read_text())
    goal_doc = json.loads((EXAMPLES / "goal.json").read_text())
    config = await conn.json("POST", "/configurations", start_doc)
    plan = await conn.json("POST", "/plans", {"start": start_doc, "goal": goal_doc, "seed": 1})
    while plan["status"] in ("queued", "running"):
        await asyncio.sleep(0.2)
        plan = await conn.json("GET", f"/plans/{plan['id']}")
    assert plan["status"] == "succeeded", plan["error"]
    execution = await conn.json("POST", "/executions", {"plan_id": plan["id"]})
    assert "id" in execution, execution  # a problem: the robot refused (say why)
    while execution["status"] in ("queued", "running"):
        await asyncio.sleep(0.2)
        execution = await conn.json("GET", f"/executions/{execution['id']}")
    for route in ("replay", "preview"):  # computed on first request, kept
        await conn.request("GET", f"/plans/{plan['id']}/{route}")
    conn.close()
    return {"config": config["id"], "plan": plan["id"], "execution": execution["id"]}


async def run(
    args: argparse.Namespace, modur: int, hello: int
) -> dict[str, list[dict[str, float]]]:
    ids = await prepare(modur)
    start_doc = json.loads((EXAMPLES / "start.json").read_text())
    goal_doc = json.loads((EXAMPLES / "goal.json").read_text())
    routes: list[tuple[str, int, str]] = [
        ("hello world (baseline)", hello, "/"),
        ("GET /health", modur, "/health"),
        ("GET /robot", modur, "/robot"),
        ("GET /configurations/{id}", modur, f"/configurations/{ids['config']}"),
        ("GET /plans/{id}", modur, f"/plans/{ids['plan']}"),
        ("GET /plans/{id}/replay", modur, f"/plans/{ids['plan']}/replay"),
        ("GET /plans/{id}/preview", modur, f"/plans/{ids['plan']}/preview"),
        ("GET /executions/{id}", modur, f"/executions/{ids['execution']}"),
        ("GET /openapi.json", modur, "/openapi.json"),
    ]
    results: dict[str, list[dict[str, float]]] = {name: [] for name, _, _ in routes}
    results["POST /plans"] = []
    accepted: list[str] = []
    for _ in range(args.runs):
        for name, port, path in routes:
            figures, _ = await load(
                port, "GET", lambda i, p=path: p, lambda i: None, args.requests, args.clients, 200
            )
            results[name].append(figures)
        figures, bodies = await load(
            modur,
            "POST",
            lambda i: "/plans",
            lambda i: {"start": start_doc, "goal": goal_doc, "seed": 1000 + i},
            args.posts,
            args.clients,
            202,
        )
        results["POST /plans"].append(figures)
        accepted += [json.loads(b)["id"] for b in bodies]
        conn = Connection(modur)  # the queue would keep the worker busy for hours
        for plan_id in accepted:
            await conn.request("POST", f"/plans/{plan_id}/cancel")
        accepted.clear()
        conn.close()
    return results


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--runs", type=int, default=3)
    parser.add_argument("--requests", type=int, default=3000, help="GETs per route and run")
    parser.add_argument("--posts", type=int, default=1000, help="POST /plans per run")
    parser.add_argument("--clients", type=int, default=50, help="concurrent connections")
    args = parser.parse_args()
    load_before = " ".join(f"{x:.2f}" for x in os.getloadavg())
    with tempfile.TemporaryDirectory() as tmp:
        modur_proc, modur = start([str(MODUR), "serve", "--port", "0", "--db", f"{tmp}/b.sqlite3"])
        hello_proc, hello = start([sys.executable, "-c", HELLO])
        try:
            results = asyncio.run(run(args, modur, hello))
        finally:
            for proc in (modur_proc, hello_proc):
                proc.terminate()
                proc.wait(timeout=30)
    load_after = " ".join(f"{x:.2f}" for x in os.getloadavg())
    print(f"machine: {_cpu()}, {os.cpu_count()} cores; {args.runs} runs; {args.clients} clients")
    print(f"load average before {load_before}, after {load_after}")
    baseline = statistics.median(r["rps"] for r in results["hello world (baseline)"])
    print(
        f"{'route':28s} {'req/s':>8s} {'ratio':>6s} {'p50 ms':>7s} {'p99 ms':>7s}   p99 of each run"
    )
    for name, runs in results.items():
        rps = statistics.median(r["rps"] for r in runs)
        p50 = statistics.median(r["p50_ms"] for r in runs)
        p99 = statistics.median(r["p99_ms"] for r in runs)
        each = ", ".join(f"{r['p99_ms']:.1f}" for r in runs)
        print(f"{name:28s} {rps:8.0f} {rps / baseline:6.2f} {p50:7.1f} {p99:7.1f}   {each}")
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
