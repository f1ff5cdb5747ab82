"""Hosting simulated modules on pseudo-terminal pairs and TCP sockets.

One thread moves the bytes for every simulated module of a :class:`SimServer`; the
engines (:class:`hw_bridge.sim.engine.SimEngine`) never see a file descriptor.
Opening a module's pty slave (or connecting to its TCP port) resets the simulated
Mega like the DTR line of a real one.
"""

from __future__ import annotations

import contextlib
import os
import select
import socket
import termios
import threading
import time
import tty
from collections.abc import Callable, Iterator
from dataclasses import dataclass
from typing import TypeVar

from ..codes import ResetCause
from .engine import TICK_S, SimEngine

__all__ = ["STARVED_S", "SimModule", "SimServer"]

_T = TypeVar("_T")

STARVED_S = 0.1
"""A longer gap between two polls is time the simulated modules did not run (s)."""


@dataclass
class SimModule:
    """One hosted module: its engine and where the host reaches it."""

    engine: SimEngine
    port: str | None = None  # pty slave path
    tcp_port: int | None = None
    _master: int | None = None
    _slave_open: bool = False
    _listener: socket.socket | None = None
    _client: socket.socket | None = None
    trickle: bool = False
    """Write replies one byte per system call (a fault-suite knob)."""
    auto_reset: bool = True
    """Opening the port resets the module (a Mega's DTR); False: a board without
    auto-reset, whose latched faults survive the host reconnecting."""

    @property
    def tcp_url(self) -> str | None:
        """The pyserial URL of the module's TCP port, if it has one."""
        return None if self.tcp_port is None else f"socket://127.0.0.1:{self.tcp_port}"


