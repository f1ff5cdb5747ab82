"""The firmware's codec (firmware/codec/*.c), built for the host, against the vectors.

The same C sources go into the AVR image; here they are compiled into a shared
library and driven through ctypes with docs/protocol_vectors.json, the contract the
Python codec is also tested against.
"""

from __future__ import annotations

import ctypes
import json
from pathlib import Path
from typing import Any

import pytest
from hypothesis import given
from hypothesis import strategies as st

from hw_bridge.firmware_sim import build_firmware
from hw_bridge.framing import Frame, FrameDecoder, encode_frame
from tests.system_tools import need_tool

pytestmark = pytest.mark.firmware

VECTORS: dict[str, Any] = json.loads(
    (Path(__file__).resolve().parents[1] / "docs" / "protocol_vectors.json").read_text()
)
RX_FRAME, RX_EMPTY, RX_OVERFLOW, RX_COBS, RX_LENGTH, RX_CRC = 1, 2, 3, 4, 5, 6
RX_ERRORS = {"cobs": RX_COBS, "length": RX_LENGTH, "crc": RX_CRC}


class FrameT(ctypes.Structure):
    _fields_ = (
        ("version", ctypes.c_uint8),
        ("seq", ctypes.c_uint8),
        ("type", ctypes.c_uint8),
        ("len", ctypes.c_uint8),
        ("payload", ctypes.c_uint8 * 59),
    )


class FrameRx(ctypes.Structure):
    _fields_ = (("buf", ctypes.c_uint8 * 65), ("len", ctypes.c_uint8), ("overflow", ctypes.c_uint8))


class DriveCmd(ctypes.Structure):
    _fields_ = (("dir", ctypes.c_uint8 * 6), ("duration_ms", ctypes.c_uint16 * 6))


class ConnectorCmd(ctypes.Structure):
    _fields_ = (
        ("connector", ctypes.c_uint8),
        ("action", ctypes.c_uint8),
        ("t1_ms", ctypes.c_uint16),
        ("t2_ms", ctypes.c_uint16),
        ("t3_ms", ctypes.c_uint16),
    )


class ModuleId(ctypes.Structure):
    _fields_ = (("len", ctypes.c_uint8), ("id", ctypes.c_char * 16))


class SegmentT(ctypes.Structure):
    _fields_ = (
        ("id", ctypes.c_uint16),
        ("t0_ms", ctypes.c_uint32),
        ("t1_ms", ctypes.c_uint32),
        ("mask", ctypes.c_uint8),
        ("target", ctypes.c_uint16 * 6),
    )


class CommandUnion(ctypes.Union):
    _fields_ = (
        ("clear_mask", ctypes.c_uint16),
        ("set_id", ModuleId),
        ("drive", DriveCmd),
        ("connector", ConnectorCmd),
        ("segment", SegmentT),
    )


class Command(ctypes.Structure):
    _fields_ = (("type", ctypes.c_uint8), ("u", CommandUnion))


class HelloT(ctypes.Structure):
    _fields_ = (
        ("fw", ctypes.c_uint8 * 3),
        ("reset_cause", ctypes.c_uint8),
        ("motor_mask", ctypes.c_uint16),
        ("id", ModuleId),
    )


class StateT(ctypes.Structure):
    _fields_ = (
        ("uptime_ms", ctypes.c_uint32),
        ("faults", ctypes.c_uint16),
        ("motors_on", ctypes.c_uint16),
        ("motors_reverse", ctypes.c_uint16),
        ("phase", ctypes.c_uint8 * 4),
        ("status", ctypes.c_uint8 * 6),
        ("raw", ctypes.c_uint16 * 6),
        ("queued", ctypes.c_uint8),
        ("active_id", ctypes.c_uint16),
        ("rx_overruns", ctypes.c_uint16),
        ("rejected", ctypes.c_uint16),
        ("fault_slg", ctypes.c_uint8),
        ("loops", ctypes.c_uint16),
    )


@pytest.fixture(scope="module")
def lib() -> ctypes.CDLL:
    need_tool("avr-gcc", "gcc-avr")
    return ctypes.CDLL(str(build_firmware().codec_library))


def _buf(data: bytes) -> ctypes.Array[ctypes.c_uint8]:
    return (ctypes.c_uint8 * max(len(data), 1)).from_buffer_copy(data or b"\0")


def c_encode(lib: ctypes.CDLL, seq: int, type_: int, payload: bytes) -> bytes:
    out = (ctypes.c_uint8 * 66)()
    n = lib.frame_encode(seq, type_, _buf(payload), len(payload), out)
    return bytes(out[:n])


def c_receive(lib: ctypes.CDLL, data: bytes) -> list[tuple[int, FrameT]]:
    """Feed bytes one at a time; every result other than RX_NONE, with its frame."""
    rx = FrameRx()
    lib.frame_rx_init(ctypes.byref(rx))
    results = []
    for byte in data:
        frame = FrameT()
        r = lib.frame_rx_feed(ctypes.byref(rx), byte, ctypes.byref(frame))
        if r:
            results.append((r, frame))
    return results


