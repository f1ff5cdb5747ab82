"""Fixtures of the tests that run the firmware image in simavr: the build (once per
module), one simulated board ``m7``, and a link to it. Registered in ``conftest.py``."""

from __future__ import annotations

from collections.abc import Iterator

import pytest

from hw_bridge.firmware_sim import FirmwareBuild, FirmwareDevice, build_firmware
from hw_bridge.firmware_sim import start_firmware_device as start
from hw_bridge.link import Link
from hw_bridge.transport import SerialTransport
from tests.system_tools import need_tool


@pytest.fixture(scope="module")
def build() -> FirmwareBuild:
    need_tool("avr-gcc", "gcc-avr")
    return build_firmware()


@pytest.fixture
def device(build: FirmwareBuild) -> Iterator[FirmwareDevice]:
    dev = start("m7", build=build)
    yield dev
    dev.close()


@pytest.fixture
def link(device: FirmwareDevice) -> Iterator[Link]:
    lk = Link(SerialTransport(device.port), expect_id="m7")
    lk.open()
    yield lk
    lk.close()
