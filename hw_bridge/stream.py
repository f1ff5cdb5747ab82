"""Streaming a step's motion to modules that close their SLG loops themselves.

The host no longer decides relays. For each moving module it cuts the step's
waypoints into HAPID stages (:func:`hw_bridge.hapid.plan_stages`, eq. 8), times
each stage by the motion model, and streams the stages as time-stamped setpoint
segments (docs/protocol.md, "Setpoint streaming") at least ``lookahead_s`` ahead.
The module tracks them at 100 Hz on its own encoders and stops on its own when its
queue runs dry. The host reads every module's STATE to follow the progress, names
any fault the module latched, keeps the queue filled with holds at the goal until
the goal tolerance is met, then empties the queue (HALT).

A stalled host (a paused process, a busy machine) therefore costs nothing as long
as it is shorter than the queued time; when it is longer, the module stops by
itself and the run resumes from the schedule's present.
"""

from __future__ import annotations

import contextlib
import math
from collections.abc import Callable, Mapping, Sequence
from dataclasses import dataclass, field

import numpy as np
import numpy.typing as npt

from kinematics.constants import SLG_NAMES
from kinematics.motion import DEFAULT_MOTION, MotionModel
from topology.errors import (
    BridgeError,
    DeviceFault,
    ExecutionError,
    MotorStalled,
    SensorFault,
)

from .client import ModuleClient, Reading
from .codes import HORIZON_MS, STALL_MS, Fault, NackReason, SensorStatus
from .control import StopRequested, read_all
from .hapid import DEFAULT_HAPID, HapidSettings, plan_stages
from .messages import Nack
from .transport import Clock

__all__ = ["DEFAULT_STREAM", "ModuleStream", "StreamSettings", "stream_motion"]

FloatArray = npt.NDArray[np.float64]
_ARRIVAL_S = 0.05
"""A window must still be open this long after it is sent."""


@dataclass(frozen=True, kw_only=True)
class StreamSettings:
    """Timing of the stream. Seconds."""

    lookahead_s: float = 1.1
    """Segments are sent once they start within this long (at least 1 s queued)."""
    lead_s: float = 0.3
    """The first segment starts this long after the step's schedule is made."""
    piece_s: float = 0.2
    """Longest segment: a stage is sent as pieces, so none ends past the horizon."""
    rate_factor: float = 0.75
    """A stage is timed at this fraction of the motion model's SLG rate."""
    settle_s: float = 0.15
    """Added to every stage's time."""
    poll_s: float = 0.05
    """How often every module's STATE is read."""

    def __post_init__(self) -> None:
        if self.lookahead_s + self.piece_s + 0.1 > HORIZON_MS / 1000.0:
            raise ValueError("lookahead_s + piece_s must stay 0.1 s inside the horizon")


DEFAULT_STREAM = StreamSettings()


@dataclass
class _Timed:
    t0_s: float
    t1_s: float
    target_rad: FloatArray
    waypoint: int


