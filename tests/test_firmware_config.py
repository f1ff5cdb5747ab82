"""What the image is built from and what it keeps: the channel map compiled in from
the host's JSON, the module id in EEPROM, the reversal dead time, and its size."""

from __future__ import annotations

import json
import re
import subprocess
import sys
import time
from collections.abc import Iterator
from pathlib import Path

import pytest

from hw_bridge.channel_map import DEFAULT_CHANNEL_MAP_PATH, load_channel_map
from hw_bridge.codes import NackReason, SensorStatus
from hw_bridge.firmware_sim import FIRMWARE_DIR, FirmwareBuild, build_firmware
from hw_bridge.firmware_sim import start_firmware_device as start
from hw_bridge.link import Link
from hw_bridge.messages import Ack, Direction, Drive, Nack, Ping, ReadState, SetId, State
from hw_bridge.transport import SerialTransport
from tests.system_tools import need_tool

pytestmark = pytest.mark.firmware

OFF = (Direction.OFF, 0)
GENERATOR = FIRMWARE_DIR / "tools" / "gen_channel_map.py"


def _open(port: str) -> Link:
    link = Link(SerialTransport(port))
    link.open()
    return link


@pytest.fixture
def no_bc() -> Iterator[Link]:
    """A module without SLG_BC's motor (the paper's experiment without redundancy)."""
    need_tool("avr-gcc", "gcc-avr")
    device = start("nobc", build=build_firmware(unfitted=(3,)))
    link = _open(device.port)
    yield link
    link.close()
    device.close()


def test_header_follows_the_host_channel_map(build: FirmwareBuild) -> None:
    header = (build.build_dir / "gen" / "channel_map.h").read_text()
    found = re.search(r"CM_MOTOR_MASK 0x([0-9A-F]+)u", header)
    assert found is not None and int(found.group(1), 16) == load_channel_map().motor_mask
    cmap = load_channel_map()
    # Every relay of the JSON map is in the header, on its Arduino pin.
    pins = sorted(int(p) for p in re.findall(r"X\(\d+, \d, [A-L], \d, 1, (\d+)\)", header))
    assert pins == sorted(ch.pin for m in cmap.motors for ch in (m.forward, m.reverse))


def test_unfitted_motor_is_refused_and_its_slg_read_free(no_bc: Link) -> None:
    assert no_bc.hello is not None and no_bc.hello.motor_mask == 0x3FF & ~(1 << 3)
    refused = no_bc.request(
        Drive(tuple((Direction.EXTEND, 100) if i == 3 else OFF for i in range(6)))
    )
    assert isinstance(refused, Nack) and refused.reason == NackReason.NO_MOTOR
    state = no_bc.request(ReadState())
    assert isinstance(state, State) and state.sensors[3].status == SensorStatus.OK


def test_generator_refuses_a_pin_of_the_i2c_bus(tmp_path: Path) -> None:
    doc = json.loads(DEFAULT_CHANNEL_MAP_PATH.read_text())
    doc["motors"][0]["forward"]["pin"] = 20
    bad = tmp_path / "map.json"
    bad.write_text(json.dumps(doc))
    result = subprocess.run(
        [sys.executable, str(GENERATOR), str(bad), str(tmp_path / "out.h")],
        capture_output=True,
        text=True,
        check=False,
    )
    assert result.returncode == 1
    assert "motors[0].forward.pin: 20 is not a free Mega2560 digital pin" in result.stderr
    assert not (tmp_path / "out.h").exists()


def test_set_id_is_kept_in_eeprom_across_a_reset(build: FirmwareBuild) -> None:
    with start("m1", build=build) as device:
        link = _open(device.port)
        assert isinstance(link.request(SetId("arm-7")), Ack)
        link.request(Ping())
        time.sleep(0.1)  # the EEPROM bytes go out one per loop
        link.close()
        link = _open(device.port)  # reopening the port resets the chip (DTR)
        assert link.hello is not None and link.hello.module_id == "arm-7"
        link.close()


def test_reversal_waits_out_the_dead_time(build: FirmwareBuild) -> None:
    with start("m1", build=build) as device:
        link = _open(device.port)
        link.request(Drive(((Direction.EXTEND, 500), *[OFF] * 5)))
        time.sleep(0.1)
        link.request(Drive(((Direction.CONTRACT, 200), *[OFF] * 5)))
        time.sleep(0.3)
        link.request(Ping())
        events = device.relay_events()
        link.close()
    forward, gap, reverse, off = events[:4]
    assert (forward["on"], gap["on"], reverse["reverse"], off["on"]) == (1, 0, 1, 0)
    assert abs((reverse["t_ns"] - gap["t_ns"]) / 1e6 - 20) < 1.5  # both relays open 20 ms
    assert abs((off["t_ns"] - gap["t_ns"]) / 1e6 - 200) < 1.5  # dead time counts in the 200


def test_image_fits_well_inside_the_mega(build: FirmwareBuild) -> None:
    out = subprocess.run(
        ["avr-size", "-A", str(build.elf)], capture_output=True, text=True, check=True
    ).stdout
    sections = {m[0]: int(m[1]) for m in re.findall(r"^\.(\w+)\s+(\d+)", out, re.MULTILINE)}
    flash = sections["text"] + sections.get("data", 0)
    ram = sections.get("data", 0) + sections.get("bss", 0) + sections.get("noinit", 0)
    assert flash < 256 * 1024 // 8  # an eighth of the flash
    assert ram < 8 * 1024 // 4  # a quarter of the SRAM, the rest for the stack
