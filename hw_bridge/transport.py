"""Byte transports under a link, and the clocks the control loops run on.

:class:`SerialTransport` owns a pyserial port (a device path, a pseudo-terminal, or
a ``socket://`` URL); :class:`LoopbackTransport` feeds an in-process simulated
engine on a :class:`VirtualClock`, so long experiments run faster than real time
over the very same protocol bytes. Serial exceptions become :class:`LinkError` here.
"""

from __future__ import annotations

import contextlib
import select
import threading
import time
from typing import Any, Protocol

import serial

from topology.errors import LinkError

from .codes import ResetCause
from .sim.engine import TICK_S, SimEngine

__all__ = [
    "BAUDRATE",
    "Clock",
    "LoopbackTransport",
    "RealClock",
    "SerialTransport",
    "Transport",
    "VirtualClock",
]

BAUDRATE = 250_000
# What pyserial raises when the device disappears under an open port.
_PORT_ERRORS = (serial.SerialException, OSError, ValueError, AttributeError, TypeError)


class Clock(Protocol):
    def now(self) -> float:
        """Seconds, monotonic."""

    def sleep(self, seconds: float) -> None:
        """Wait (or advance virtual time) ``seconds``."""


class RealClock:
    def now(self) -> float:
        return time.monotonic()

    def sleep(self, seconds: float) -> None:
        if seconds > 0:
            time.sleep(seconds)


class VirtualClock:
    """Simulated time that moves only when someone sleeps or waits."""

    def __init__(self, start: float = 0.0) -> None:
        self._now = start

    def now(self) -> float:
        return self._now

    def sleep(self, seconds: float) -> None:
        if seconds > 0:
            self._now += seconds


class Transport(Protocol):
    name: str

    def write(self, data: bytes) -> None:
        """Send bytes. Raises LinkError."""

    def read(self, timeout_s: float) -> bytes:
        """Bytes that arrive within ``timeout_s`` (b"" if none). Raises LinkError."""

    def close(self) -> None: ...


class SerialTransport:
    """A pyserial port opened exclusively (except ``socket://``, which has no lock)."""

    def __init__(self, url: str, *, baudrate: int = BAUDRATE) -> None:
        self.name = url
        exclusive = None if url.startswith(("socket://", "loop://")) else True
        try:
            self._port = serial.serial_for_url(
                url, baudrate=baudrate, timeout=0.0, exclusive=exclusive
            )
        except (serial.SerialException, OSError, ValueError) as exc:
            raise LinkError(f"{url}: cannot open port: {exc}") from exc
        self._closed = threading.Event()
        self._write_lock = threading.Lock()  # an emergency STOP may come from any thread

    def write(self, data: bytes) -> None:
        try:
            with self._write_lock:
                self._port.write(data)
        except _PORT_ERRORS as exc:
            raise LinkError(f"{self.name}: port vanished while writing: {exc}") from exc

    def read(self, timeout_s: float) -> bytes:
        # Wait with select on the descriptor: setting pyserial's timeout would
        # reconfigure the port (termios calls) on every read.
        try:
            port: Any = self._port
            fd = port.fileno() if hasattr(port, "fd") else port._socket
            ready, _, _ = select.select([fd], [], [], max(timeout_s, 0.0))
            if not ready:
                return b""
            data = self._port.read(max(self._port.in_waiting, 1))
            if not data and not hasattr(self._port, "fd"):
                raise LinkError(f"{self.name}: the connection closed")
            return bytes(data)
        except _PORT_ERRORS as exc:
            raise LinkError(f"{self.name}: port vanished while reading: {exc}") from exc

    def close(self) -> None:
        if not self._closed.is_set():
            self._closed.set()
            with contextlib.suppress(serial.SerialException, OSError):
                self._port.close()


class LoopbackTransport:
    """An in-process simulated module on a virtual clock.

    Writing hands the bytes to the engine at the clock's time plus half the
    round-trip latency; reading advances the clock tick by tick until bytes are due.
    """

    def __init__(
        self, engine: SimEngine, clock: VirtualClock, *, latency_s: float = 0.0005
    ) -> None:
        self.name = f"loopback:{engine.module_id}"
        self.engine = engine
        self.clock = clock
        self.latency_s = latency_s
        self._inbox = bytearray()
        self.closed = False
        engine.reset(ResetCause.EXTERNAL, clock.now())  # opening resets it

    def write(self, data: bytes) -> None:
        if self.closed:
            raise LinkError(f"{self.name}: closed")
        self.clock.sleep(self.latency_s / 2)
        self._inbox += self.engine.feed(data, self.clock.now())

    def read(self, timeout_s: float) -> bytes:
        if self.closed:
            raise LinkError(f"{self.name}: closed")
        deadline = self.clock.now() + timeout_s
        while True:
            self._inbox += self.engine.poll(self.clock.now())
            if self._inbox:
                self.clock.sleep(self.latency_s / 2)
                data = bytes(self._inbox)
                self._inbox.clear()
                return data
            if self.clock.now() >= deadline:
                return b""
            self.clock.sleep(min(TICK_S, max(deadline - self.clock.now(), 1e-6)))

    def close(self) -> None:
        self.closed = True