@dataclass
class ModuleStream:
    """One module's schedule of setpoint segments for one step.

    Args:
        client: the module.
        start_rad: the measured start (six calibrated angles).
        goals_rad: one goal per waypoint of the step (six angles each).
        driven: the SLGs the module drives (fitted, and of the control's connector).
        input_connector: the pose parametrisation of the stages (HAPID).
        t_start_s: host time at which the first segment begins.
    """

    client: ModuleClient
    start_rad: FloatArray
    goals_rad: Sequence[FloatArray]
    driven: tuple[int, ...]
    input_connector: str = "D"
    t_start_s: float = 0.0
    hapid: HapidSettings = DEFAULT_HAPID
    motion: MotionModel = DEFAULT_MOTION
    settings: StreamSettings = DEFAULT_STREAM
    done: bool = False
    waypoint: int = 0
    late: int = 0
    """Segments the module refused as LATE (their window passed on the way)."""
    covered: int = 0
    """Segments not sent: the module's queue already reached past their window's end
    on its clock (it stood still while the host's schedule went on)."""
    _segments: list[_Timed] = field(default_factory=list)
    _next: int = 0
    _sent_until_s: float = 0.0

    def __post_init__(self) -> None:
        s = self.settings
        rate = self.motion.slg_rate_rad_s * s.rate_factor
        idx = list(self.driven)
        t, prev = self.t_start_s, np.asarray(self.start_rad, dtype=float)
        for w, goal in enumerate(self.goals_rad):
            stages = plan_stages(
                prev, goal, delta_e_rad=self.hapid.delta_e_rad, input_connector=self.input_connector
            )
            for target in stages.slg_rad:
                change = float(np.abs(target[idx] - prev[idx]).max(initial=0.0))
                duration = change / rate + s.settle_s
                pieces = max(1, math.ceil(duration / s.piece_s - 1e-9))
                for k in range(pieces):
                    t0 = t + duration * k / pieces
                    t1 = t + duration * (k + 1) / pieces
                    self._segments.append(_Timed(t0, t1, np.asarray(target, dtype=float), w))
                t, prev = t + duration, np.asarray(target, dtype=float)
        self.goal_rad = np.asarray(self.goals_rad[-1], dtype=float)
        self.end_s = t
        limit = self.hapid.time_limit_s
        if limit is None:
            limit = 3.0 * self.motion.duration_s(self.start_rad, self.goal_rad) + 3.0
        self.deadline_s = self.end_s + limit
        self.mask = sum(1 << i for i in self.driven)
        self._sent_until_s = self.t_start_s

    @property
    def module_id(self) -> str:
        return self.client.module_id

    def schedule(self) -> tuple[tuple[float, float, FloatArray, int], ...]:
        """The planned windows ``(t0_s, t1_s, target_rad, waypoint)`` in host time
        (before holds at the goal and before skipping windows a stall made late)."""
        return tuple((s.t0_s, s.t1_s, s.target_rad, s.waypoint) for s in self._segments)

    def due(self, now_s: float) -> list[tuple[float, float, FloatArray]]:
        """The (t0, t1, target) windows to send now, in order; holds at the goal after
        the schedule until the deadline. Windows already past are skipped, a window
        already begun starts now (after a host stall longer than the queue)."""
        s = self.settings
        horizon = now_s + s.lookahead_s
        out: list[tuple[float, float, FloatArray]] = []
        while self._next < len(self._segments) and self._segments[self._next].t0_s < horizon:
            seg = self._segments[self._next]
            self._next += 1
            self._add(out, seg.t0_s, seg.t1_s, seg.target_rad, now_s)
        if self._next == len(self._segments):
            while self._sent_until_s < horizon and self._sent_until_s < self.deadline_s:
                t0 = max(self._sent_until_s, now_s)
                self._add(out, t0, t0 + s.piece_s, self.goal_rad, now_s)
        return out

    def _add(
        self,
        out: list[tuple[float, float, FloatArray]],
        t0: float,
        t1: float,
        target: FloatArray,
        now_s: float,
    ) -> None:
        floor = now_s + _ARRIVAL_S  # it must still be ahead when it arrives
        if t1 <= floor:
            return
        t0 = max(t0, self._sent_until_s, floor)
        if t1 - t0 < 0.005:
            return
        out.append((t0, t1, target))
        self._sent_until_s = t1

    def update(self, reading: Reading, now_s: float) -> None:
        """Follow the module; raises for what it latched, a failed sensor, the time limit."""
        mid = self.module_id
        if reading.faults & Fault.STALL:
            name = _slg(reading.fault_slg)
            raise MotorStalled(
                f"{mid}: SLG_{name} was driven for {STALL_MS} ms without moving: the motor "
                "is stalled or its sensor is stuck (the module stopped it itself)"
            )
        if reading.faults & Fault.SENSOR:
            name = _slg(reading.fault_slg)
            raise SensorFault(
                f"{mid}: sensor failure on SLG_{name} (it failed, or gave three implausible "
                "samples in a row; the module stopped itself)"
            )
        if reading.faults:
            raise DeviceFault(f"{mid}: latched faults {reading.faults!r} during the motion")
        # An implausible sample (a spike read twice) is a gap in the monitoring, not
        # a fault: the module latches SENSOR itself after three in a row.
        reading.require_sensors(
            [i for i in self.driven if reading.status[i] != SensorStatus.IMPLAUSIBLE]
        )
        active = [seg for seg in self._segments if seg.t0_s <= now_s]
        self.waypoint = active[-1].waypoint if active else 0
        if now_s >= self.end_s:
            err = np.abs(self.goal_rad[list(self.driven)] - reading.slg_rad[list(self.driven)])
            if bool(np.all(err <= self.hapid.goal_tol_rad)):
                self.done = True
                return
        if now_s > self.deadline_s:
            errors = np.degrees(self.goal_rad - reading.slg_rad).round(2).tolist()
            raise ExecutionError(
                f"{mid}: did not reach the goal within {self.deadline_s - self.t_start_s:.1f} s "
                f"(errors {errors} deg)"
            )


