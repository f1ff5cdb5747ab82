"""Messages of the MODUR bridge protocol version 2: types, codes and payload layouts.

Sans-I/O like :mod:`hw_bridge.framing`. Multi-byte fields are little-endian (the
AVR's order), the frame CRC included. ``docs/protocol.md`` is the
specification; this module is its reference implementation.
"""

from __future__ import annotations

import enum
import struct
from dataclasses import dataclass, field

from topology.errors import ProtocolError

from .codes import (
    FAULTS_DEFINED,
    MAX_CONNECTOR_PHASE_MS,
    MAX_DRIVE_MS,
    MAX_ID_LENGTH,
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
)
from .framing import Frame, encode_frame
from .message_checks import check_connector, check_drive_entry, check_id, check_segment

__all__ = [
    "MAX_CONNECTOR_PHASE_MS",
    "MAX_DRIVE_MS",
    "MAX_ID_LENGTH",
    "MOTOR_COUNT",
    "SLG_COUNT",
    "Ack",
    "ClearFaults",
    "ConnectorAction",
    "ConnectorCommand",
    "ConnectorPhase",
    "Direction",
    "Drive",
    "Event",
    "EventCode",
    "Fault",
    "Halt",
    "Hello",
    "Info",
    "Message",
    "MsgType",
    "Nack",
    "NackReason",
    "Open",
    "Ping",
    "ReadState",
    "ResetCause",
    "Segment",
    "SensorReading",
    "SensorStatus",
    "SetId",
    "State",
    "Stop",
    "decode_message",
    "encode_message",
]


# --------------------------------------------------------------------- messages
@dataclass(frozen=True, slots=True)
class Open:
    """Start a session: resets the device's sequence window; answered by INFO."""

    TYPE = MsgType.OPEN

    def pack(self) -> bytes:
        return b""


@dataclass(frozen=True, slots=True)
class Ping:
    TYPE = MsgType.PING

    def pack(self) -> bytes:
        return b""


@dataclass(frozen=True, slots=True)
class ReadState:
    TYPE = MsgType.READ_STATE

    def pack(self) -> bytes:
        return b""


@dataclass(frozen=True, slots=True)
class Stop:
    """Emergency stop: every relay open, sequences aborted, ESTOP latched."""

    TYPE = MsgType.STOP

    def pack(self) -> bytes:
        return b""


@dataclass(frozen=True, slots=True)
class ClearFaults:
    TYPE = MsgType.CLEAR_FAULTS
    mask: Fault = Fault.DEADMAN | Fault.ESTOP

    def pack(self) -> bytes:
        return struct.pack("<H", int(self.mask))


@dataclass(frozen=True, slots=True)
class SetId:
    TYPE = MsgType.SET_ID
    module_id: str

    def pack(self) -> bytes:
        raw = check_id(self.module_id.encode("ascii", "replace"), allow_empty=False)
        return bytes((len(raw),)) + raw


@dataclass(frozen=True, slots=True)
class Drive:
    """Set all six SLG motors: per SLG a direction and a maximum run time in ms.

    ``entries[i]`` is for SLG i in the order AB, AC, AD, BC, BD, CD.
    """

    TYPE = MsgType.DRIVE
    entries: tuple[tuple[Direction, int], ...]

    def pack(self) -> bytes:
        if len(self.entries) != SLG_COUNT:
            raise ProtocolError(f"DRIVE needs {SLG_COUNT} entries, got {len(self.entries)}")
        out = bytearray()
        for index, (direction, duration_ms) in enumerate(self.entries):
            check_drive_entry(index, int(direction), duration_ms)
            out += struct.pack("<BH", int(direction), duration_ms)
        return bytes(out)


@dataclass(frozen=True, slots=True)
class ConnectorCommand:
    """Run a connector sequence. LOCK: thrust, rotate, hold times; RELEASE: t1 only."""

    TYPE = MsgType.CONNECTOR
    connector: int
    action: ConnectorAction
    t1_ms: int = 0
    t2_ms: int = 0
    t3_ms: int = 0

    def pack(self) -> bytes:
        check_connector(self.connector, int(self.action), self.t1_ms, self.t2_ms, self.t3_ms)
        return struct.pack(
            "<BBHHH", self.connector, int(self.action), self.t1_ms, self.t2_ms, self.t3_ms
        )


@dataclass(frozen=True, slots=True)
class Segment:
    """A setpoint segment: from ``t0_ms`` to ``t1_ms`` (device clock) the SLGs of
    ``mask`` are driven towards ``target`` (AS5600 RAW ANGLE counts, SLG order)."""

    TYPE = MsgType.SEGMENT
    segment_id: int
    t0_ms: int
    t1_ms: int
    mask: int
    target: tuple[int, ...]

    def pack(self) -> bytes:
        check_segment(self.t0_ms, self.t1_ms, self.mask, self.target)
        return struct.pack(
            "<HIIB6H", self.segment_id & 0xFFFF, self.t0_ms, self.t1_ms, self.mask, *self.target
        )


