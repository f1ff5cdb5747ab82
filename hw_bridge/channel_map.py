"""The channel map: which relay channel and Mega2560 pin drives which motor.

The paper's prototype (12 motors, two six-channel relay boards) does not add up, so
the map is configuration with a documented default,
``hw_bridge/channel_map.default.json`` (docs/protocol.md, section 8). The firmware
and the host read the same file.
"""

from __future__ import annotations

import json
from pathlib import Path
from typing import Any, Literal

from pydantic import BaseModel, ConfigDict, Field, ValidationError

from topology.errors import ConfigurationError, ConfigurationFormatError

from .messages import MOTOR_COUNT, SLG_COUNT

__all__ = [
    "DEFAULT_CHANNEL_MAP_PATH",
    "ChannelMap",
    "MotorChannels",
    "RelayChannel",
    "load_channel_map",
    "parse_channel_map",
]

DEFAULT_CHANNEL_MAP_PATH = Path(__file__).with_name("channel_map.default.json")
_I2C_PINS = frozenset({20, 21})


class _Strict(BaseModel):
    model_config = ConfigDict(extra="forbid", frozen=True)


class RelayBoard(_Strict):
    name: str
    channels: int = Field(ge=1, le=16)
    active_low: bool


class RelayChannel(_Strict):
    board: str
    channel: int = Field(ge=1, le=16)
    pin: int = Field(ge=2, le=53)


class MotorChannels(_Strict):
    index: int = Field(ge=0, lt=MOTOR_COUNT)
    name: str
    fitted: bool = True
    forward: RelayChannel
    reverse: RelayChannel
    forward_means: Literal["extend", "lock"]


class SensorChannel(_Strict):
    slg: Literal["AB", "AC", "AD", "BC", "BD", "CD"]
    mux_channel: int = Field(ge=0, le=7)
    as5600_address: str = "0x36"
    fitted: bool = True


class I2CBus(_Strict):
    mux_address: str = "0x70"
    sda_pin: int = 20
    scl_pin: int = 21


class ChannelMap(_Strict):
    """A checked channel map; ``motor_mask`` is what HELLO reports."""

    format: Literal["modur-channel-map"]
    version: Literal[1]
    description: str = ""
    relay_boards: list[RelayBoard]
    motors: list[MotorChannels]
    i2c: I2CBus = I2CBus()
    sensors: list[SensorChannel]

    @property
    def motor_mask(self) -> int:
        return sum(1 << m.index for m in self.motors if m.fitted)

    def with_unfitted(self, *indices: int) -> ChannelMap:
        """A copy with the given motors marked absent (e.g. SLG_BC = 3)."""
        motors = [
            m.model_copy(update={"fitted": False}) if m.index in indices else m for m in self.motors
        ]
        return self.model_copy(update={"motors": motors})


def _problems(cmap: ChannelMap) -> list[str]:
    problems: list[str] = []
    boards = {b.name: b for b in cmap.relay_boards}
    indices = sorted(m.index for m in cmap.motors)
    if indices != list(range(MOTOR_COUNT)):
        problems.append(f"motors: indices {indices}, expected each of 0..{MOTOR_COUNT - 1} once")
    pins: dict[int, str] = {}
    relays: dict[tuple[str, int], str] = {}
    for i, motor in enumerate(cmap.motors):
        for side in ("forward", "reverse"):
            where = f"motors[{i}].{side}"
            ch: RelayChannel = getattr(motor, side)
            board = boards.get(ch.board)
            if board is None:
                problems.append(f"{where}.board: no relay board named {ch.board!r}")
            elif ch.channel > board.channels:
                problems.append(f"{where}.channel: board {ch.board} has {board.channels}")
            if ch.pin in _I2C_PINS:
                problems.append(f"{where}.pin: pin {ch.pin} is the I2C bus")
            if ch.pin in pins:
                problems.append(f"{where}.pin: pin {ch.pin} already used by {pins[ch.pin]}")
            pins[ch.pin] = where
            key = (ch.board, ch.channel)
            if key in relays:
                problems.append(f"{where}: relay {ch.board}.{ch.channel} already {relays[key]}")
            relays[key] = where
    slgs = [s.slg for s in cmap.sensors]
    if sorted(slgs) != sorted(set(slgs)) or len(slgs) != SLG_COUNT:
        problems.append(f"sensors: {slgs}, expected each SLG once")
    muxes = [s.mux_channel for s in cmap.sensors]
    if len(set(muxes)) != len(muxes):
        problems.append(f"sensors: mux channels {muxes} repeat")
    return problems


def parse_channel_map(data: Any, *, source: str = "channel map") -> ChannelMap:
    """Check a decoded JSON document and return the :class:`ChannelMap`.

    Raises:
        ConfigurationFormatError: the document does not have the format's shape.
        ConfigurationError: it parses but breaks a rule (``problems`` names each).
    """
    try:
        cmap = ChannelMap.model_validate(data)
    except ValidationError as exc:
        first = exc.errors()[0]
        path = ".".join(str(p) for p in first["loc"])
        raise ConfigurationFormatError(f"{source}: {path}: {first['msg']}") from exc
    problems = _problems(cmap)
    if problems:
        raise ConfigurationError(f"{source}: invalid channel map", problems)
    return cmap


def load_channel_map(path: Path | str | None = None) -> ChannelMap:
    """Read a channel map file (the default map when ``path`` is None)."""
    file = Path(path) if path is not None else DEFAULT_CHANNEL_MAP_PATH
    try:
        data = json.loads(file.read_text(encoding="utf-8"))
    except (OSError, json.JSONDecodeError) as exc:
        raise ConfigurationFormatError(f"{file}: cannot read channel map: {exc}") from exc
    return parse_channel_map(data, source=str(file))
