"""Numbers of the MODUR bridge protocol version 2: message types and code tables.

docs/protocol.md, sections 4 and 7, is the specification.
"""

from __future__ import annotations

import enum

__all__ = [
    "CONNECTOR_COUNT",
    "CONTROL_PERIOD_MS",
    "DEADMAN_MS",
    "FAULTS_DEFINED",
    "HORIZON_MS",
    "HOST_COMMANDS",
    "MAX_CONNECTOR_PHASE_MS",
    "MAX_DRIVE_MS",
    "MAX_ID_LENGTH",
    "MAX_RATE_COUNTS_PER_S",
    "MOTOR_COUNT",
    "NO_SLG",
    "PLAUSIBLE_MARGIN_COUNTS",
    "QUEUE_SLOTS",
    "SLG_COUNT",
    "STALL_MS",
    "STALL_STEP_COUNTS",
    "START_COUNTS",
    "STOP_COUNTS",
    "ConnectorAction",
    "ConnectorPhase",
    "Direction",
    "EventCode",
    "Fault",
    "MsgType",
    "NackReason",
    "ResetCause",
    "SensorStatus",
    "fault_names",
    "payload_size_ok",
]

SLG_COUNT = 6
CONNECTOR_COUNT = 4
MOTOR_COUNT = SLG_COUNT + CONNECTOR_COUNT
MAX_DRIVE_MS = 2000
MAX_CONNECTOR_PHASE_MS = 5000
MAX_ID_LENGTH = 16
# Version 2: the module tracks streamed setpoint segments itself (docs/protocol.md,
# "Setpoint streaming"). The C firmware has the same numbers in codec/protocol.h.
HORIZON_MS = 1500
"""A segment must end within this long of its receipt; the dead-man's silence too."""
DEADMAN_MS = HORIZON_MS
QUEUE_SLOTS = 16
CONTROL_PERIOD_MS = 10
START_COUNTS = 3
"""The tracker starts a motor when the error exceeds this many LSB (0.26 deg)..."""
STOP_COUNTS = 1
"""...and stops it when the error is this small or has changed sign."""
MAX_RATE_COUNTS_PER_S = 400
"""Faster than any SLG moves (a 12 deg/s drive is 137 LSB/s; an SLG without motor
follows the linkage, faster): a larger jump is implausible."""
PLAUSIBLE_MARGIN_COUNTS = 8
"""Noise allowance on top of the rate bound (noise is about 1 LSB)."""
STALL_MS = 120
"""Energised this long without STALL_STEP_COUNTS of progress: stalled or stuck."""
STALL_STEP_COUNTS = 4
NO_SLG = 0xFF


class MsgType(enum.IntEnum):
    """Message type byte. Host to device below 0x80, device to host from 0x80."""

    OPEN = 0x01
    PING = 0x02
    READ_STATE = 0x03
    CLEAR_FAULTS = 0x04
    SET_ID = 0x05
    STOP = 0x10
    DRIVE = 0x11
    CONNECTOR = 0x12
    SEGMENT = 0x13
    HALT = 0x14
    ACK = 0x80
    NACK = 0x81
    HELLO = 0x82
    INFO = 0x83
    STATE = 0x84
    EVENT = 0x85


class NackReason(enum.IntEnum):
    UNKNOWN_TYPE = 0x01
    BAD_LENGTH = 0x02
    BAD_VALUE = 0x03
    FAULT_LATCHED = 0x04
    STALE_SEQ = 0x05
    VERSION = 0x06
    NO_MOTOR = 0x07
    BUSY = 0x08
    LATE = 0x09


class Fault(enum.IntFlag):
    """Latched device faults; cleared only by CLEAR_FAULTS."""

    NONE = 0
    DEADMAN = 0x0001
    ESTOP = 0x0002
    STALL = 0x0004
    """A tracked SLG was energised for STALL_MS without progress (motor or sensor)."""
    SENSOR = 0x0008
    """A tracked SLG's sensor failed or gave three implausible samples in a row."""


FAULTS_DEFINED = Fault.DEADMAN | Fault.ESTOP | Fault.STALL | Fault.SENSOR


def fault_names(faults: Fault) -> tuple[str, ...]:
    """``Fault.ESTOP | Fault.STALL`` -> ``("ESTOP", "STALL")`` (bit order)."""
    return tuple(f.name for f in Fault if f and f in faults and f.name)


class ResetCause(enum.IntFlag):
    """The ATmega2560's MCUSR bits, reported in HELLO."""

    NONE = 0
    POWER_ON = 0x01
    EXTERNAL = 0x02
    BROWN_OUT = 0x04
    WATCHDOG = 0x08
    JTAG = 0x10


class Direction(enum.IntEnum):
    OFF = 0
    EXTEND = 1
    CONTRACT = 2


class ConnectorAction(enum.IntEnum):
    ABORT = 0
    LOCK = 1
    RELEASE = 2


class ConnectorPhase(enum.IntEnum):
    IDLE = 0
    THRUST = 1
    ROTATE = 2
    HOLD = 3
    RELEASING = 4
    LOCKED = 5
    RELEASED = 6
    ABORTED = 7


class SensorStatus(enum.IntEnum):
    OK = 0
    MUX_NACK = 1
    SENSOR_NACK = 2
    NO_MAGNET = 3
    MAGNET_WEAK = 4
    MAGNET_STRONG = 5
    NOT_FITTED = 6
    IMPLAUSIBLE = 7


class EventCode(enum.IntEnum):
    DEADMAN_TRIPPED = 0x01


HOST_COMMANDS = frozenset(
    {
        MsgType.OPEN,
        MsgType.PING,
        MsgType.READ_STATE,
        MsgType.CLEAR_FAULTS,
        MsgType.SET_ID,
        MsgType.STOP,
        MsgType.DRIVE,
        MsgType.CONNECTOR,
        MsgType.SEGMENT,
        MsgType.HALT,
    }
)
_FIXED_SIZES = {
    MsgType.OPEN: 0,
    MsgType.PING: 0,
    MsgType.READ_STATE: 0,
    MsgType.CLEAR_FAULTS: 2,
    MsgType.STOP: 0,
    MsgType.DRIVE: 3 * SLG_COUNT,
    MsgType.CONNECTOR: 8,
    MsgType.SEGMENT: 23,
    MsgType.HALT: 0,
}


def payload_size_ok(msg_type: int, payload: bytes) -> bool:
    """Whether a host command's payload has the size its type requires."""
    if msg_type == MsgType.SET_ID:
        return 2 <= len(payload) <= 1 + MAX_ID_LENGTH and payload[0] == len(payload) - 1
    size = _FIXED_SIZES.get(MsgType(msg_type)) if msg_type in HOST_COMMANDS else None
    return size is not None and len(payload) == size
