"""Wire framing of the MODUR bridge protocol: COBS, CRC-16/CCITT-FALSE, frame header.

Sans-I/O: these functions turn bytes into frames and frames into bytes; no port is
touched. The layout is specified in ``docs/protocol.md``::

    wire   = COBS(body) 0x00
    body   = version:u8  seq:u8  type:u8  payload:0..59 bytes  crc:u16 (LSB first)
    crc    = CRC-16/CCITT-FALSE over version, seq, type and payload

Example::

    >>> wire = encode_frame(Frame(seq=7, type=0x02, payload=b""))
    >>> FrameDecoder().feed(wire)[0].seq
    7
"""

from __future__ import annotations

import binascii
from collections import Counter
from dataclasses import dataclass

from topology.errors import ProtocolError

__all__ = [
    "HEADER_SIZE",
    "MAX_BODY_SIZE",
    "MAX_ENCODED_SIZE",
    "MAX_PAYLOAD_SIZE",
    "MIN_BODY_SIZE",
    "PROTOCOL_VERSION",
    "Frame",
    "FrameDecoder",
    "cobs_decode",
    "cobs_encode",
    "crc16_ccitt_false",
    "decode_body",
    "encode_body",
    "encode_frame",
]

PROTOCOL_VERSION = 2
HEADER_SIZE = 3
CRC_SIZE = 2
MIN_BODY_SIZE = HEADER_SIZE + CRC_SIZE
MAX_BODY_SIZE = 64
MAX_PAYLOAD_SIZE = MAX_BODY_SIZE - HEADER_SIZE - CRC_SIZE
# COBS adds one code byte per started block of 254 bytes: one for a 64-byte body.
MAX_ENCODED_SIZE = MAX_BODY_SIZE + 1


def crc16_ccitt_false(data: bytes) -> int:
    """CRC-16/CCITT-FALSE (poly 0x1021, init 0xFFFF, no reflection, xorout 0).

    >>> hex(crc16_ccitt_false(b"123456789"))
    '0x29b1'
    """
    return binascii.crc_hqx(data, 0xFFFF)


def cobs_encode(data: bytes) -> bytes:
    """Consistent Overhead Byte Stuffing: the result holds no 0x00 byte.

    The delimiter is not appended. ``len(result) == len(data) + 1`` for inputs shorter
    than 254 bytes.
    """
    out = bytearray([0])
    code_index = 0
    code = 1
    for byte in data:
        if byte == 0:
            out[code_index] = code
            code_index = len(out)
            out.append(0)
            code = 1
            continue
        out.append(byte)
        code += 1
        if code == 0xFF:
            out[code_index] = code
            code_index = len(out)
            out.append(0)
            code = 1
    out[code_index] = code
    return bytes(out)


def cobs_decode(data: bytes) -> bytes:
    """Inverse of :func:`cobs_encode` (without the delimiter).

    Raises:
        ProtocolError: a zero byte inside, or a code byte that runs past the end.
    """
    out = bytearray()
    index = 0
    n = len(data)
    while index < n:
        code = data[index]
        if code == 0:
            raise ProtocolError(f"COBS: zero byte at offset {index} inside a frame")
        end = index + code
        if end > n:
            raise ProtocolError(f"COBS: code {code} at offset {index} runs past the end")
        block = data[index + 1 : end]
        if 0 in block:
            raise ProtocolError("COBS: zero byte inside a frame")
        out += block
        index = end
        if code != 0xFF and index < n:
            out.append(0)
    return bytes(out)


@dataclass(frozen=True, slots=True)
class Frame:
    """One decoded frame: header fields and the raw payload (not yet interpreted)."""

    seq: int
    type: int
    payload: bytes = b""
    version: int = PROTOCOL_VERSION

    def __post_init__(self) -> None:
        for name, value in (("seq", self.seq), ("type", self.type), ("version", self.version)):
            if not 0 <= value <= 0xFF:
                raise ProtocolError(f"frame {name} {value} is not a byte")
        if len(self.payload) > MAX_PAYLOAD_SIZE:
            raise ProtocolError(
                f"payload of {len(self.payload)} bytes exceeds {MAX_PAYLOAD_SIZE} bytes"
            )


def encode_body(frame: Frame) -> bytes:
    """The decoded body: header, payload and CRC (LSB first, docs/protocol.md)."""
    head = bytes((frame.version, frame.seq, frame.type)) + frame.payload
    return head + crc16_ccitt_false(head).to_bytes(2, "little")


def encode_frame(frame: Frame) -> bytes:
    """The bytes on the wire for ``frame``, the 0x00 delimiter included."""
    return cobs_encode(encode_body(frame)) + b"\x00"


def decode_body(body: bytes) -> Frame:
    """Check length and CRC of a decoded body and split it into a :class:`Frame`.

    The version is returned, not checked: a receiver answers a frame of another
    version with its own error (docs/protocol.md, "Versions").

    Raises:
        ProtocolError: too short, too long, or the CRC does not match.
    """
    if not MIN_BODY_SIZE <= len(body) <= MAX_BODY_SIZE:
        raise ProtocolError(
            f"frame body of {len(body)} bytes, expected {MIN_BODY_SIZE}..{MAX_BODY_SIZE}"
        )
    got = int.from_bytes(body[-2:], "little")
    want = crc16_ccitt_false(body[:-2])
    if got != want:
        raise ProtocolError(f"CRC mismatch: frame says 0x{got:04X}, body gives 0x{want:04X}")
    return Frame(version=body[0], seq=body[1], type=body[2], payload=bytes(body[3:-2]))


class FrameDecoder:
    """Incremental receiver: feed it any chunk of bytes, get the complete valid frames.

    Invalid frames (COBS error, bad length, CRC) are dropped and counted in
    ``errors`` by reason; bytes beyond ``MAX_ENCODED_SIZE`` without a delimiter are
    discarded up to the next 0x00 (resynchronisation). Empty frames (repeated 0x00)
    are ignored silently.
    """

    def __init__(self) -> None:
        self._buffer = bytearray()
        self._overflow = False
        self.errors: Counter[str] = Counter()

    def reset(self) -> None:
        """Forget a partial frame (e.g. after the port was reopened)."""
        self._buffer.clear()
        self._overflow = False

    def feed(self, data: bytes) -> list[Frame]:
        """Consume ``data``; return the frames completed by it, in order."""
        frames: list[Frame] = []
        start = 0
        while True:
            end = data.find(0, start)
            chunk = data[start:] if end < 0 else data[start:end]
            if not self._overflow:
                self._buffer += chunk
                if len(self._buffer) > MAX_ENCODED_SIZE:
                    self._overflow = True
                    self._buffer.clear()
            if end < 0:
                return frames
            self._complete(frames)
            start = end + 1

    def _complete(self, frames: list[Frame]) -> None:
        if self._overflow:
            self.errors["overflow"] += 1
        elif self._buffer:
            try:
                frames.append(decode_body(cobs_decode(bytes(self._buffer))))
            except ProtocolError as exc:
                self.errors[_reason(exc)] += 1
        self._buffer.clear()
        self._overflow = False


def _reason(exc: ProtocolError) -> str:
    text = str(exc)
    if text.startswith("COBS"):
        return "cobs"
    if text.startswith("CRC"):
        return "crc"
    return "length"
