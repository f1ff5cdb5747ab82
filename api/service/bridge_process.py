"""The bridge in a process of its own, so that no load on the service can delay it.

:class:`BridgeProcess` is the service's :class:`~api.service.robot.RobotBackend`: it
starts one child process (``spawn``) that opens every link, hosts the simulated
modules, keeps the dead-men fed and runs the executions
(:class:`~api.service.bridge_robot.BridgeRobot`, built there by
:func:`~api.service.bridge_robot.build_bridge`). The two talk over a pipe: the
service sends requests, the bridge answers each and streams an execution's journal
entries as they are made. An abort or an emergency stop is handled by the bridge
while an execution runs. If the bridge process ends, every request fails with a
:class:`~topology.errors.BridgeError` that says so.
"""

from __future__ import annotations

import contextlib
import itertools
import logging
import multiprocessing
import os
import pickle
import queue
import threading
from collections.abc import Callable
from multiprocessing.connection import Connection
from typing import Any

from api.service.bridge_robot import BridgeSpec, build_bridge
from api.service.robot import ExecutionOutcome, ModuleReading, RobotKind
from topology.errors import BridgeError

__all__ = ["BridgeProcess", "serve_bridge"]

_log = logging.getLogger("modur.service.bridge")
_START_TIMEOUT_S = 120.0


def _portable(exc: BaseException) -> BaseException:
    """The exception itself if it survives the pipe, else a BridgeError with its text."""
    try:
        pickle.loads(pickle.dumps(exc))
        return exc
    except Exception:
        return BridgeError(f"{type(exc).__name__}: {exc}")


# ------------------------------------------------------------- child side
def serve_bridge(conn: Connection, spec: BridgeSpec) -> None:
    """The bridge process: build the robot, then answer requests until ``close``."""
    send_lock = threading.Lock()

    def send(*message: Any) -> None:
        with send_lock:
            conn.send(message)

    try:
        robot = build_bridge(spec)
    except BaseException as exc:
        send("failed", _portable(exc))
        return
    send("ready", robot.kind, robot.module_ids)
    aborts: dict[int, threading.Event] = {}

    def run(req: int, verb: str, args: tuple[Any, ...]) -> None:
        try:
            if verb == "read":
                value: Any = robot.read()
            elif verb == "estop":
                value = robot.estop()
            elif verb == "clear_faults":
                value = robot.clear_faults(args[0])
            else:
                abort = aborts.setdefault(req, threading.Event())
                value = robot.execute(
                    args[0],
                    on_step=lambda entry: send(req, "event", entry),
                    should_abort=abort.is_set,
                    record_to=args[1] if len(args) > 1 else None,
                    resume=args[2] if len(args) > 2 else None,
                )
                aborts.pop(req, None)
            send(req, "ok", value)
        except BaseException as exc:
            send(req, "error", _portable(exc))

    try:
        while True:
            try:
                req, verb, *args = conn.recv()
            except (EOFError, OSError):
                break  # the service went away: close below
            if verb == "close":
                break
            if verb == "abort":
                aborts.setdefault(args[0], threading.Event()).set()
                continue
            threading.Thread(target=run, args=(req, verb, tuple(args)), daemon=True).start()
    finally:
        robot.close()
        with contextlib.suppress(OSError):
            send("closed")
            conn.close()
    # Ports released and simulated modules stopped: nothing is left to tidy, and an
    # interpreter's teardown on a busy machine takes seconds the service waits for.
    os._exit(0)


