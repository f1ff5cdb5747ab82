"""One host-to-module link: session start, acknowledged commands, retransmission.

A :class:`Link` moves frames over a :class:`~hw_bridge.transport.Transport` with at
most one command outstanding (docs/protocol.md, section 3). ``send`` and ``collect``
are separate so a control loop can have one command in flight on every module's
link at once. Thread-safe: a keep-alive thread may ping while a loop is idle.
"""

from __future__ import annotations

import random
import threading
from collections import deque
from dataclasses import dataclass, field

from topology.errors import (
    BridgeError,
    DeviceFault,
    DeviceRebooted,
    LinkError,
    ProtocolError,
    VersionMismatch,
)

from .codes import Fault, MsgType, NackReason
from .framing import PROTOCOL_VERSION, Frame, FrameDecoder, encode_frame
from .messages import Ack, Event, Hello, Info, Message, Nack, Open, Ping, State, decode_message
from .transport import Clock, RealClock, Transport

__all__ = ["DEFAULT_LINK_SETTINGS", "Link", "LinkSettings", "LinkStats"]


@dataclass(frozen=True, kw_only=True)
class LinkSettings:
    """Timing of a link (docs/protocol.md, sections 3, 5, 6). Seconds."""

    ack_timeout_s: float = 0.100
    retries: int = 13
    """14 transmissions, 1.4 s, just inside the horizon: a busy host machine can stall
    that long, and the module tracks its queued setpoints (1.1 s ahead) meanwhile."""
    boot_timeout_s: float = 3.0
    keepalive_s: float = 0.100
    max_latency_s: float = 0.250
    """The link is too slow when the median of its last 10 replies takes longer (from
    each command's first transmission); one slow reply is a busy host, not a link."""


DEFAULT_LINK_SETTINGS = LinkSettings()


