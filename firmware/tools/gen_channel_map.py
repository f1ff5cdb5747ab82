#!/usr/bin/env python3
"""Generate the firmware's channel-map header from the host's JSON channel map.

The JSON file (hw_bridge/channel_map.default.json, docs/protocol.md section 8) is the
one source of truth; the firmware and the simulation harness include the header this
writes, so a changed map changes the image at the next build.

Usage: gen_channel_map.py MAP.json OUT.h
"""

from __future__ import annotations

import json
import sys
from pathlib import Path

# Arduino Mega 2560 digital pin -> (port letter, bit), from the board's schematic.
# fmt: off
MEGA_PINS: dict[int, tuple[str, int]] = {
    0: ("E", 0), 1: ("E", 1), 2: ("E", 4), 3: ("E", 5), 4: ("G", 5), 5: ("E", 3),
    6: ("H", 3), 7: ("H", 4), 8: ("H", 5), 9: ("H", 6), 10: ("B", 4), 11: ("B", 5),
    12: ("B", 6), 13: ("B", 7), 14: ("J", 1), 15: ("J", 0), 16: ("H", 1), 17: ("H", 0),
    18: ("D", 3), 19: ("D", 2), 20: ("D", 1), 21: ("D", 0),
    22: ("A", 0), 23: ("A", 1), 24: ("A", 2), 25: ("A", 3), 26: ("A", 4), 27: ("A", 5),
    28: ("A", 6), 29: ("A", 7), 30: ("C", 7), 31: ("C", 6), 32: ("C", 5), 33: ("C", 4),
    34: ("C", 3), 35: ("C", 2), 36: ("C", 1), 37: ("C", 0), 38: ("D", 7), 39: ("G", 2),
    40: ("G", 1), 41: ("G", 0), 42: ("L", 7), 43: ("L", 6), 44: ("L", 5), 45: ("L", 4),
    46: ("L", 3), 47: ("L", 2), 48: ("L", 1), 49: ("L", 0), 50: ("B", 3), 51: ("B", 2),
    52: ("B", 1), 53: ("B", 0),
}
# fmt: on
SLG_ORDER = ["AB", "AC", "AD", "BC", "BD", "CD"]
MOTOR_COUNT = 10
RESERVED_PINS = {0, 1, 20, 21}  # UART0 (the host link) and the I2C bus


class MapError(Exception):
    """The channel map cannot be compiled into the firmware."""


def _relay(where: str, side: dict, boards: dict[str, dict]) -> tuple[str, int, int, int]:
    board = boards.get(side.get("board"))
    if board is None:
        raise MapError(f"{where}.board: no relay board named {side.get('board')!r}")
    pin = side.get("pin")
    if pin not in MEGA_PINS or pin in RESERVED_PINS:
        raise MapError(f"{where}.pin: {pin!r} is not a free Mega2560 digital pin")
    port, bit = MEGA_PINS[pin]
    return port, bit, int(bool(board["active_low"])), pin


def generate(doc: dict, source: str) -> str:
    """The header text for a decoded channel-map document; raises MapError."""
    if doc.get("format") != "modur-channel-map" or doc.get("version") != 1:
        raise MapError("format/version: expected modur-channel-map version 1")
    boards = {b["name"]: b for b in doc["relay_boards"]}
    motors = sorted(doc["motors"], key=lambda m: m["index"])
    if [m["index"] for m in motors] != list(range(MOTOR_COUNT)):
        raise MapError(f"motors: expected indices 0..{MOTOR_COUNT - 1} once each")
    relays, pins, mask = [], set(), 0
    for m in motors:
        if m.get("fitted", True):
            mask |= 1 << m["index"]
        for side_no, side in enumerate(("forward", "reverse")):
            port, bit, low, pin = _relay(f"motors[{m['index']}].{side}", m[side], boards)
            if pin in pins:
                raise MapError(f"motors[{m['index']}].{side}.pin: pin {pin} used twice")
            pins.add(pin)
            relays.append(f"    X({m['index']}, {side_no}, {port}, {bit}, {low}, {pin})")
    sensors = {s["slg"]: s for s in doc["sensors"]}
    if sorted(sensors) != sorted(SLG_ORDER):
        raise MapError("sensors: expected each SLG once")
    sensor_rows, sensor_mask = [], 0
    for k, slg in enumerate(SLG_ORDER):
        s = sensors[slg]
        if s.get("fitted", True):
            sensor_mask |= 1 << k
        addr = int(str(s.get("as5600_address", "0x36")), 16)
        sensor_rows.append(f"    X({k}, {int(s['mux_channel'])}, 0x{addr:02X})")
    mux = int(str(doc.get("i2c", {}).get("mux_address", "0x70")), 16)
    return "\n".join(
        [
            f"/* Generated from {source} by tools/gen_channel_map.py: do not edit. */",
            "#ifndef MODUR_CHANNEL_MAP_H",
            "#define MODUR_CHANNEL_MAP_H",
            "",
            f"#define CM_MOTOR_MASK 0x{mask:04X}u",
            f"#define CM_SENSOR_MASK 0x{sensor_mask:02X}u",
            f"#define CM_MUX_ADDR 0x{mux:02X}u",
            f"#define CM_RELAY_COUNT {len(relays)}",
            "",
            "/* X(motor, side 0=forward 1=reverse, port letter, bit, active_low, Arduino pin) */",
            "#define CM_RELAYS(X) \\",
            " \\\n".join(relays),
            "",
            "/* X(sensor = SLG index, TCA9548A channel, AS5600 address) */",
            "#define CM_SENSORS(X) \\",
            " \\\n".join(sensor_rows),
            "",
            "#endif",
            "",
        ]
    )


def main(argv: list[str]) -> int:
    if len(argv) != 3:
        print(__doc__, file=sys.stderr)
        return 2
    src, out = Path(argv[1]), Path(argv[2])
    try:
        text = generate(json.loads(src.read_text(encoding="utf-8")), src.name)
    except (OSError, ValueError, KeyError, MapError) as exc:
        print(f"{src}: cannot generate the channel map: {exc}", file=sys.stderr)
        return 1
    out.parent.mkdir(parents=True, exist_ok=True)
    # Rewrite only on a change, so that make rebuilds only when the map changed.
    if not out.is_file() or out.read_text(encoding="utf-8") != text:
        out.write_text(text, encoding="utf-8")
    return 0


if __name__ == "__main__":
    sys.exit(main(sys.argv))
