"""The simulated Mega2560's firmware: the protocol state machine, relays and timers.

Sans-I/O: :class:`SimEngine` takes received bytes with the device time and returns
the bytes to send; the mechanics (:mod:`hw_bridge.sim.mechanics`) move underneath.
Its behaviour is docs/protocol.md plus docs/simulated-device.md.
"""

from __future__ import annotations

from typing import Protocol

import numpy as np

from topology.errors import ProtocolError

from ..codes import (
    CONNECTOR_COUNT,
    CONTROL_PERIOD_MS,
    DEADMAN_MS,
    HOST_COMMANDS,
    MOTOR_COUNT,
    NO_SLG,
    SLG_COUNT,
    ConnectorAction,
    ConnectorPhase,
    Direction,
    EventCode,
    Fault,
    MsgType,
    NackReason,
    ResetCause,
    SensorStatus,
    payload_size_ok,
)
from ..framing import PROTOCOL_VERSION, Frame, FrameDecoder, encode_frame
from ..messages import (
    Ack,
    ClearFaults,
    ConnectorCommand,
    Drive,
    Event,
    Halt,
    Hello,
    Info,
    Message,
    Nack,
    Segment,
    SensorReading,
    SetId,
    State,
    decode_message,
)
from .parts import RUNNING as _RUNNING
from .parts import FaultKnobs, Motor, Sequence
from .tracker import RAW_INVALID, Tracker, wrap_counts

__all__ = ["TICK_S", "FaultKnobs", "Mechanics", "SimEngine"]

TICK_S = 0.005
DEADMAN_S = DEADMAN_MS / 1000.0
REVERSAL_DEADTIME_S = 0.020
_CONTROL_S = CONTROL_PERIOD_MS / 1000.0
# A tracked motor's run is renewed every control pass; if the passes stopped, it
# would still stop by itself after this long.
_TRACK_RUN_S = 0.030
_SPIKE_COUNTS = 341  # 30 deg


class Mechanics(Protocol):
    """What the engine needs from the mechanical model."""

    def step(self, dt_s: float, directions: list[int]) -> None:
        """Advance by ``dt_s`` with motor i energised in ``directions[i]`` (-1, 0, +1)."""

    def sensed_rad(self) -> np.ndarray:
        """The six sensed angles delta_s (rad) before noise and quantisation."""

    def set_removed(self, removed: frozenset[int]) -> None:
        """Motors (SLG indices) that are not fitted."""


