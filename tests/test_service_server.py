"""The service as a real uvicorn process on a free loopback port, driven with httpx.

Includes the durability test: ``kill -9`` in the middle of a planning job and an
execution, then a restart on the same database file.
"""

from __future__ import annotations

import contextlib
import json
import select
import signal
import socket
import subprocess
import sys
import threading
import time
from collections.abc import Iterator
from pathlib import Path
from typing import Any

import httpx
import pytest

from api.cli.main import main as modur_main
from tests.service_doubles import paper_start
from tests.service_fixtures import JSON, moved_goal, wait_final, wait_status
from tests.service_server import Server

ROOT = Path(__file__).resolve().parent.parent
TOKEN = "process-token-42"


@pytest.fixture
def servers() -> Iterator[list[Server]]:
    started: list[Server] = []
    yield started
    for server in started:
        if server.proc.poll() is None:
            server.stop(signal.SIGKILL)


def _plan(http: httpx.Client, **extra: Any) -> httpx.Response:
    return http.post("/plans", json={"start": paper_start(), "goal": moved_goal(), **extra})


def test_serves_plans_and_events_and_stops_cleanly(tmp_path: Path, servers: list[Server]) -> None:
    server = Server(tmp_path / "db.sqlite3", env={"MODUR_TOKEN": TOKEN})
    servers.append(server)
    assert server.http.get("/health").json()["status"] == "ok"
    assert server.http.post("/estop", headers=JSON).status_code == 401  # the token guards the robot
    r = server.http.post("/estop", headers={"Authorization": f"Bearer {TOKEN}", **JSON})
    assert r.status_code == 200 and r.json()["failed"] == {}
    r = _plan(server.http, max_expansions=30)
    assert r.status_code == 202
    events = []
    with server.http.stream("GET", r.headers["location"] + "/events", timeout=60.0) as stream:
        assert stream.headers["content-type"].startswith("text/event-stream")
        for line in stream.iter_lines():
            if line.startswith("event: "):
                events.append(line[7:])
            if line.startswith("data: ") and '"status":"succeeded"' in line:
                break
    assert events[0] == "status" and "progress" in events and events[-1] == "status"
    assert wait_final(server.http, r.headers["location"])["status"] == "succeeded"
    code, err = server.stop(signal.SIGTERM)
    assert code == 0, err
    assert "Traceback" not in err


def test_sigterm_ends_open_event_streams(tmp_path: Path, servers: list[Server]) -> None:
    server = Server(tmp_path / "db.sqlite3")
    servers.append(server)
    moving = wait_final(
        server.http,
        server.http.post("/plans", json={"start": paper_start(), "goal": moved_goal(20.0)}).headers[
            "location"
        ],
    )
    location = _plan(server.http, max_expansions=100_000).headers["location"]
    wait_status(server.http, location, "running")
    execution = server.http.post("/executions", json={"plan_id": moving["id"]})
    wait_status(server.http, execution.headers["location"], "running")
    ended = threading.Event()

    def listen() -> None:
        with httpx.stream("GET", server.url + location + "/events", timeout=30) as stream:
            for _ in stream.iter_lines():
                pass
        ended.set()

    thread = threading.Thread(target=listen, daemon=True)
    thread.start()
    time.sleep(0.5)
    started = time.monotonic()
    code, err = server.stop(signal.SIGTERM, timeout_s=15)
    assert code == 0, err
    assert time.monotonic() - started < 8.0
    assert ended.wait(5.0)  # the stream was ended, not cut by a timeout
    second = Server(tmp_path / "db.sqlite3")  # the plan was asked to stop, not failed
    servers.append(second)
    assert second.http.get(location).json()["status"] in ("queued", "running")
    stopped = second.http.get(execution.headers["location"]).json()
    # the stop interrupts it (on a starved machine the devices' dead-man may be first)
    assert stopped["status"] == "interrupted" and stopped["error"]["detail"]


