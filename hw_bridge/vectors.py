"""The published protocol test vectors (``docs/protocol_vectors.json``).

``build_vectors()`` derives every vector from the reference codec; the test suite
checks that the published file equals it, and the firmware's tests read the file.
Regenerate with ``python -m hw_bridge.vectors > docs/protocol_vectors.json`` (only
when the protocol changes, which the changelog in docs/protocol.md must record).
"""

from __future__ import annotations

import dataclasses
import enum
import json
import sys
from typing import Any

from .framing import Frame, cobs_encode, crc16_ccitt_false, encode_body, encode_frame
from .messages import (
    Ack,
    ClearFaults,
    ConnectorAction,
    ConnectorCommand,
    ConnectorPhase,
    Direction,
    Drive,
    Event,
    EventCode,
    Fault,
    Halt,
    Hello,
    Info,
    Message,
    Nack,
    NackReason,
    Open,
    Ping,
    ReadState,
    ResetCause,
    Segment,
    SensorReading,
    SensorStatus,
    SetId,
    State,
    Stop,
)

__all__ = ["build_vectors", "message_fields"]

_OFF = (Direction.OFF, 0)


def message_fields(message: Message) -> dict[str, Any]:
    """The message's fields as plain JSON numbers, strings and lists."""

    def plain(value: Any) -> Any:
        if isinstance(value, enum.Enum):
            return int(value.value)
        if dataclasses.is_dataclass(value) and not isinstance(value, type):
            return {f.name: plain(getattr(value, f.name)) for f in dataclasses.fields(value)}
        if isinstance(value, tuple | list):
            return [plain(v) for v in value]
        return value

    fields = plain(message)
    assert isinstance(fields, dict)
    return fields


def _examples() -> list[tuple[str, int, Message]]:
    sensors = tuple(SensorReading(SensorStatus.OK, raw) for raw in (796, 797, 1593, 228, 910, 1024))
    mixed = (
        SensorReading(SensorStatus.OK, 796),
        SensorReading(SensorStatus.MUX_NACK, 0xFFFF),
        SensorReading(SensorStatus.SENSOR_NACK, 0xFFFF),
        SensorReading(SensorStatus.NO_MAGNET, 0xFFFF),
        SensorReading(SensorStatus.OK, 0),
        SensorReading(SensorStatus.NOT_FITTED, 0xFFFF),
    )
    idle = (ConnectorPhase.IDLE,) * 4
    return [
        ("open", 0, Open()),
        ("ping", 1, Ping()),
        ("read_state", 2, ReadState()),
        ("clear_faults", 3, ClearFaults(Fault.DEADMAN | Fault.ESTOP)),
        ("set_id", 4, SetId("m1")),
        ("stop", 5, Stop()),
        ("drive_all_off", 6, Drive((_OFF,) * 6)),
        (
            "drive_mixed",
            7,
            Drive(
                (
                    (Direction.EXTEND, 120),
                    _OFF,
                    (Direction.CONTRACT, 2000),
                    (Direction.EXTEND, 1),
                    _OFF,
                    (Direction.CONTRACT, 256),
                )
            ),
        ),
        ("connector_lock_c", 8, ConnectorCommand(2, ConnectorAction.LOCK, 800, 500, 300)),
        ("connector_release_a", 9, ConnectorCommand(0, ConnectorAction.RELEASE, 1200)),
        ("connector_abort_d", 10, ConnectorCommand(3, ConnectorAction.ABORT)),
        (
            "segment_all_six",
            14,
            Segment(7, 120_000, 120_200, 0x3F, (796, 797, 1593, 228, 910, 1024)),
        ),
        ("segment_local_c", 15, Segment(0xFFFE, 0x01020304, 0x01020400, 0b100110, (0,) * 6)),
        ("halt", 16, Halt()),
        ("nack_late", 14, Nack(0x13, NackReason.LATE, Fault.NONE)),
        ("seq_wraps_255", 255, Ping()),
        ("seq_zero_byte_0x00_in_body", 0, Ack(0x00, Fault.NONE)),
        ("ack_drive", 7, Ack(0x11, Fault.NONE)),
        ("ack_stop_estop", 5, Ack(0x10, Fault.ESTOP)),
        ("nack_fault_latched", 12, Nack(0x11, NackReason.FAULT_LATCHED, Fault.DEADMAN)),
        ("nack_stale_seq", 200, Nack(0x02, NackReason.STALE_SEQ, Fault.NONE)),
        ("hello_power_on", 0, Hello("m1", (2, 0, 0), ResetCause.POWER_ON, 0x03FF)),
        (
            "hello_watchdog_no_bc",
            1,
            Hello("module-16chars-x", (1, 2, 3), ResetCause.WATCHDOG, 0x03F7),
        ),
        ("hello_no_id", 0, Hello("", (2, 0, 0), ResetCause.EXTERNAL, 0x03FF)),
        ("info", 0, Info("m2", (2, 0, 0), ResetCause.EXTERNAL, 0x03FF)),
        ("state_idle", 2, State(123456, Fault.NONE, 0, 0, idle, sensors)),
        (
            "state_tracking_stalled",
            6,
            State(
                98765,
                Fault.STALL,
                0,
                0,
                idle,
                (*sensors[:3], SensorReading(SensorStatus.IMPLAUSIBLE, 0xFFFF), *sensors[4:]),
                3,
                0x1234,
                17,
                260,
                3,
                0xBEEF,
            ),
        ),
        (
            "state_running_faulty_sensors",
            3,
            State(
                0xFFFFFFFF,
                Fault.DEADMAN,
                0b0100000101,
                0b0000000100,
                (
                    ConnectorPhase.IDLE,
                    ConnectorPhase.LOCKED,
                    ConnectorPhase.ROTATE,
                    ConnectorPhase.ABORTED,
                ),
                mixed,
            ),
        ),
        ("event_deadman", 4, Event(EventCode.DEADMAN_TRIPPED, Fault.DEADMAN)),
    ]