class SimEngine:
    """One simulated module's firmware.

    Args:
        module_id: the id in the simulated EEPROM.
        mechanics: the mechanical model underneath.
        motor_mask: fitted motors (bit i = motor i).
        rng: the generator for noise and byte faults.
        boot_delay_s: time from reset to HELLO.
    """

    def __init__(
        self,
        module_id: str,
        mechanics: Mechanics,
        *,
        motor_mask: int = 0x3FF,
        rng: np.random.Generator | None = None,
        boot_delay_s: float = 0.05,
        firmware: tuple[int, int, int] = (2, 0, 0),
        now: float = 0.0,
        noise_lsb: float = 1.0,
    ) -> None:
        self.module_id = module_id
        self.noise_lsb = noise_lsb
        self.mechanics = mechanics
        self.motor_mask = motor_mask
        self.rng = rng if rng is not None else np.random.default_rng(0)
        self.boot_delay_s = boot_delay_s
        self.firmware = firmware
        self.faults = FaultKnobs()
        self._decoder = FrameDecoder()
        self._outbox: list[tuple[float, bytes]] = []
        self._time = now
        self.executed: list[tuple[int, int]] = []  # (seq, type) of every executed command
        self._stuck_raw: dict[int, int] = {}
        self.deadman_trips: list[tuple[float, float]] = []  # (trip time, last valid frame)
        self.wrong_way = 0
        """Control passes in which a tracked motor ran away from its target by more
        than 8 counts (0.7 deg) of the true, noise-free angle: what spikes would cause."""
        self.reset(ResetCause.POWER_ON, now)

    # ------------------------------------------------------------------ reset
    def reset(self, cause: ResetCause, now: float) -> None:
        """A device reset: relays open, state cleared, HELLO after the boot delay."""
        self._time = max(self._time, now)
        self._boot_time = now
        self._booting_until = now + self.boot_delay_s
        self._hello_pending = True
        self._reset_cause = cause
        self._motors = [Motor() for _ in range(MOTOR_COUNT)]
        self._sequences = [Sequence() for _ in range(CONNECTOR_COUNT)]
        self._latched = Fault.NONE
        self._last_seq: int | None = None
        self._last_reply = b""
        self._armed = False
        self._tripped = False
        self._last_valid = now
        self._own_seq = 0
        self._tracker = Tracker(fitted=self.motor_mask & 0x3F)
        self._next_control = now
        self.rx_overruns = 0
        self._decoder.reset()
        self.mechanics.set_removed(
            frozenset(i for i in range(SLG_COUNT) if not self.motor_mask >> i & 1)
        )

    @property
    def latched(self) -> Fault:
        return self._latched

    def energised(self) -> list[int]:
        """Direction each motor is energised in now (-1, 0, +1)."""
        return [m.energised(self._time) for m in self._motors]

    def phases(self) -> list[ConnectorPhase]:
        return [s.phase for s in self._sequences]

    # ---------------------------------------------------------------- byte I/O
    def feed(self, data: bytes, now: float) -> bytes:
        """Bytes received at device time ``now``; returns the bytes to send."""
        self.advance(now)
        if now < self._booting_until:
            return self._drain(now)
        data = self._mangle(data, self.faults.drop_rx, self.faults.corrupt_rx)
        for frame in self._decoder.feed(data):
            self._handle(frame, now)
        return self._drain(now)

    def poll(self, now: float) -> bytes:
        """Advance to ``now``; returns bytes due to be sent (HELLO, EVENT, delayed replies)."""
        self.advance(now)
        return self._drain(now)

    def inject_garbage(self, n: int) -> None:
        self._outbox.append((self._time, self.rng.integers(0, 256, n, dtype=np.uint8).tobytes()))

    def _mangle(self, data: bytes, drop: float, corrupt: float) -> bytes:
        if not data or (drop <= 0 and corrupt <= 0):
            return data
        arr = np.frombuffer(data, dtype=np.uint8).copy()
        if corrupt > 0:
            hit = self.rng.random(arr.size) < corrupt
            bits = self.rng.integers(0, 8, arr.size)
            arr[hit] ^= (1 << bits[hit]).astype(np.uint8)
        if drop > 0:
            arr = arr[self.rng.random(arr.size) >= drop]
        return arr.tobytes()

    def _send(self, message: Message, seq: int, now: float) -> bytes:
        wire = encode_frame(Frame(seq=seq, type=int(message.TYPE), payload=message.pack()))
        self._outbox.append((now + self.faults.delay_s, wire))
        return wire

    def _drain(self, now: float) -> bytes:
        due = [w for t, w in self._outbox if t <= now]
        self._outbox = [(t, w) for t, w in self._outbox if t > now]
        return self._mangle(b"".join(due), self.faults.drop_tx, self.faults.corrupt_tx)

    def _unsolicited(self, message: Message, now: float) -> None:
        self._send(message, self._own_seq, now)
        self._own_seq = (self._own_seq + 1) & 0xFF

    # ------------------------------------------------------------------ time
    def advance(self, now: float) -> None:
        """Run the ticks up to device time ``now``."""
        if self._hello_pending and now >= self._booting_until:
            self._hello_pending = False
            self._unsolicited(self._hello(Hello), self._booting_until)
        while self._time + TICK_S <= now:
            self._time += TICK_S
            self._tick(self._time)
        if now > self._time and not self._any_running():
            self._time = now

    def _any_running(self) -> bool:
        return any(m.direction for m in self._motors) or bool(self._tracker.queue)

    @property
    def tracker(self) -> Tracker:
        return self._tracker

    def _ms(self, now: float) -> int:
        return round((now - self._boot_time) * 1000.0)

    def _tick(self, now: float) -> None:
        if self._armed and not self._tripped and now - self._last_valid >= DEADMAN_S - 1e-9:
            self._tripped = True
            self.deadman_trips.append((now, self._last_valid))
            self._all_off(abort_phase=True)
            self._latched |= Fault.DEADMAN
            self._unsolicited(Event(EventCode.DEADMAN_TRIPPED, self._latched), now)
        if now >= self._next_control - 1e-9:
            self._next_control = now + _CONTROL_S
            self._track(now)
        for motor in self._motors:
            if motor.direction and now >= motor.deadline:
                motor.stop()
        for index, seq in enumerate(self._sequences):
            self._advance_sequence(index, seq, now)
        directions = [m.energised(now) for m in self._motors]
        for i in self.faults.stalled:
            directions[i] = 0
        if any(directions):
            self.mechanics.step(TICK_S, directions)

    def _advance_sequence(self, index: int, seq: Sequence, now: float) -> None:
        if seq.phase not in _RUNNING:
            return
        for bound, phase in zip(seq.bounds, seq.phases, strict=True):
            if now < bound:
                seq.phase = phase
                return
        releasing = seq.phases[0] == ConnectorPhase.RELEASING
        seq.phase = ConnectorPhase.RELEASED if releasing else ConnectorPhase.LOCKED
        self._motors[SLG_COUNT + index].stop()

    def _track(self, now: float) -> None:
        was = list(self._tracker.direction)
        fault = self._tracker.control(self._ms(now), self._read_sensor)
        if fault:
            self._latched |= fault
        self._audit(now)
        for i, want in enumerate(self._tracker.direction):
            if want or was[i]:
                self._set_motor(self._motors[i], want, _TRACK_RUN_S, now)

    def _audit(self, now: float) -> None:
        active = self._tracker.active(self._ms(now))
        if active is None or not any(self._tracker.direction):
            return
        truth = np.round(self.mechanics.sensed_rad() / (2 * np.pi) * 4096).astype(int) % 4096
        for i, d in enumerate(self._tracker.direction):
            if d and d * wrap_counts(active.target[i] - int(truth[i])) < -8:
                self.wrong_way += 1

    def _all_off(self, *, abort_phase: bool) -> None:
        self._tracker.halt()
        for motor in self._motors:
            motor.stop()
        if abort_phase:
            for seq in self._sequences:
                if seq.phase in _RUNNING:
                    seq.phase = ConnectorPhase.ABORTED

    # ------------------------------------------------------------ commands
    def _hello(self, cls: type[Hello]) -> Hello:
        return cls(self.module_id, self.firmware, self._reset_cause, self.motor_mask)

    def _handle(self, frame: Frame, now: float) -> None:
        if frame.version != PROTOCOL_VERSION:
            self._send(Nack(frame.type, NackReason.VERSION, self._latched), frame.seq, now)
            return
        self._last_valid = now
        self._tripped = False
        self._armed = True
        if frame.type == MsgType.OPEN and payload_size_ok(frame.type, frame.payload):
            self._last_seq = frame.seq
            self._last_reply = self._send(self._hello(Info), frame.seq, now)
            self.executed.append((frame.seq, frame.type))
            return
        d = None if self._last_seq is None else (frame.seq - self._last_seq) & 0xFF
        if frame.type == MsgType.STOP:
            self._all_off(abort_phase=True)
            self._latched |= Fault.ESTOP
            self.executed.append((frame.seq, frame.type))
            if d == 0:
                self._outbox.append((now + self.faults.delay_s, self._last_reply))
                return
            reply = self._send(Ack(frame.type, self._latched), frame.seq, now)
            if d is None or d <= 127:
                self._last_seq, self._last_reply = frame.seq, reply
            return
        if d == 0:
            self._outbox.append((now + self.faults.delay_s, self._last_reply))
            return
        if d is not None and d >= 128:
            self._send(Nack(frame.type, NackReason.STALE_SEQ, self._latched), frame.seq, now)
            return
        reply_msg = self._execute(frame, now)
        self._last_seq = frame.seq
        self._last_reply = self._send(reply_msg, frame.seq, now)

    def _execute(self, frame: Frame, now: float) -> Message:
        if frame.type not in HOST_COMMANDS:
            return Nack(frame.type, NackReason.UNKNOWN_TYPE, self._latched)
        if not payload_size_ok(frame.type, frame.payload):
            return Nack(frame.type, NackReason.BAD_LENGTH, self._latched)
        try:
            message = decode_message(frame)
        except ProtocolError:
            return Nack(frame.type, NackReason.BAD_VALUE, self._latched)
        reason = self._refusal(message, now)
        if reason is not None:
            return Nack(frame.type, reason, self._latched)
        self.executed.append((frame.seq, frame.type))
        match message:
            case ClearFaults(mask=mask):
                self._latched &= ~mask
                if not self._latched & (Fault.STALL | Fault.SENSOR):
                    self._tracker.fault_slg = NO_SLG
            case SetId(module_id=module_id):
                self.module_id = module_id
            case Drive():
                self._drive(message, now)
            case Segment():
                if not self._tracker.queue:
                    for motor in self._motors[:SLG_COUNT]:
                        motor.stop()  # from now on only the tracker drives the SLGs
                self._tracker.push(message)
            case Halt():
                self._tracker.halt()
                for motor in self._motors[:SLG_COUNT]:
                    motor.stop()
            case ConnectorCommand():
                self._connector(message, now)
            case _:
                if frame.type == MsgType.READ_STATE:
                    return self._state(now)
        return Ack(frame.type, self._latched)

    def _refusal(self, message: Message, now: float) -> NackReason | None:
        faulted = self._latched != Fault.NONE
        match message:
            case Drive(entries=entries):
                moving = [i for i, (d, _) in enumerate(entries) if d != Direction.OFF]
                if moving and faulted:
                    return NackReason.FAULT_LATCHED
                if any(not self.motor_mask >> i & 1 for i in moving):
                    return NackReason.NO_MOTOR
                if moving and self._tracker.queue:
                    return NackReason.BUSY
            case Segment():
                if faulted:
                    return NackReason.FAULT_LATCHED
                return self._tracker.refusal(message, self._ms(now))
            case ConnectorCommand(connector=c, action=action):
                if action == ConnectorAction.ABORT:
                    return None
                if faulted:
                    return NackReason.FAULT_LATCHED
                if not self.motor_mask >> (SLG_COUNT + c) & 1:
                    return NackReason.NO_MOTOR
                if self._sequences[c].phase in _RUNNING:
                    return NackReason.BUSY
            case SetId():
                if faulted:
                    return NackReason.FAULT_LATCHED
                if any(m.energised(now) for m in self._motors):
                    return NackReason.BUSY
        return None

    def _drive(self, message: Drive, now: float) -> None:
        for motor, (direction, duration_ms) in zip(self._motors, message.entries, strict=False):
            want = {Direction.OFF: 0, Direction.EXTEND: 1, Direction.CONTRACT: -1}[direction]
            self._set_motor(motor, want, duration_ms / 1000.0, now)

    @staticmethod
    def _set_motor(motor: Motor, want: int, duration_s: float, now: float) -> None:
        if want == 0:
            motor.stop()
            return
        if motor.direction == -want and motor.energised(now):
            motor.active_from = now + REVERSAL_DEADTIME_S
        elif motor.direction != want:
            motor.active_from = now
        motor.direction = want
        motor.deadline = now + duration_s

    def _connector(self, message: ConnectorCommand, now: float) -> None:
        seq = self._sequences[message.connector]
        motor = self._motors[SLG_COUNT + message.connector]
        if message.action == ConnectorAction.ABORT:
            motor.stop()
            if seq.phase in _RUNNING:
                seq.phase = ConnectorPhase.ABORTED
            return
        times: tuple[int, ...]
        phases: tuple[ConnectorPhase, ...]
        if message.action == ConnectorAction.LOCK:
            times = (message.t1_ms, message.t2_ms, message.t3_ms)
            phases = (ConnectorPhase.THRUST, ConnectorPhase.ROTATE, ConnectorPhase.HOLD)
            direction = 1
        else:
            times, phases, direction = (message.t1_ms,), (ConnectorPhase.RELEASING,), -1
        bounds = tuple(now + sum(times[: k + 1]) / 1000.0 for k in range(len(times)))
        seq.bounds, seq.phases = bounds, phases
        seq.phase = next(p for p, t in zip(phases, times, strict=True) if t > 0)
        self._set_motor(motor, direction, sum(times) / 1000.0, now)

    def _read_sensor(self, i: int) -> tuple[SensorStatus, int]:
        """One read of sensor channel i as the device's bus delivers it."""
        status = self.faults.sensor_fail.get(i, SensorStatus.OK)
        if status != SensorStatus.OK:
            return status, RAW_INVALID
        if i in self.faults.stuck and i in self._stuck_raw:
            return status, self._stuck_raw[i]
        angle = float(self.mechanics.sensed_rad()[i])
        noise = self.rng.normal(0.0, self.noise_lsb)
        raw = int(np.round(angle / (2 * np.pi) * 4096 + noise))
        if self.faults.spike > 0 and self.rng.random() < self.faults.spike:
            raw += _SPIKE_COUNTS * (1 if self.rng.random() < 0.5 else -1)
        return status, raw % 4096

    def _state(self, now: float) -> State:
        ms = self._ms(now)
        readings = [
            SensorReading(*self._tracker.sample(i, self._read_sensor, ms)) for i in range(SLG_COUNT)
        ]
        on = rev = 0
        for i, motor in enumerate(self._motors):
            d = motor.energised(now)
            on |= (d != 0) << i
            rev |= (d < 0) << i
        t = self._tracker
        active = t.active(ms)
        return State(
            ms & 0xFFFFFFFF,
            self._latched,
            on,
            rev,
            tuple(self.phases()),
            tuple(readings),
            len(t.queue),
            0xFFFF if active is None else active.segment_id,
            self.rx_overruns,
            t.rejected,
            t.fault_slg,
            t.loops,
        )

    def stick_sensor(self, index: int) -> None:
        """Freeze sensor ``index`` at its present value (its status stays OK)."""
        counts = np.round(self.mechanics.sensed_rad() / (2 * np.pi) * 4096)
        self._stuck_raw[index] = int(counts[index]) % 4096
        self.faults.stuck.add(index)

    def unstick_sensor(self, index: int) -> None:
        self.faults.stuck.discard(index)
        self._stuck_raw.pop(index, None)