def test_kill_9_loses_nothing_acknowledged(tmp_path: Path, servers: list[Server]) -> None:
    db = tmp_path / "db.sqlite3"
    first = Server(db, "--token-file", str(_token_file(tmp_path)))
    servers.append(first)
    http = first.http
    auth = {"Authorization": f"Bearer {TOKEN}", **JSON}
    config = http.post("/configurations", json=paper_start()).json()["id"]
    two_steps = wait_final(
        http,
        http.post("/plans", json={"start": paper_start(), "goal": moved_goal(20.0)}).headers[
            "location"
        ],
    )
    assert two_steps["status"] == "succeeded" and len(two_steps["plan"]["steps"]) == 2
    long_plan = _plan(http, max_expansions=100_000).headers["location"]
    wait_status(http, long_plan, "running")
    queued = _plan(http).headers["location"]
    keyed = http.post(
        "/plans",
        json={"start": paper_start(), "goal": moved_goal(), "seed": 5},
        headers={"Idempotency-Key": "before-the-crash"},
    )
    assert keyed.status_code == 202
    execution = http.post("/executions", json={"plan_id": two_steps["id"]}, headers=auth)
    assert execution.status_code == 202
    location = execution.headers["location"]
    deadline = time.monotonic() + 20
    while time.monotonic() < deadline:  # kill in the middle of the second step
        body = http.get(location).json()
        if body["steps_done"] == 1:
            break
        time.sleep(0.02)
    assert body["steps_done"] == 1 and body["status"] == "running"
    measured = http.get("/robot").json()["modules"]["M_C"]["slg_deg"]
    first.proc.send_signal(signal.SIGKILL)
    first.proc.wait(timeout=10)

    second = Server(db, "--token-file", str(_token_file(tmp_path)))
    servers.append(second)
    http = second.http
    assert http.get(f"/configurations/{config}").status_code == 200
    assert http.get(f"/plans/{two_steps['id']}").json()["plan"] == two_steps["plan"]
    again = http.get(long_plan).json()
    assert again["status"] in ("queued", "running") and again["attempts"] <= 2
    assert http.get(queued).json()["status"] == "queued"
    replayed = http.post(
        "/plans",
        json={"start": paper_start(), "goal": moved_goal(), "seed": 5},
        headers={"Idempotency-Key": "before-the-crash"},
    )
    assert replayed.status_code == 202 and replayed.json()["id"] == keyed.json()["id"]
    interrupted = http.get(location).json()
    assert interrupted["status"] == "interrupted"
    assert interrupted["last_confirmed_step"] == 0 and interrupted["steps_done"] == 1
    assert interrupted["error"]["code"] == "interrupted"
    assert "last confirmed step 0" in interrupted["error"]["detail"]
    assert [e["event"] for e in interrupted["journal"]].count("step_succeeded") == 1
    robot = http.get("/robot").json()
    # the simulated modules come back where the journal last saw them
    back = robot["modules"]["M_C"]["slg_deg"]
    assert max(abs(a - b) for a, b in zip(back, measured, strict=True)) < 12.0
    assert robot["configuration"] is not None
    # the long plan runs again and can still be cancelled; the queue moves on
    http.post(long_plan + "/cancel", headers=JSON)
    assert wait_final(http, long_plan)["status"] == "cancelled"
    assert wait_final(http, queued)["status"] == "succeeded"
    assert wait_final(http, f"/plans/{keyed.json()['id']}")["status"] == "succeeded"
    code, err = second.stop(signal.SIGTERM)
    assert code == 0, err


def _token_file(tmp_path: Path) -> Path:
    path = tmp_path / "token"
    path.write_text(TOKEN + "\n")
    path.chmod(0o600)
    return path


def test_serves_real_ports(tmp_path: Path, servers: list[Server]) -> None:
    """Modules on serial ports, as hardware would be: here ``modur hw sim`` in its own
    process, each on a pseudo-terminal."""
    sim = subprocess.Popen(
        [sys.executable, "-m", "api.cli.main", "hw", "sim", "--modules", "h1,h2"],
        cwd=ROOT,
        stdout=subprocess.PIPE,
        stderr=subprocess.DEVNULL,
        text=True,
    )
    try:
        assert sim.stdout is not None
        ports = json.loads(sim.stdout.readline())["ports"]
        flag = ",".join(f"{m}={p}" for m, p in ports.items())
        server = Server(tmp_path / "db.sqlite3", "--ports", flag)
        servers.append(server)
        health = server.http.get("/health").json()
        assert health["robot"] == "hardware" and health["modules"] == ["h1", "h2"]
        robot = server.http.get("/robot").json()
        assert robot["configuration"] is None and robot["topology_source"] == "unknown"
        for reading in robot["modules"].values():
            assert reading["ok"] and all(abs(a - 109.47) < 3.0 for a in reading["slg_deg"])
        stop = server.http.post("/estop", headers=JSON).json()
        assert stop["stopped"] == ["h1", "h2"] and stop["failed"] == {}
        code, err = server.stop(signal.SIGTERM)
        assert code == 0, err
    finally:
        sim.send_signal(signal.SIGINT)
        sim.wait(timeout=10)