@dataclass(frozen=True, slots=True)
class Halt:
    """Empty the segment queue: every tracked SLG motor off, no fault latched."""

    TYPE = MsgType.HALT

    def pack(self) -> bytes:
        return b""


@dataclass(frozen=True, slots=True)
class Ack:
    TYPE = MsgType.ACK
    acked_type: int
    faults: Fault = Fault.NONE

    def pack(self) -> bytes:
        return struct.pack("<BH", self.acked_type, int(self.faults))


@dataclass(frozen=True, slots=True)
class Nack:
    TYPE = MsgType.NACK
    nacked_type: int
    reason: NackReason
    faults: Fault = Fault.NONE

    def pack(self) -> bytes:
        return struct.pack("<BBH", self.nacked_type, int(self.reason), int(self.faults))


@dataclass(frozen=True, slots=True)
class Hello:
    """Sent once by the device after every reset (and as INFO in reply to OPEN)."""

    TYPE = MsgType.HELLO
    module_id: str
    firmware: tuple[int, int, int] = (2, 0, 0)
    reset_cause: ResetCause = ResetCause.POWER_ON
    motor_mask: int = (1 << MOTOR_COUNT) - 1

    def pack(self) -> bytes:
        raw = check_id(self.module_id.encode("ascii", "replace"), allow_empty=True)
        major, minor, patch = self.firmware
        head = struct.pack(
            "<BBBBHB", major, minor, patch, int(self.reset_cause), self.motor_mask, len(raw)
        )
        return head + raw

    @property
    def motors_fitted(self) -> tuple[bool, ...]:
        return tuple(bool(self.motor_mask >> i & 1) for i in range(MOTOR_COUNT))


@dataclass(frozen=True, slots=True)
class Info(Hello):
    TYPE = MsgType.INFO


@dataclass(frozen=True, slots=True)
class SensorReading:
    status: SensorStatus
    raw: int  # 12-bit AS5600 RAW ANGLE; 0xFFFF whenever status is not OK

    @property
    def ok(self) -> bool:
        return self.status == SensorStatus.OK


@dataclass(frozen=True, slots=True)
class State:
    TYPE = MsgType.STATE
    uptime_ms: int
    faults: Fault
    motors_on: int
    motors_reverse: int
    phases: tuple[ConnectorPhase, ...]
    sensors: tuple[SensorReading, ...] = field(default_factory=tuple)
    queued: int = 0
    """Segments in the queue, the active one included."""
    active_id: int = 0xFFFF
    """The id of the segment being tracked now (0xFFFF: none)."""
    rx_overruns: int = 0
    """Bytes the device lost on receipt since reset (saturates at 65535)."""
    rejected: int = 0
    """Implausible sensor readings rejected and re-read since reset (saturates)."""
    fault_slg: int = NO_SLG
    """The SLG whose stall or sensor fault is latched (0xFF: none)."""
    loops: int = 0
    """Control passes since reset, modulo 65536 (the tracking rate is its slope)."""

    def pack(self) -> bytes:
        out = bytearray(
            struct.pack(
                "<IHHH", self.uptime_ms, int(self.faults), self.motors_on, self.motors_reverse
            )
        )
        out += bytes(int(p) for p in self.phases)
        for reading in self.sensors:
            out += struct.pack("<BH", int(reading.status), reading.raw)
        out += struct.pack(
            "<BHHHBH",
            self.queued,
            self.active_id,
            min(self.rx_overruns, 0xFFFF),
            min(self.rejected, 0xFFFF),
            self.fault_slg,
            self.loops & 0xFFFF,
        )
        return bytes(out)


@dataclass(frozen=True, slots=True)
class Event:
    TYPE = MsgType.EVENT
    code: EventCode
    faults: Fault

    def pack(self) -> bytes:
        return struct.pack("<BH", int(self.code), int(self.faults))


Message = (
    Open
    | Ping
    | ReadState
    | Stop
    | ClearFaults
    | SetId
    | Drive
    | ConnectorCommand
    | Segment
    | Halt
    | Ack
    | Nack
    | Hello
    | Info
    | State
    | Event
)


# ------------------------------------------------------------------ decoding
def _need(frame: Frame, size: int) -> None:
    if len(frame.payload) != size:
        name = _type_name(frame.type)
        raise ProtocolError(f"{name} payload of {len(frame.payload)} bytes, expected {size}")


def _type_name(value: int) -> str:
    try:
        return MsgType(value).name
    except ValueError:
        return f"type 0x{value:02X}"


def _enum(cls: type[enum.IntEnum], value: int, what: str) -> int:
    try:
        return cls(value)
    except ValueError as exc:
        raise ProtocolError(f"{what} {value} is not a known {cls.__name__}") from exc