def test_crc_vectors(lib: ctypes.CDLL) -> None:
    lib.crc16_ccitt_false.restype = ctypes.c_uint16
    for case in VECTORS["crc"]:
        data = bytes.fromhex(case["data_hex"])
        assert lib.crc16_ccitt_false(_buf(data), len(data)) == case["crc"]


def test_cobs_vectors(lib: ctypes.CDLL) -> None:
    lib.cobs_decode.restype = ctypes.c_long
    for case in VECTORS["cobs"]:
        data, enc = bytes.fromhex(case["data_hex"]), bytes.fromhex(case["encoded_hex"])
        out = (ctypes.c_uint8 * 300)()
        assert bytes(out[: lib.cobs_encode(_buf(data), len(data), out)]) == enc
        assert bytes(out[: lib.cobs_decode(_buf(enc), len(enc), out, 300)]) == data


@pytest.mark.parametrize("case", VECTORS["frames"], ids=lambda c: c["name"])
def test_frame_vectors_encode_and_receive(lib: ctypes.CDLL, case: dict[str, Any]) -> None:
    payload = bytes.fromhex(case["payload_hex"])
    wire = bytes.fromhex(case["wire_hex"])
    assert c_encode(lib, case["seq"], case["type"], payload) == wire
    ((result, frame),) = c_receive(lib, wire)
    assert result == RX_FRAME
    assert (frame.version, frame.seq, frame.type) == (2, case["seq"], case["type"])
    assert bytes(frame.payload[: frame.len]) == payload


@pytest.mark.parametrize("case", VECTORS["invalid"], ids=lambda c: c["name"])
def test_invalid_vectors_are_refused_as_published(lib: ctypes.CDLL, case: dict[str, Any]) -> None:
    results = c_receive(lib, bytes.fromhex(case["wire_hex"]))
    error = case["error"]
    if error in RX_ERRORS:
        # A 66-byte frame is refused before decoding: the receiver overflows.
        expected = {RX_ERRORS[error], RX_OVERFLOW} if error == "length" else {RX_ERRORS[error]}
        assert len(results) == 1 and results[0][0] in expected
        return
    ((result, frame),) = results
    assert result == RX_FRAME
    if error == "version":
        assert frame.version == 1  # an older host's frame: the device refuses it
        return
    command = Command()
    reason = lib.wire_parse_command(ctypes.byref(frame), ctypes.byref(command))
    reply_payload = bytes.fromhex(case["reply"]["payload_hex"])
    assert reason == reply_payload[1]  # NACK(nacked_type, reason, faults)


def test_stream_vector_yields_exactly_its_frames(lib: ctypes.CDLL) -> None:
    stream = VECTORS["stream"]
    results = c_receive(lib, bytes.fromhex(stream["wire_hex"]))
    assert [r for r, _ in results] == [RX_OVERFLOW, RX_EMPTY, RX_FRAME, RX_FRAME]
    got = [(f.seq, f.type, bytes(f.payload[: f.len]).hex()) for r, f in results if r == RX_FRAME]
    assert got == [(f["seq"], f["type"], f["payload_hex"]) for f in stream["frames"]]


def _vector(name: str) -> dict[str, Any]:
    return next(f for f in VECTORS["frames"] if f["name"] == name)


def _parse(lib: ctypes.CDLL, name: str) -> Command:
    ((_, frame),) = c_receive(lib, bytes.fromhex(_vector(name)["wire_hex"]))
    command = Command()
    assert lib.wire_parse_command(ctypes.byref(frame), ctypes.byref(command)) == 0
    return command


def test_commands_parse_to_the_published_fields(lib: ctypes.CDLL) -> None:
    drive = _parse(lib, "drive_mixed").u.drive
    entries = _vector("drive_mixed")["fields"]["entries"]
    assert [[drive.dir[i], drive.duration_ms[i]] for i in range(6)] == entries
    conn = _parse(lib, "connector_lock_c").u.connector
    fields = _vector("connector_lock_c")["fields"]
    assert (conn.connector, conn.action, conn.t1_ms, conn.t2_ms, conn.t3_ms) == (
        fields["connector"],
        fields["action"],
        fields["t1_ms"],
        fields["t2_ms"],
        fields["t3_ms"],
    )
    assert _parse(lib, "clear_faults").u.clear_mask == 3
    set_id = _parse(lib, "set_id").u.set_id
    assert set_id.id[: set_id.len] == b"m1"
    for name in ("segment_all_six", "segment_local_c"):
        seg, want = _parse(lib, name).u.segment, _vector(name)["fields"]
        assert (seg.id, seg.t0_ms, seg.t1_ms, seg.mask, list(seg.target)) == (
            want["segment_id"],
            want["t0_ms"],
            want["t1_ms"],
            want["mask"],
            want["target"],
        )


