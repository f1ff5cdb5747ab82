"""The codec against the published vectors, plus round trips and fuzzing."""

from __future__ import annotations

import contextlib
import json
from pathlib import Path
from typing import Any

import pytest
from hypothesis import given
from hypothesis import strategies as st

from hw_bridge.framing import (
    MAX_PAYLOAD_SIZE,
    Frame,
    FrameDecoder,
    cobs_decode,
    cobs_encode,
    crc16_ccitt_false,
    decode_body,
    encode_body,
    encode_frame,
)
from hw_bridge.messages import (
    ConnectorAction,
    ConnectorCommand,
    Direction,
    Drive,
    MsgType,
    decode_message,
    encode_message,
)
from hw_bridge.vectors import build_vectors, message_fields
from topology.errors import ProtocolError

VECTORS_PATH = Path(__file__).resolve().parents[1] / "docs" / "protocol_vectors.json"
VECTORS: dict[str, Any] = json.loads(VECTORS_PATH.read_text())


def test_published_vectors_match_the_reference_codec() -> None:
    # The file is the contract with the firmware: it must be exactly what the codec makes.
    assert build_vectors() == VECTORS


@pytest.mark.parametrize("case", VECTORS["crc"], ids=lambda c: c["data_hex"] or "empty")
def test_crc_vectors(case: dict[str, Any]) -> None:
    assert crc16_ccitt_false(bytes.fromhex(case["data_hex"])) == case["crc"]


def test_crc_check_value_is_ccitt_false() -> None:
    assert crc16_ccitt_false(b"123456789") == 0x29B1


@pytest.mark.parametrize("case", VECTORS["cobs"], ids=lambda c: c["data_hex"][:12] or "empty")
def test_cobs_vectors(case: dict[str, Any]) -> None:
    data = bytes.fromhex(case["data_hex"])
    assert cobs_encode(data).hex() == case["encoded_hex"]
    assert cobs_decode(bytes.fromhex(case["encoded_hex"])) == data


@pytest.mark.parametrize("case", VECTORS["frames"], ids=lambda c: c["name"])
def test_frame_vectors_decode_to_their_fields(case: dict[str, Any]) -> None:
    wire = bytes.fromhex(case["wire_hex"])
    assert wire[-1] == 0 and 0 not in wire[:-1]
    (frame,) = FrameDecoder().feed(wire)
    assert (frame.seq, frame.type, frame.payload.hex()) == (
        case["seq"],
        case["type"],
        case["payload_hex"],
    )
    message = decode_message(frame)
    assert type(message).__name__ == case["kind"]
    assert message_fields(message) == case["fields"]
    assert encode_message(case["seq"], message).hex() == case["wire_hex"]


@pytest.mark.parametrize("case", VECTORS["invalid"], ids=lambda c: c["name"])
def test_invalid_vectors(case: dict[str, Any]) -> None:
    wire = bytes.fromhex(case["wire_hex"])
    decoder = FrameDecoder()
    frames = decoder.feed(wire)
    if case["error"] in ("crc", "length", "cobs"):
        assert frames == []
        assert sum(decoder.errors.values()) == 1
        with pytest.raises(ProtocolError):
            decode_body(cobs_decode(wire[:-1]))
    elif case["error"] == "version":
        (frame,) = frames
        assert frame.version == 1
    else:
        (frame,) = frames
        with pytest.raises(ProtocolError):
            decode_message(frame)


def test_stream_vector_resynchronises_after_garbage() -> None:
    stream = VECTORS["stream"]
    frames = FrameDecoder().feed(bytes.fromhex(stream["wire_hex"]))
    got = [{"seq": f.seq, "type": f.type, "payload_hex": f.payload.hex()} for f in frames]
    assert got == stream["frames"]


def test_one_byte_at_a_time_gives_the_same_frames() -> None:
    wire = b"".join(bytes.fromhex(c["wire_hex"]) for c in VECTORS["frames"])
    decoder = FrameDecoder()
    frames = [f for i in range(len(wire)) for f in decoder.feed(wire[i : i + 1])]
    assert len(frames) == len(VECTORS["frames"])


def test_payload_limit() -> None:
    Frame(seq=0, type=1, payload=bytes(MAX_PAYLOAD_SIZE))
    with pytest.raises(ProtocolError, match="exceeds 59"):
        Frame(seq=0, type=1, payload=bytes(MAX_PAYLOAD_SIZE + 1))


def test_drive_refuses_out_of_range_durations() -> None:
    with pytest.raises(ProtocolError, match=r"entry 2: duration 2001"):
        Drive(
            ((Direction.OFF, 0),) * 2 + ((Direction.EXTEND, 2001),) + ((Direction.OFF, 0),) * 3
        ).pack()
    with pytest.raises(ProtocolError, match="OFF must carry duration 0"):
        Drive(((Direction.OFF, 5),) + ((Direction.OFF, 0),) * 5).pack()


def test_connector_release_needs_a_time() -> None:
    with pytest.raises(ProtocolError, match="RELEASE"):
        ConnectorCommand(0, ConnectorAction.RELEASE, 0).pack()


@given(st.binary(max_size=300))
def test_cobs_round_trip(data: bytes) -> None:
    encoded = cobs_encode(data)
    assert 0 not in encoded
    assert cobs_decode(encoded) == data


@given(st.integers(0, 255), st.integers(0, 255), st.binary(max_size=MAX_PAYLOAD_SIZE))
def test_frame_round_trip(seq: int, type_: int, payload: bytes) -> None:
    frame = Frame(seq=seq, type=type_, payload=payload)
    wire = encode_frame(frame)
    assert len(wire) <= 66
    assert FrameDecoder().feed(wire) == [frame]


@given(st.binary(max_size=400), st.integers(0, 255))
def test_garbage_never_crashes_and_a_good_frame_survives(garbage: bytes, seq: int) -> None:
    decoder = FrameDecoder()
    for frame in decoder.feed(garbage):
        # Garbage may decode only as a frame with a valid CRC; decoding its message
        # either works or raises ProtocolError, nothing else.
        with contextlib.suppress(ProtocolError):
            decode_message(frame)
    good = Frame(seq=seq, type=int(MsgType.PING))
    assert decoder.feed(b"\x00" + encode_frame(good)) == [good]


@given(st.binary(min_size=1, max_size=MAX_PAYLOAD_SIZE), st.integers(0, 64 * 8 - 1))
def test_single_bit_flip_is_always_detected(payload: bytes, bit: int) -> None:
    frame = Frame(seq=3, type=int(MsgType.DRIVE), payload=payload)
    body = bytearray(encode_body(frame))
    bit %= len(body) * 8
    body[bit // 8] ^= 1 << (bit % 8)
    with pytest.raises(ProtocolError):
        decode_body(bytes(body))