def _frame_vector(name: str, seq: int, message: Message) -> dict[str, Any]:
    frame = Frame(seq=seq, type=int(message.TYPE), payload=message.pack())
    return {
        "name": name,
        "kind": type(message).__name__,
        "seq": seq,
        "type": int(message.TYPE),
        "payload_hex": frame.payload.hex(),
        "body_hex": encode_body(frame).hex(),
        "wire_hex": encode_frame(frame).hex(),
        "fields": message_fields(message),
    }


def _raw_wire(version: int, seq: int, type_: int, payload: bytes) -> str:
    head = bytes((version, seq, type_)) + payload
    body = head + crc16_ccitt_false(head).to_bytes(2, "little")
    return (cobs_encode(body) + b"\x00").hex()


def _invalid_frames() -> list[dict[str, Any]]:
    good = bytearray(encode_body(Frame(seq=1, type=0x02)))
    bad_crc = bytes(good[:-1]) + bytes([good[-1] ^ 0x01])
    long_body = bytes([2, 1, 0x02]) + bytes(range(1, 61))
    long_body += crc16_ccitt_false(long_body).to_bytes(2, "little")
    return [
        {
            "name": "crc_flipped",
            "wire_hex": (cobs_encode(bad_crc) + b"\x00").hex(),
            "error": "crc",
            "reply": None,
        },
        {
            "name": "too_short",
            "wire_hex": (cobs_encode(b"\x02\x01\x02\x00") + b"\x00").hex(),
            "error": "length",
            "reply": None,
        },
        {
            "name": "too_long_65_byte_body",
            "wire_hex": (cobs_encode(long_body) + b"\x00").hex(),
            "error": "length",
            "reply": None,
        },
        {
            "name": "cobs_code_past_end",
            "wire_hex": "05010102" + "00",
            "error": "cobs",
            "reply": None,
        },
        {
            "name": "version_1",
            "wire_hex": _raw_wire(1, 9, 0x02, b""),
            "error": "version",
            "reply": _frame_vector("nack_version", 9, Nack(0x02, NackReason.VERSION)),
        },
        {
            "name": "unknown_type_0x7f",
            "wire_hex": _raw_wire(2, 10, 0x7F, b""),
            "error": None,
            "reply": _frame_vector("nack_unknown", 10, Nack(0x7F, NackReason.UNKNOWN_TYPE)),
        },
        {
            "name": "ping_with_payload",
            "wire_hex": _raw_wire(2, 11, 0x02, b"\x00"),
            "error": None,
            "reply": _frame_vector("nack_length", 11, Nack(0x02, NackReason.BAD_LENGTH)),
        },
        {
            "name": "drive_extend_zero_ms",
            "wire_hex": _raw_wire(2, 12, 0x11, b"\x01\x00\x00" + b"\x00" * 15),
            "error": None,
            "reply": _frame_vector("nack_value", 12, Nack(0x11, NackReason.BAD_VALUE)),
        },
        {
            "name": "segment_empty_window",
            "wire_hex": _raw_wire(
                2, 14, 0x13, bytes.fromhex("0100" + "10270000" + "10270000" + "3f") + b"\0" * 12
            ),
            "error": None,
            "reply": _frame_vector("nack_value_3", 14, Nack(0x13, NackReason.BAD_VALUE)),
        },
        {
            "name": "drive_2001_ms",
            "wire_hex": _raw_wire(2, 13, 0x11, b"\x02\xd1\x07" + b"\x00" * 15),
            "error": None,
            "reply": _frame_vector("nack_value_2", 13, Nack(0x11, NackReason.BAD_VALUE)),
        },
    ]