def _slg(index: int) -> str:
    return SLG_NAMES[index] if 0 <= index < len(SLG_NAMES) else "?"


def _send_again(stream: ModuleStream, item: tuple[float, float, FloatArray]) -> Nack | None:
    client = stream.client
    segment = client.segment_again(item[0], item[1], stream.mask, item[2])
    if segment is None:
        stream.covered += 1
        return None
    return client.finish_segment(client.begin_segment(segment))


def _send_due(
    streams: Mapping[str, ModuleStream],
    due: Mapping[str, list[tuple[float, float, FloatArray]]],
    clock: Clock,
) -> None:
    """One SEGMENT in flight per link at once, round by round. A window that will have
    ended by the time it arrives (the host was slow to get here) is skipped."""
    rounds = max((len(v) for v in due.values()), default=0)
    for k in range(rounds):
        pending = []
        soon = clock.now() + _ARRIVAL_S
        for mid, items in due.items():
            if k < len(items) and items[k][1] > soon:
                client = streams[mid].client
                segment = client.segment(*items[k][:2], streams[mid].mask, items[k][2])
                if segment is None:  # the module's queue already reaches past it
                    streams[mid].covered += 1
                    continue
                pending.append((mid, client.begin_segment(segment)))
        errors: list[BridgeError] = []
        for mid, seq in pending:
            try:
                nack = streams[mid].client.finish_segment(seq)
            except BridgeError as exc:
                errors.append(exc)
                continue
            if nack is None:
                continue
            if nack.reason == NackReason.FAULT_LATCHED:
                # The module latched a fault since the last poll: name it.
                try:
                    stream = streams[mid]
                    stream.update(stream.client.read(), clock.now())
                except BridgeError as exc:
                    errors.append(exc)
                    continue
            if nack.reason == NackReason.BAD_VALUE:
                # Placed past the module's horizon by its own clock, which was behind
                # the host's estimate (a simulated chip starved of CPU time falls
                # behind): placed again once by a fresh reading of that clock.
                try:
                    nack = _send_again(streams[mid], due[mid][k])
                except BridgeError as exc:
                    errors.append(exc)
                    continue
                if nack is None:
                    continue
            if nack.reason == NackReason.LATE:
                # Its window passed on the way (a host stall): the next one follows,
                # and a link that is slow for long is caught by check_latency.
                streams[mid].late += 1
            else:
                errors.append(DeviceFault(f"{mid}: SEGMENT refused: {nack.reason.name}"))
        if errors:
            raise errors[0]


def stream_motion(
    clients: Mapping[str, ModuleClient],
    streams: Mapping[str, ModuleStream],
    *,
    clock: Clock,
    should_stop: Callable[[], str | None] = lambda: None,
    on_tick: Callable[[dict[str, Reading]], None] | None = None,
    settings: StreamSettings = DEFAULT_STREAM,
) -> dict[str, Reading]:
    """Stream until every module reached its goal; returns the last readings.

    ``clients`` may hold more modules than ``streams``: they are read (monitored).
    Raises whatever stopped it, after emptying every module's queue (best effort).
    """
    readings: dict[str, Reading] = {}
    try:
        while True:
            reason = should_stop()
            if reason is not None:
                raise StopRequested(reason)
            readings = read_all(clients)
            now = clock.now()
            if on_tick is not None:
                on_tick(readings)
            for client in clients.values():
                client.link.check_latency()
            for mid, stream in streams.items():
                if not stream.done:
                    stream.update(readings[mid], now)
                    if stream.done:
                        stream.client.halt()
            if all(stream.done for stream in streams.values()):
                return readings
            now = clock.now()
            _send_due(
                streams, {mid: st.due(now) for mid, st in streams.items() if not st.done}, clock
            )
            clock.sleep(settings.poll_s)
    except BaseException:
        for stream in streams.values():
            with contextlib.suppress(BaseException):
                stream.client.link.abandon()
                stream.client.halt()
        raise