@dataclass
class LinkStats:
    """Counters, plus the (seq, type) of the last 10000 new commands sent."""

    commands: int = 0
    retransmissions: int = 0
    resyncs: int = 0
    stale_replies: int = 0
    events: list[Event] = field(default_factory=list)
    sent: deque[tuple[int, int]] = field(default_factory=lambda: deque(maxlen=10_000))
    latencies_s: deque[float] = field(default_factory=lambda: deque(maxlen=200))
    """Per reply: the time from the command's first transmission to its reply."""
    last_exchange: tuple[float, float] = (0.0, 0.0)
    """Host times of the last reply's transmission (the latest one) and receipt."""

    def latency_ms(self) -> float | None:
        """The median of the recent round trips, in ms (None before any reply)."""
        if not self.latencies_s:
            return None
        ordered = sorted(self.latencies_s)
        return 1000.0 * ordered[len(ordered) // 2]


@dataclass
class _Pending:
    seq: int
    wire: bytes
    type: int
    sent_at: float
    attempts: int = 1
    payload: bytes = b""
    first_sent_at: float = -1.0

    def __post_init__(self) -> None:
        if self.first_sent_at < 0:
            self.first_sent_at = self.sent_at


class Link:
    """A session with one module.

    Args:
        transport: the byte transport (already open).
        clock: real or virtual time.
        expect_id: refuse a device that reports another module id.
    """

    def __init__(
        self,
        transport: Transport,
        *,
        clock: Clock | None = None,
        settings: LinkSettings = DEFAULT_LINK_SETTINGS,
        expect_id: str | None = None,
    ) -> None:
        self.transport = transport
        self.clock: Clock = clock if clock is not None else RealClock()
        self.settings = settings
        self.expect_id = expect_id
        self.hello: Hello | None = None
        self.stats = LinkStats()
        self.faults = Fault.NONE
        self._decoder = FrameDecoder()
        self._seq = random.Random(transport.name).randrange(256)
        self._pending: _Pending | None = None
        self._replies: dict[int, Frame] = {}
        self._rebooted: Hello | None = None
        self._lock = threading.RLock()
        self._last_tx = self.clock.now()
        self._in_session = False
        self._keepalive: threading.Thread | None = None
        self._keepalive_stop = threading.Event()

    @property
    def module_id(self) -> str:
        if self.hello is None:
            raise LinkError(f"{self.transport.name}: no session yet")
        return self.hello.module_id

    @property
    def name(self) -> str:
        return self.hello.module_id if self.hello is not None else self.transport.name

    # ---------------------------------------------------------- session
    def open(self, *, wait_for_hello: bool = True) -> Hello:
        """Session start (docs/protocol.md, section 6): HELLO or INFO, then OPEN.

        Raises:
            LinkError: no HELLO and no INFO. VersionMismatch: another protocol.
            DeviceFault: the device reports another module id than expected.
        """
        with self._lock:
            self._in_session = False
            self._rebooted = None
            hello = self._wait_hello() if wait_for_hello else None
            info = self.request(Open())
            if not isinstance(info, Info):
                raise ProtocolError(f"{self.transport.name}: OPEN answered with {info!r}")
            self.hello = info if hello is None else hello
            if self.expect_id is not None and info.module_id != self.expect_id:
                raise DeviceFault(
                    f"{self.transport.name}: expected module {self.expect_id!r}, "
                    f"the device says it is {info.module_id!r}"
                )
            self._in_session = True
            return self.hello

    def _wait_hello(self) -> Hello | None:
        deadline = self.clock.now() + self.settings.boot_timeout_s
        while self.clock.now() < deadline:
            for frame in self._receive(min(0.05, deadline - self.clock.now())):
                message = self._decode(frame)
                if isinstance(message, Hello) and not isinstance(message, Info):
                    return message
        return None

    def stop_keepalive(self) -> None:
        if self._keepalive is not None:
            self._keepalive_stop.set()
            if self._keepalive is not threading.current_thread():
                self._keepalive.join(timeout=1.0)
            self._keepalive = None

    def close(self) -> None:
        self.stop_keepalive()
        self.transport.close()

    # --------------------------------------------------------- commands
    def send(self, message: Message) -> int:
        """Transmit a new command; returns its seq. One command at a time per link."""
        with self._lock:
            if self._pending is not None:
                raise LinkError(f"{self.name}: a command is still outstanding")
            self._seq = (self._seq + 1) & 0xFF
            frame = Frame(seq=self._seq, type=int(message.TYPE), payload=message.pack())
            wire = b"\x00" + encode_frame(frame)
            self._pending = _Pending(
                self._seq, wire, frame.type, self.clock.now(), payload=frame.payload
            )
            self._replies.pop(self._seq, None)
            self._write(wire)
            self.stats.commands += 1
            self.stats.sent.append((self._seq, frame.type))
            return self._seq

    def collect(self, seq: int) -> Message:
        """Wait for the reply to ``seq``, retransmitting as the protocol says.

        Raises:
            LinkError: no reply after all retransmissions, or the port vanished.
            DeviceRebooted: a HELLO arrived (the device reset).
        """
        with self._lock:
            pending = self._pending
            if pending is None or pending.seq != seq:
                raise LinkError(f"{self.name}: no command {seq} outstanding")
            try:
                while True:
                    self._check_reboot()
                    frame = self._replies.pop(seq, None)
                    if frame is not None:
                        reply = self._reply(frame, pending)
                        if self._is_stale(reply, pending):
                            pending = self._resync(pending)
                            seq = pending.seq
                            continue
                        now = self.clock.now()
                        self.stats.latencies_s.append(now - pending.first_sent_at)
                        self.stats.last_exchange = (pending.sent_at, now)
                        return reply
                    wait = pending.sent_at + self.settings.ack_timeout_s - self.clock.now()
                    if wait <= 0:
                        self._retransmit(pending)
                        continue
                    self._receive(wait)
            finally:
                self._pending = None

    def _is_stale(self, reply: Message, pending: _Pending) -> bool:
        stale = isinstance(reply, Nack) and reply.reason == NackReason.STALE_SEQ
        return stale and pending.type != MsgType.OPEN and self.stats.resyncs < 1000

    def _resync(self, pending: _Pending) -> _Pending:
        """The device's window is ahead of us (a corrupted frame that passed the CRC,
        or a host that lost count): it did not run the command. OPEN resets the
        window; then the same command goes out again with a new seq."""
        self.stats.resyncs += 1
        self._pending = None
        info = self.collect(self.send(Open()))
        if not isinstance(info, Info):
            raise ProtocolError(f"{self.name}: OPEN answered with {info!r}")
        self._seq = (self._seq + 1) & 0xFF
        frame = Frame(seq=self._seq, type=pending.type, payload=pending.payload)
        wire = b"\x00" + encode_frame(frame)
        self._pending = _Pending(
            self._seq, wire, pending.type, self.clock.now(), payload=pending.payload
        )
        self._write(wire)
        self.stats.sent.append((self._seq, pending.type))
        return self._pending

    def abandon(self) -> None:
        """Forget an outstanding command whose owner gave up on it (after an error)."""
        with self._lock:
            self._pending = None

    def request(self, message: Message) -> Message:
        """Send ``message`` and return its reply (ACK, NACK, INFO or STATE)."""
        return self.collect(self.send(message))

    def command(self, message: Message) -> Ack | Info | State:
        """Like :meth:`request`, but a NACK raises :class:`DeviceFault` naming the reason."""
        reply = self.request(message)
        if isinstance(reply, Nack):
            raise DeviceFault(
                f"{self.name}: {MsgType(message.TYPE).name} refused: {reply.reason.name}"
                + (f" (latched faults: {reply.faults!r})" if reply.faults else "")
            )
        if not isinstance(reply, Ack | Info | State):
            raise ProtocolError(f"{self.name}: unexpected reply {reply!r}")
        return reply

    def emergency_stop(self, repeats: int = 3) -> None:
        """Send STOP now, from any thread, without waiting for its ACK.

        It reuses the last seq: the device executes STOP on every receipt (protocol
        section 3) without moving its sequence window, and a command still in
        flight with that seq is then answered by the STOP's ACK and never runs.
        """
        frame = Frame(seq=self._seq, type=int(MsgType.STOP))
        wire = b"\x00" + encode_frame(frame)
        for _ in range(repeats):
            self.transport.write(wire)

    def keepalive(self) -> None:
        """Feed the dead-man when nothing was sent for ``keepalive_s``.

        Idle: a PING. A command sent but not yet collected (the owner is busy with
        another module): its identical frame again, which the device answers from
        its stored reply without running it twice. Does nothing while another
        thread holds the link.
        """
        if not self._lock.acquire(blocking=False):
            return
        try:
            quiet = self.since_last_tx() < self.settings.keepalive_s
            if not self._in_session or self._rebooted is not None or quiet:
                return
            if self._pending is None:
                self.request(Ping())
            else:
                self._write(self._pending.wire)
        finally:
            self._lock.release()

    def start_keepalive(self, period_s: float = 0.02) -> None:
        """Keep the dead-man fed from a background thread (real time only).

        A control loop waiting on one module's retransmissions must not starve the
        others. A motor still runs no longer than its last DRIVE's duration.
        """
        if self._keepalive is not None:
            return
        stop = threading.Event()

        def loop() -> None:
            while not stop.wait(period_s):
                try:
                    self.keepalive()
                except DeviceRebooted:
                    return  # every command fails until the owner opens a new session
                except (BridgeError, OSError):
                    # The owner sees the failure on its next command. The keep-alive
                    # goes on: a module that did not answer for a while (a starved
                    # simulator, a cable being replugged) is fed again as soon as it
                    # answers, instead of tripping its dead-man on a host gone quiet.
                    stop.wait(self.settings.keepalive_s)

        self._keepalive_stop = stop
        self._keepalive = threading.Thread(target=loop, name=f"keepalive-{self.name}", daemon=True)
        self._keepalive.start()

    def since_last_tx(self) -> float:
        return self.clock.now() - self._last_tx

    # --------------------------------------------------------- internals
    def check_latency(self) -> None:
        """Raise :class:`LinkError` naming this link if its recent replies are too slow."""
        recent = sorted(list(self.stats.latencies_s)[-10:])
        if len(recent) < 5:
            return
        median = recent[len(recent) // 2]
        if median > self.settings.max_latency_s:
            raise LinkError(
                f"{self.name}: the link is too slow: its last {len(recent)} replies took "
                f"{1000 * median:.0f} ms (median; slowest {1000 * recent[-1]:.0f} ms, limit "
                f"{1000 * self.settings.max_latency_s:.0f} ms); the module itself was not blamed"
            )

    def _retransmit(self, pending: _Pending) -> None:
        if pending.attempts > self.settings.retries:
            median = self.stats.latency_ms()
            lately = "" if median is None else f"; its replies took {median:.0f} ms lately"
            raise LinkError(
                f"{self.name}: no reply to {MsgType(pending.type).name} (seq {pending.seq}) "
                f"after {pending.attempts} transmissions: the link to this module is slow or "
                f"lossy{lately}"
            )
        pending.attempts += 1
        pending.sent_at = self.clock.now()
        self.stats.retransmissions += 1
        self._write(pending.wire)

    def _write(self, wire: bytes) -> None:
        self.transport.write(wire)
        self._last_tx = self.clock.now()

    def _receive(self, timeout_s: float) -> list[Frame]:
        """Read for up to ``timeout_s``; replies are filed by seq, events handled."""
        data = self.transport.read(max(timeout_s, 0.0))
        frames = self._decoder.feed(data) if data else []
        for frame in frames:
            if frame.version != PROTOCOL_VERSION:
                older = frame.version < PROTOCOL_VERSION
                advice = (
                    "; its firmware is older than this host's and must be updated "
                    "(protocol version 2 streams setpoints to the module)"
                    if older
                    else "; this host is older than the module's firmware"
                )
                raise VersionMismatch(
                    f"{self.name}: the device speaks protocol version {frame.version}, "
                    f"this host speaks version {PROTOCOL_VERSION}{advice}"
                )
            if frame.type == MsgType.HELLO:
                message = self._decode(frame)
                if self._in_session and isinstance(message, Hello):
                    self._rebooted = message
            elif frame.type == MsgType.EVENT:
                event = self._decode(frame)
                if isinstance(event, Event):
                    self.stats.events.append(event)
                    self.faults = event.faults
            elif self._pending is not None and frame.seq == self._pending.seq:
                self._replies[frame.seq] = frame
            else:
                self.stats.stale_replies += 1
        return frames

    def _reply(self, frame: Frame, pending: _Pending) -> Message:
        message = self._decode(frame)
        superseded = isinstance(message, Ack | Nack) and (
            (message.acked_type if isinstance(message, Ack) else message.nacked_type)
            != pending.type
        )
        if superseded:
            raise DeviceFault(
                f"{self.name}: {MsgType(pending.type).name} (seq {pending.seq}) was "
                f"superseded by an emergency stop and did not run"
            )
        return message

    def _decode(self, frame: Frame) -> Message:
        try:
            message = decode_message(frame)
        except ProtocolError as exc:
            raise ProtocolError(f"{self.name}: {exc}") from exc
        if isinstance(message, Ack | Nack | State):
            self.faults = message.faults
        if isinstance(message, Nack) and message.reason == NackReason.VERSION:
            raise VersionMismatch(
                f"{self.name}: the device refused protocol version {PROTOCOL_VERSION}"
            )
        return message

    def _check_reboot(self) -> None:
        # The flag stays until open(): after a reboot every command fails, whichever
        # thread (owner or keep-alive) happens to notice first.
        hello = self._rebooted
        if hello is not None:
            raise DeviceRebooted(
                f"{self.name}: the device rebooted (reset cause {hello.reset_cause!r}); "
                "its relays are open and its command history is gone"
            )