@pytest.mark.parametrize(
    ("type_", "payload", "reason"),
    [
        (0x12, bytes([0, 0, 1, 0, 0, 0, 0, 0]), 3),  # abort with a time
        (0x12, bytes([0, 2, 10, 0, 1, 0, 0, 0]), 3),  # release with t2
        (0x12, bytes([0, 7, 10, 0, 0, 0, 0, 0]), 3),  # unknown action
        (0x12, bytes([4, 1, 10, 0, 0, 0, 0, 0]), 3),  # connector index 4
        (0x12, bytes([0, 1, 0x89, 0x13, 0, 0, 0, 0]), 3),  # t1 = 5001 ms
        (0x12, bytes([0, 1, 10, 0]), 2),  # short payload
        (0x05, bytes([3]) + b"m1", 2),  # id length byte disagrees
        (0x05, bytes([2]) + b"m!", 3),  # character outside the id alphabet
        (0x04, b"", 2),  # CLEAR_FAULTS without its mask
        (0x13, bytes(22), 2),  # SEGMENT one byte short
        (0x13, bytes(2) + bytes([5, 0, 0, 0, 5, 0, 0, 0, 1]) + bytes(12), 3),  # empty window
        (0x13, bytes(2) + bytes([0, 0, 0, 0, 5, 0, 0, 0, 0x40]) + bytes(12), 3),  # SLG bit 6
        (0x13, bytes(2) + bytes([0, 0, 0, 0, 5, 0, 0, 0, 1]) + b"\x00\x10" + bytes(10), 3),
    ],
)
def test_bad_commands_are_refused_with_the_right_reason(
    lib: ctypes.CDLL, type_: int, payload: bytes, reason: int
) -> None:
    frame = FrameT(version=2, seq=1, type=type_, len=len(payload))
    frame.payload[: len(payload)] = payload
    assert lib.wire_parse_command(ctypes.byref(frame), ctypes.byref(Command())) == reason


def _payload(lib: ctypes.CDLL, fn: str, *args: Any) -> bytes:
    out = (ctypes.c_uint8 * 59)()
    n = getattr(lib, fn)(out, *args)
    return bytes(out[:n])


def _module_id(text: str) -> ModuleId:
    return ModuleId(len(text), text.encode())


def test_replies_encode_to_the_published_payloads(lib: ctypes.CDLL) -> None:
    for f in VECTORS["frames"]:
        fields, want = f["fields"], bytes.fromhex(f["payload_hex"])
        if f["kind"] == "Ack":
            assert _payload(lib, "wire_ack", fields["acked_type"], fields["faults"]) == want
        elif f["kind"] == "Nack":
            args = (fields["nacked_type"], fields["reason"], fields["faults"])
            assert _payload(lib, "wire_nack", *args) == want
        elif f["kind"] == "Event":
            assert _payload(lib, "wire_event", fields["code"], fields["faults"]) == want
        elif f["kind"] in ("Hello", "Info"):
            hello = HelloT((ctypes.c_uint8 * 3)(*fields["firmware"]), fields["reset_cause"])
            hello.motor_mask, hello.id = fields["motor_mask"], _module_id(fields["module_id"])
            assert _payload(lib, "wire_hello", ctypes.byref(hello)) == want
        elif f["kind"] == "State":
            s = StateT(fields["uptime_ms"], fields["faults"], fields["motors_on"])
            s.motors_reverse = fields["motors_reverse"]
            s.phase[:] = fields["phases"]
            s.status[:] = [r["status"] for r in fields["sensors"]]
            # A stale angle behind a failed status must never go out: 0xFFFF instead.
            s.raw[:] = [r["raw"] if r["status"] == 0 else 1234 for r in fields["sensors"]]
            s.queued, s.active_id = fields["queued"], fields["active_id"]
            s.rx_overruns, s.rejected = fields["rx_overruns"], fields["rejected"]
            s.fault_slg, s.loops = fields["fault_slg"], fields["loops"]
            assert _payload(lib, "wire_state", ctypes.byref(s)) == want


@given(
    seq=st.integers(0, 255),
    type_=st.integers(0, 255),
    payload=st.binary(max_size=59),
)
def test_c_and_python_frames_agree(lib: ctypes.CDLL, seq: int, type_: int, payload: bytes) -> None:
    wire = c_encode(lib, seq, type_, payload)
    assert wire == encode_frame(Frame(seq=seq, type=type_, payload=payload))
    assert FrameDecoder().feed(wire) == [Frame(seq=seq, type=type_, payload=payload)]
    ((result, frame),) = c_receive(lib, wire)
    assert result == RX_FRAME and bytes(frame.payload[: frame.len]) == payload


@given(data=st.binary(max_size=200))
def test_c_receiver_matches_python_on_any_bytes(lib: ctypes.CDLL, data: bytes) -> None:
    python = [(f.version, f.seq, f.type, f.payload) for f in FrameDecoder().feed(data)]
    c = [
        (f.version, f.seq, f.type, bytes(f.payload[: f.len]))
        for r, f in c_receive(lib, data)
        if r == RX_FRAME
    ]
    assert c == python