def test_refuses_to_listen_beyond_loopback_without_a_token(
    monkeypatch: pytest.MonkeyPatch, capsys: pytest.CaptureFixture[str], tmp_path: Path
) -> None:
    monkeypatch.delenv("MODUR_TOKEN", raising=False)
    code = modur_main(["serve", "--host", "0.0.0.0", "--db", str(tmp_path / "x.sqlite3")])
    assert code == 2
    err = capsys.readouterr().err
    assert "refusing to listen beyond loopback without a token" in err
    assert not (tmp_path / "x.sqlite3").exists()


def test_a_start_up_failure_is_one_clear_line(tmp_path: Path) -> None:
    bad = tmp_path / "not-a-db.sqlite3"
    bad.write_bytes(b"these are not the pages of a database " * 200)
    proc = subprocess.run(
        [sys.executable, "-m", "api.cli.main", "serve", "--port", "0", "--db", str(bad)],
        cwd=ROOT,
        capture_output=True,
        text=True,
        timeout=60,
    )
    assert proc.returncode == 2
    assert "cannot start" in proc.stderr and "not a MODUR database" in proc.stderr
    assert "Traceback" not in proc.stderr


def test_serve_flags_are_checked(capsys: pytest.CaptureFixture[str], tmp_path: Path) -> None:
    assert modur_main(["serve", "--sim", "m1,,m2", "--db", str(tmp_path / "x")]) == 2
    assert "--sim: item 2" in capsys.readouterr().err
    assert modur_main(["serve", "--token-file", str(tmp_path / "none")]) == 2
    assert "--token-file" in capsys.readouterr().err


def _rss_kib(pid: int) -> int:
    for line in Path(f"/proc/{pid}/status").read_text().splitlines():
        if line.startswith("VmRSS:"):
            return int(line.split()[1])
    raise AssertionError("no VmRSS")


def _send_chunked(port: int, total_bytes: int) -> tuple[bytes, int, float]:
    """POST /plans with a chunked body of ``total_bytes``, reading the answer as soon as
    it comes: (the answer, bytes sent by then, seconds from passing 4 MiB to it)."""
    sock = socket.create_connection(("127.0.0.1", port), timeout=30)
    head = (
        "POST /plans HTTP/1.1\r\nHost: 127.0.0.1\r\nContent-Type: application/json\r\n"
        "Transfer-Encoding: chunked\r\n\r\n"
    )
    sock.sendall(head.encode())
    chunk = b"x" * 65536
    frame = f"{len(chunk):x}\r\n".encode() + chunk + b"\r\n"
    sent, passed_at, answer = 0, 0.0, b""
    try:
        while sent < total_bytes:
            readable, _, _ = select.select([sock], [], [], 0)
            if readable:
                break
            sock.sendall(frame)
            sent += len(chunk)
            if not passed_at and sent > 4 * 1024 * 1024:
                passed_at = time.monotonic()
        seconds = time.monotonic() - passed_at
        answer = _read_answer(sock)
    except (BrokenPipeError, ConnectionResetError):  # the server closed as it answered
        seconds = time.monotonic() - passed_at
        answer = _read_answer(sock)
    finally:
        sock.close()
    return answer, sent, seconds


def _read_answer(sock: socket.socket) -> bytes:
    """Everything the server sends until it closes the connection."""
    sock.settimeout(30)
    answer = b""
    with contextlib.suppress(ConnectionResetError):
        while chunk := sock.recv(65536):
            answer += chunk
    return answer


def test_an_oversize_chunked_body_is_refused_as_it_arrives(
    tmp_path: Path, servers: list[Server]
) -> None:
    server = Server(tmp_path / "db.sqlite3")
    servers.append(server)
    before = _rss_kib(server.proc.pid)
    answer, sent, seconds = _send_chunked(server.port, 200 * 1024 * 1024)
    assert answer.startswith(b"HTTP/1.1 413"), answer[:200]
    assert b'"code":"payload_too_large"' in answer
    assert sent < 64 * 1024 * 1024  # refused long before the client was done
    # within 1 s on an idle machine; the margin is for a loaded one
    assert seconds < 10.0, seconds
    assert _rss_kib(server.proc.pid) - before < 10 * 1024  # the body was never held
    assert server.http.get("/health").status_code == 200  # and the service goes on