def _stream() -> dict[str, Any]:
    garbage = bytes([0x55, 0xAA, 0x13, 0x37, 0xFF] * 20)
    frames = [Frame(seq=20, type=0x02), Frame(seq=21, type=0x03)]
    wire = garbage + b"\x00\x00" + b"".join(encode_frame(f) for f in frames)
    return {
        "description": "100 garbage bytes (an overflow), an empty frame, then two PINGs"
        " / READ_STATEs: the receiver yields exactly the two frames",
        "wire_hex": wire.hex(),
        "frames": [{"seq": f.seq, "type": f.type, "payload_hex": f.payload.hex()} for f in frames],
    }


def build_vectors() -> dict[str, Any]:
    """Every published vector, as the JSON document's structure."""
    cobs_cases = [
        b"",
        b"\x00",
        b"\x00\x00",
        b"\x11\x22\x00\x33",
        b"\x11\x22\x33\x44",
        b"\x11\x00\x00\x00",
        bytes(range(1, 65)),
    ]
    return {
        "format": "modur-protocol-vectors",
        "protocol_version": 2,
        "notes": "Hex strings, lowercase. wire_hex includes the 0x00 delimiter; body_hex is"
        " the decoded body (header, payload, CRC LSB first). See docs/protocol.md.",
        "crc": [
            {"data_hex": b"123456789".hex(), "crc": crc16_ccitt_false(b"123456789")},
            {"data_hex": "", "crc": crc16_ccitt_false(b"")},
            {"data_hex": "010002", "crc": crc16_ccitt_false(b"\x01\x00\x02")},
            {"data_hex": "020002", "crc": crc16_ccitt_false(b"\x02\x00\x02")},
        ],
        "cobs": [{"data_hex": c.hex(), "encoded_hex": cobs_encode(c).hex()} for c in cobs_cases],
        "frames": [_frame_vector(*example) for example in _examples()],
        "invalid": _invalid_frames(),
        "stream": _stream(),
    }


if __name__ == "__main__":  # pragma: no cover
    json.dump(build_vectors(), sys.stdout, indent=1)
    sys.stdout.write("\n")