# ------------------------------------------------------------ parent side
class BridgeProcess:
    """The robot, reached through the bridge's own process."""

    def __init__(self, spec: BridgeSpec) -> None:
        ctx = multiprocessing.get_context("spawn")
        self._conn, child = ctx.Pipe()
        self._process = ctx.Process(
            target=serve_bridge, args=(child, spec), name="modur-bridge", daemon=True
        )
        self._process.start()
        child.close()
        if not self._conn.poll(_START_TIMEOUT_S):
            self._process.kill()
            raise BridgeError(f"the bridge process did not start within {_START_TIMEOUT_S:.0f} s")
        try:
            first = self._conn.recv()
        except (EOFError, OSError) as exc:
            self._process.join(timeout=5)
            raise BridgeError(
                f"the bridge process ended before it was ready (exit code {self._process.exitcode})"
            ) from exc
        if first[0] != "ready":
            self._process.join(timeout=5)
            raise first[1]
        self._kind: RobotKind = first[1]
        self._module_ids: tuple[str, ...] = tuple(first[2])
        self._ids = itertools.count(1)
        self._send_lock = threading.Lock()
        self._waiting: dict[int, queue.Queue[tuple[str, Any]]] = {}
        self._waiting_lock = threading.Lock()
        self._gone: str | None = None
        self._reader = threading.Thread(target=self._read, name="modur-bridge-pipe", daemon=True)
        self._reader.start()

    @property
    def kind(self) -> RobotKind:
        return self._kind

    @property
    def module_ids(self) -> tuple[str, ...]:
        return self._module_ids

    @property
    def pid(self) -> int | None:
        """The bridge process's id."""
        return self._process.pid

    def _read(self) -> None:
        while True:
            try:
                message = self._conn.recv()
            except (EOFError, OSError):
                break
            if message[0] == "closed":
                break
            req, kind, value = message
            with self._waiting_lock:
                box = self._waiting.get(req)
            if box is not None:
                box.put((kind, value))
        self._gone = "the bridge process ended"
        with self._waiting_lock:
            for box in self._waiting.values():
                box.put(("error", BridgeError(self._gone)))

    def _request(self, verb: str, *args: Any) -> tuple[int, queue.Queue[tuple[str, Any]]]:
        if self._gone is not None:
            raise BridgeError(self._gone)
        req = next(self._ids)
        box: queue.Queue[tuple[str, Any]] = queue.Queue()
        with self._waiting_lock:
            self._waiting[req] = box
        self._send(req, verb, *args)
        return req, box

    def _send(self, *message: Any) -> None:
        try:
            with self._send_lock:
                self._conn.send(message)
        except (OSError, ValueError) as exc:
            raise BridgeError(f"the bridge process cannot be reached: {exc}") from exc

    def _finish(self, req: int, kind: str, value: Any) -> Any:
        with self._waiting_lock:
            self._waiting.pop(req, None)
        if kind == "error":
            raise value
        return value

    def _call(self, verb: str, *args: Any) -> Any:
        req, box = self._request(verb, *args)
        kind, value = box.get()
        return self._finish(req, kind, value)

    def read(self) -> dict[str, ModuleReading]:
        result: dict[str, ModuleReading] = self._call("read")
        return result

    def estop(self) -> dict[str, str | None]:
        result: dict[str, str | None] = self._call("estop")
        return result

    def clear_faults(self, modules: list[str] | None = None) -> dict[str, dict[str, Any]]:
        result: dict[str, dict[str, Any]] = self._call("clear_faults", modules)
        return result

    def execute(
        self,
        plan: dict[str, Any],
        *,
        on_step: Callable[[dict[str, Any]], None],
        should_abort: Callable[[], bool],
        record_to: str | None = None,
        resume: dict[str, Any] | None = None,
    ) -> ExecutionOutcome:
        """As :meth:`~api.service.bridge_robot.BridgeRobot.execute`; the journal
        entries arrive as they are made (the recording is written by the bridge's
        process, where the readings are)."""
        req, box = self._request("execute", plan, record_to, resume)
        aborted = False
        while True:
            try:
                kind, value = box.get(timeout=0.02)
            except queue.Empty:
                if not aborted and should_abort():
                    aborted = True
                    self._send(0, "abort", req)
                continue
            if kind == "event":
                on_step(value)
                continue
            outcome: ExecutionOutcome = self._finish(req, kind, value)
            return outcome

    def close(self) -> None:
        with contextlib.suppress(BridgeError):
            self._send(0, "close")
        self._reader.join(timeout=10)  # until "closed": every port released
        self._process.join(timeout=2)
        if self._process.is_alive():
            _log.warning("the bridge process did not end; terminating it")
            self._process.terminate()
            self._process.join(timeout=5)
        self._conn.close()