class SimServer:
    """Simulated modules served in real time by one background thread.

    Use as a context manager, or call :meth:`start` and :meth:`stop`. Engine state is
    changed only under :meth:`locked` (the fault knobs, reboot, vanish).
    """

    def __init__(self) -> None:
        self.modules: dict[str, SimModule] = {}
        self._lock = threading.RLock()
        self._stop = threading.Event()
        self._thread: threading.Thread | None = None
        self._t0 = time.monotonic()
        self.errors: list[str] = []
        self.max_gap_s = 0.0  # longest time between two polls of the devices
        self.starved_s = 0.0
        """Wall-clock time the modules' clocks did not run: gaps longer than STARVED_S."""

    def now(self) -> float:
        """The device clock (s) shared by every hosted engine: the wall clock, less the
        time this server's thread was starved (``starved_s``)."""
        return time.monotonic() - self._t0

    # ------------------------------------------------------------ hosting
    def add(self, engine: SimEngine, *, pty: bool = True, tcp_port: int | None = None) -> SimModule:
        """Host ``engine`` on a new pty pair and/or a TCP port (0 picks a free one)."""
        module = SimModule(engine)
        with self._lock:
            if pty:
                self._open_pty(module)
            if tcp_port is not None:
                listener = socket.create_server(("127.0.0.1", tcp_port))
                listener.setblocking(False)
                module._listener = listener
                module.tcp_port = listener.getsockname()[1]
            self.modules[engine.module_id] = module
        return module

    def _open_pty(self, module: SimModule) -> None:
        master, slave = os.openpty()
        tty.setraw(slave)
        module.port = os.ttyname(slave)
        os.close(slave)  # the host opens it by name; its open is the "DTR reset"
        os.set_blocking(master, False)
        module._master = master
        module._slave_open = False

    def vanish(self, module_id: str) -> None:
        """The port disappears (USB unplugged): the pty pair or TCP socket closes."""
        with self._lock:
            module = self.modules[module_id]
            if module._master is not None:
                os.close(module._master)
                module._master = None
                module.port = None
            for sock in (module._client, module._listener):
                if sock is not None:
                    sock.close()
            module._client = module._listener = None

    def replug(self, module_id: str) -> SimModule:
        """The module comes back on a new pty (a power cycle: cause power-on)."""
        with self._lock:
            module = self.modules[module_id]
            self._open_pty(module)
            module.engine.reset(ResetCause.POWER_ON, self.now())
            return module

    @contextlib.contextmanager
    def locked(self) -> Iterator[None]:
        with self._lock:
            yield

    def call(self, fn: Callable[[], _T]) -> _T:
        with self._lock:
            return fn()

    # ------------------------------------------------------------- thread
    def start(self) -> SimServer:
        self._thread = threading.Thread(target=self._run, name="modur-sim", daemon=True)
        self._thread.start()
        return self

    def stop(self) -> None:
        self._stop.set()
        if self._thread is not None:
            self._thread.join(timeout=2.0)
        with self._lock:
            for module_id in list(self.modules):
                self.vanish(module_id)

    def __enter__(self) -> SimServer:
        return self.start()

    def __exit__(self, *exc: object) -> None:
        self.stop()

    def _run(self) -> None:
        last_poll = self.now()
        while not self._stop.is_set():
            with self._lock:
                readers = self._readers()
            if readers:
                try:
                    ready, _, _ = select.select(list(readers), [], [], TICK_S)
                except (OSError, ValueError):
                    ready = []  # a descriptor closed under us by vanish()
            else:
                ready = []
                time.sleep(TICK_S)
            with self._lock:
                now = self.now()
                gap = now - last_poll
                self.max_gap_s = max(self.max_gap_s, gap)
                if gap > STARVED_S:
                    # This thread was starved (a busy machine, a paused process): the
                    # simulated modules did not run meanwhile, and their clocks resume
                    # where they stopped, like a starved simavr harness's. Catching up
                    # would have them live through the gap at once, with every byte the
                    # host sent meanwhile stamped at its start: a silence that did not
                    # happen, long enough to trip their dead-men.
                    self._t0 += gap - TICK_S
                    self.starved_s += gap - TICK_S
                    now = self.now()
                # Bytes found after a shorter gap count as received just after the
                # previous poll, as a real UART interrupt would have taken them.
                arrival = min(now, last_poll + TICK_S)
                last_poll = now
                for key in ready:
                    module = readers.get(key)
                    if module is not None and module.engine.module_id in self.modules:
                        self._service_read(module, key, arrival)
                for module in self.modules.values():
                    self._check_open(module, now)
                    self._write(module, module.engine.poll(now))

    def _readers(self) -> dict[int | socket.socket, SimModule]:
        readers: dict[int | socket.socket, SimModule] = {}
        for module in self.modules.values():
            if module._master is not None and module._slave_open:
                readers[module._master] = module
            if module._listener is not None:
                readers[module._listener] = module
            if module._client is not None:
                readers[module._client] = module
        return readers

    def _check_open(self, module: SimModule, now: float) -> None:
        if module._master is None:
            return
        poller = select.poll()
        poller.register(module._master, select.POLLIN)
        hung_up = any(ev & select.POLLHUP for _, ev in poller.poll(0))
        if module._slave_open and hung_up:
            module._slave_open = False
        elif not module._slave_open and not hung_up:
            module._slave_open = True
            with contextlib.suppress(termios.error):
                termios.tcflush(module._master, termios.TCIOFLUSH)
            if module.auto_reset:
                module.engine.reset(ResetCause.EXTERNAL, now)

    def _service_read(self, module: SimModule, key: int | socket.socket, now: float) -> None:
        if key is module._listener:
            assert module._listener is not None
            client, _ = module._listener.accept()
            if module._client is not None:
                client.close()  # one host at a time, like a serial port
                return
            client.setblocking(False)
            client.setsockopt(socket.IPPROTO_TCP, socket.TCP_NODELAY, 1)
            module._client = client
            if module.auto_reset:
                module.engine.reset(ResetCause.EXTERNAL, now)
            return
        data = self._read(module, key)
        if data:
            self._write(module, module.engine.feed(data, now))

    def _read(self, module: SimModule, key: int | socket.socket) -> bytes:
        try:
            if isinstance(key, socket.socket):
                data = key.recv(4096)
                if not data:
                    key.close()
                    module._client = None
                return data
            return os.read(key, 4096)
        except BlockingIOError:
            return b""
        except OSError:
            if isinstance(key, socket.socket):
                key.close()
                module._client = None
            return b""

    def _write(self, module: SimModule, data: bytes) -> None:
        if not data:
            return
        try:
            chunks = [data[i : i + 1] for i in range(len(data))] if module.trickle else [data]
            for chunk in chunks:
                if module._client is not None:
                    module._client.sendall(chunk)
                elif module._master is not None and module._slave_open:
                    os.write(module._master, chunk)
        except OSError as exc:
            self.errors.append(f"{module.engine.module_id}: write failed: {exc}")
