"""The module's own SLG loop: the setpoint queue, plausible readings, relay decisions.

docs/protocol.md ("Setpoint streaming") specifies it; the firmware's
``src/tracker.c`` is the same algorithm in C and both are checked against the same
scenarios. Sans-I/O and clock-free: the simulated device calls :meth:`Tracker.sample`
with a sensor reader and :meth:`Tracker.control` every control period with the
device time in milliseconds.
"""

from __future__ import annotations

from collections import deque
from collections.abc import Callable
from dataclasses import dataclass, field

from ..codes import (
    HORIZON_MS,
    MAX_RATE_COUNTS_PER_S,
    NO_SLG,
    PLAUSIBLE_MARGIN_COUNTS,
    QUEUE_SLOTS,
    SLG_COUNT,
    STALL_MS,
    STALL_STEP_COUNTS,
    START_COUNTS,
    STOP_COUNTS,
    Fault,
    NackReason,
    SensorStatus,
)
from ..messages import Segment

__all__ = ["RAW_INVALID", "SensorRead", "Tracker", "wrap_counts"]

RAW_INVALID = 0xFFFF
SensorRead = Callable[[int], tuple[SensorStatus, int]]
"""Reads sensor channel i once: (status, raw); raw is meaningless unless OK."""
_ATTEMPTS = 2
"""A rejected reading is read once more before the sample counts as implausible."""
_IMPLAUSIBLE_IN_A_ROW = 3
"""Implausible samples of a tracked SLG in a row that make a sensor fault."""


def wrap_counts(diff: int) -> int:
    """A difference of two RAW ANGLE counts as the shorter way round (-2048..2047)."""
    return (diff + 2048) % 4096 - 2048


@dataclass
class _Reference:
    raw: int
    t_ms: int


@dataclass
class Tracker:
    """The setpoint queue and the per-SLG decisions of one module.

    Args:
        fitted: bit i set when SLG motor i is fitted.
    """

    fitted: int = 0x3F
    queue: deque[Segment] = field(default_factory=deque)
    direction: list[int] = field(default_factory=lambda: [0] * SLG_COUNT)
    rejected: int = 0
    loops: int = 0
    fault_slg: int = NO_SLG
    _implausible: list[int] = field(default_factory=lambda: [0] * SLG_COUNT)
    _last: list[_Reference | None] = field(default_factory=lambda: [None] * SLG_COUNT)
    _progress: list[_Reference] = field(
        default_factory=lambda: [_Reference(0, 0) for _ in range(SLG_COUNT)]
    )

    # ------------------------------------------------------------- queue
    def refusal(self, segment: Segment, now_ms: int) -> NackReason | None:
        """Why ``segment`` cannot be queued now (None: it can)."""
        if segment.mask & ~self.fitted:
            return NackReason.NO_MOTOR
        if segment.t1_ms <= now_ms:
            return NackReason.LATE
        if segment.t1_ms - now_ms > HORIZON_MS:
            return NackReason.BAD_VALUE
        if self.queue and segment.t0_ms < self.queue[-1].t1_ms:
            return NackReason.BAD_VALUE
        if len(self.queue) >= QUEUE_SLOTS:
            return NackReason.BUSY
        return None

    def push(self, segment: Segment) -> None:
        self.queue.append(segment)

    def halt(self) -> None:
        """Queue emptied, every tracked motor off."""
        self.queue.clear()
        self.direction = [0] * SLG_COUNT

    def active(self, now_ms: int) -> Segment | None:
        """The segment whose window holds ``now_ms``; expired ones are dropped."""
        while self.queue and now_ms >= self.queue[0].t1_ms:
            self.queue.popleft()
        if self.queue and now_ms >= self.queue[0].t0_ms:
            return self.queue[0]
        return None

    # ----------------------------------------------------------- sensors
    def sample(self, channel: int, read: SensorRead, now_ms: int) -> tuple[SensorStatus, int]:
        """One plausible reading of ``channel``: a jump larger than the SLG can move
        since the last accepted reading is rejected and read again; when the second
        read is rejected too, the sample is IMPLAUSIBLE."""
        for _ in range(_ATTEMPTS):
            status, raw = read(channel)
            if status != SensorStatus.OK:
                return status, RAW_INVALID
            ref = self._last[channel]
            if ref is None or abs(wrap_counts(raw - ref.raw)) <= _bound(now_ms - ref.t_ms):
                self._last[channel] = _Reference(raw, now_ms)
                return SensorStatus.OK, raw
            self.rejected += 1
        return SensorStatus.IMPLAUSIBLE, RAW_INVALID

    # ----------------------------------------------------------- control
    def control(self, now_ms: int, read: SensorRead) -> Fault:
        """One control pass: ``direction`` is set for every SLG (-1, 0, +1).

        Returns the fault to latch (``Fault.NONE`` if none); on a fault the queue is
        emptied, every tracked motor is off and ``fault_slg`` names the SLG.
        """
        self.loops = (self.loops + 1) & 0xFFFF
        segment = self.active(now_ms)
        if segment is None:
            self.direction = [0] * SLG_COUNT
            return Fault.NONE
        for i in range(SLG_COUNT):
            if not segment.mask >> i & 1:
                self.direction[i] = 0
                continue
            status, raw = self.sample(i, read, now_ms)
            if status == SensorStatus.IMPLAUSIBLE:
                self._implausible[i] += 1
                if self._implausible[i] >= _IMPLAUSIBLE_IN_A_ROW:
                    return self._fail(Fault.SENSOR, i)
                continue  # the last decision stands for one more pass
            if status != SensorStatus.OK:
                return self._fail(Fault.SENSOR, i)
            self._implausible[i] = 0
            if self._decide(i, wrap_counts(segment.target[i] - raw), raw, now_ms):
                return self._fail(Fault.STALL, i)
        return Fault.NONE

    def _decide(self, i: int, err: int, raw: int, now_ms: int) -> bool:
        """Sets direction[i]; True when the motor is stalled (or its sensor stuck)."""
        before = self.direction[i]
        d = before
        if d == 0 and abs(err) > START_COUNTS:
            d = 1 if err > 0 else -1
        elif d != 0 and d * err <= STOP_COUNTS:
            d = 0
        self.direction[i] = d
        if d == 0:
            return False
        progress = self._progress[i]
        if d != before or d * wrap_counts(raw - progress.raw) >= STALL_STEP_COUNTS:
            self._progress[i] = _Reference(raw, now_ms)
        elif now_ms - progress.t_ms >= STALL_MS:
            return True
        return False

    def _fail(self, fault: Fault, slg: int) -> Fault:
        self.halt()
        self.fault_slg = slg
        return fault


def _bound(dt_ms: int) -> int:
    return MAX_RATE_COUNTS_PER_S * max(dt_ms, 0) // 1000 + PLAUSIBLE_MARGIN_COUNTS
