"""Field checks of the protocol's command payloads (docs/protocol.md, section 4).

Shared by the encoder and the decoder of :mod:`hw_bridge.messages`: a message that
fails them is never sent and, received, is refused ``BAD_VALUE``.
"""

from __future__ import annotations

from topology.errors import ProtocolError

from .codes import (
    CONNECTOR_COUNT,
    MAX_CONNECTOR_PHASE_MS,
    MAX_DRIVE_MS,
    MAX_ID_LENGTH,
    SLG_COUNT,
    ConnectorAction,
)

__all__ = ["check_connector", "check_drive_entry", "check_id", "check_segment"]

_ID_CHARS = frozenset(b"ABCDEFGHIJKLMNOPQRSTUVWXYZabcdefghijklmnopqrstuvwxyz0123456789_-")


def check_id(raw: bytes, *, allow_empty: bool) -> bytes:
    if len(raw) > MAX_ID_LENGTH or (not raw and not allow_empty):
        raise ProtocolError(f"module id must be 1..{MAX_ID_LENGTH} characters, got {raw!r}")
    if not set(raw) <= _ID_CHARS:
        raise ProtocolError(f"module id {raw!r} may hold only letters, digits, '_' and '-'")
    return raw


def check_drive_entry(index: int, direction: int, duration_ms: int) -> None:
    if direction not in (0, 1, 2):
        raise ProtocolError(f"DRIVE entry {index}: direction {direction} is not 0, 1 or 2")
    if direction == 0 and duration_ms != 0:
        raise ProtocolError(f"DRIVE entry {index}: OFF must carry duration 0")
    if direction != 0 and not 1 <= duration_ms <= MAX_DRIVE_MS:
        raise ProtocolError(
            f"DRIVE entry {index}: duration {duration_ms} ms outside 1..{MAX_DRIVE_MS}"
        )


def check_segment(t0_ms: int, t1_ms: int, mask: int, target: tuple[int, ...]) -> None:
    if len(target) != SLG_COUNT:
        raise ProtocolError(f"SEGMENT needs {SLG_COUNT} targets, got {len(target)}")
    if not 0 <= t0_ms < t1_ms <= 0xFFFFFFFF:
        raise ProtocolError(f"SEGMENT: window {t0_ms}..{t1_ms} ms is empty or out of range")
    if not 0 < mask < 1 << SLG_COUNT:
        raise ProtocolError(f"SEGMENT: SLG mask 0x{mask:02X} selects none or a bit above 5")
    bad = [i for i, raw in enumerate(target) if not 0 <= raw <= 4095]
    if bad:
        raise ProtocolError(f"SEGMENT: target of SLG index {bad[0]} is not a count 0..4095")


def check_connector(connector: int, action: int, t1: int, t2: int, t3: int) -> None:
    if not 0 <= connector < CONNECTOR_COUNT:
        raise ProtocolError(f"CONNECTOR: connector index {connector} is not 0..3")
    times = (t1, t2, t3)
    if any(not 0 <= t <= MAX_CONNECTOR_PHASE_MS for t in times):
        raise ProtocolError(f"CONNECTOR: phase times {times} outside 0..{MAX_CONNECTOR_PHASE_MS}")
    if action == ConnectorAction.ABORT and any(times):
        raise ProtocolError("CONNECTOR: ABORT carries no phase times")
    if action == ConnectorAction.LOCK and not any(times):
        raise ProtocolError("CONNECTOR: LOCK needs a nonzero thrust, rotate or hold time")
    if action == ConnectorAction.RELEASE and (t1 == 0 or t2 or t3):
        raise ProtocolError("CONNECTOR: RELEASE needs t1 >= 1 ms and t2 = t3 = 0")
    if action not in (0, 1, 2):
        raise ProtocolError(f"CONNECTOR: action {action} is not 0, 1 or 2")