def _decode_hello(frame: Frame, cls: type[Hello]) -> Hello:
    if len(frame.payload) < 7:
        raise ProtocolError(f"{_type_name(frame.type)} payload shorter than 7 bytes")
    major, minor, patch, cause, mask, n = struct.unpack_from("<BBBBHB", frame.payload)
    _need(frame, 7 + n)
    raw = check_id(frame.payload[7:], allow_empty=True)
    return cls(raw.decode("ascii"), (major, minor, patch), ResetCause(cause & 0x1F), mask)


def _decode_state(frame: Frame) -> State:
    _need(frame, 42)
    uptime, faults, on, rev = struct.unpack_from("<IHHH", frame.payload)
    phases = tuple(
        ConnectorPhase(_enum(ConnectorPhase, b, "connector phase")) for b in frame.payload[10:14]
    )
    sensors = []
    for i in range(SLG_COUNT):
        status, raw = struct.unpack_from("<BH", frame.payload, 14 + 3 * i)
        sensors.append(SensorReading(SensorStatus(_enum(SensorStatus, status, "status")), raw))
    queued, active, overruns, rejected, fault_slg, loops = struct.unpack_from(
        "<BHHHBH", frame.payload, 32
    )
    return State(
        uptime,
        Fault(faults),
        on,
        rev,
        phases,
        tuple(sensors),
        queued,
        active,
        overruns,
        rejected,
        fault_slg,
        loops,
    )


def _decode_segment(frame: Frame) -> Segment:
    _need(frame, 23)
    segment_id, t0, t1, mask, *target = struct.unpack("<HIIB6H", frame.payload)
    check_segment(t0, t1, mask, tuple(target))
    return Segment(segment_id, t0, t1, mask, tuple(target))


def _decode_drive(frame: Frame) -> Drive:
    _need(frame, 3 * SLG_COUNT)
    entries = []
    for i in range(SLG_COUNT):
        direction, duration = struct.unpack_from("<BH", frame.payload, 3 * i)
        check_drive_entry(i, direction, duration)
        entries.append((Direction(direction), duration))
    return Drive(tuple(entries))


def _decode_connector(frame: Frame) -> ConnectorCommand:
    _need(frame, 8)
    connector, action, t1, t2, t3 = struct.unpack("<BBHHH", frame.payload)
    check_connector(connector, action, t1, t2, t3)
    return ConnectorCommand(connector, ConnectorAction(action), t1, t2, t3)


def _decode_set_id(frame: Frame) -> SetId:
    if not frame.payload:
        raise ProtocolError("SET_ID payload is empty")
    _need(frame, 1 + frame.payload[0])
    return SetId(check_id(frame.payload[1:], allow_empty=False).decode("ascii"))


def decode_message(frame: Frame) -> Message:
    """Interpret a frame's payload by its type.

    Raises:
        ProtocolError: unknown type, wrong payload length or out-of-range field.
    """
    kind = _enum(MsgType, frame.type, "message type")
    empty: dict[MsgType, type[Open | Ping | ReadState | Stop | Halt]] = {
        MsgType.OPEN: Open,
        MsgType.PING: Ping,
        MsgType.READ_STATE: ReadState,
        MsgType.STOP: Stop,
        MsgType.HALT: Halt,
    }
    if kind in empty:
        _need(frame, 0)
        return empty[MsgType(kind)]()
    p = frame.payload
    match kind:
        case MsgType.CLEAR_FAULTS:
            _need(frame, 2)
            return ClearFaults(Fault(struct.unpack("<H", p)[0] & int(FAULTS_DEFINED)))
        case MsgType.SET_ID:
            return _decode_set_id(frame)
        case MsgType.DRIVE:
            return _decode_drive(frame)
        case MsgType.CONNECTOR:
            return _decode_connector(frame)
        case MsgType.SEGMENT:
            return _decode_segment(frame)
        case MsgType.ACK:
            _need(frame, 3)
            acked, faults = struct.unpack("<BH", p)
            return Ack(acked, Fault(faults))
        case MsgType.NACK:
            _need(frame, 4)
            nacked, reason, faults = struct.unpack("<BBH", p)
            return Nack(nacked, NackReason(_enum(NackReason, reason, "NACK reason")), Fault(faults))
        case MsgType.HELLO:
            return _decode_hello(frame, Hello)
        case MsgType.INFO:
            return _decode_hello(frame, Info)
        case MsgType.STATE:
            return _decode_state(frame)
        case MsgType.EVENT:
            _need(frame, 3)
            code, faults = struct.unpack("<BH", p)
            return Event(EventCode(_enum(EventCode, code, "event code")), Fault(faults))
    raise ProtocolError(f"message type 0x{frame.type:02X} has no decoder")  # pragma: no cover


def encode_message(seq: int, message: Message) -> bytes:
    """The wire bytes (delimiter included) for ``message`` with sequence number ``seq``."""
    return encode_frame(Frame(seq=seq, type=int(message.TYPE), payload=message.pack()))
