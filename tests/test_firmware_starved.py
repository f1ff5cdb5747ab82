"""The firmware's simulator starved of CPU (its process stopped) while the host keeps
talking: the chip's clock stands still with it instead of racing through the stall
unpaced afterwards, so its dead-man never sees a silence the host did not make."""

from __future__ import annotations

import os
import signal
import time
from collections.abc import Iterator

import pytest

from hw_bridge.client import ModuleClient
from hw_bridge.codes import Fault
from hw_bridge.firmware_sim import FirmwareBuild, start_firmware_device
from hw_bridge.link import Link, LinkSettings
from hw_bridge.transport import SerialTransport

pytestmark = pytest.mark.firmware

STOPPED_S = 2.0  # longer than the 1.5 s horizon
# The host retransmits for 3 s: it keeps talking through the whole stop.
PATIENT = LinkSettings(retries=29)


@pytest.fixture
def client(build: FirmwareBuild) -> Iterator[tuple[ModuleClient, int]]:
    device = start_firmware_device("m7", build=build)
    link = Link(SerialTransport(device.port), expect_id="m7", settings=PATIENT)
    try:
        link.open()
        link.start_keepalive()
        yield ModuleClient(link), device.pid
    finally:
        link.close()
        device.close()


def test_a_stopped_simulator_resumes_its_clock_without_tripping(
    client: tuple[ModuleClient, int],
) -> None:
    module, pid = client
    before, wall0 = module.read(), time.monotonic()
    os.kill(pid, signal.SIGSTOP)
    try:
        time.sleep(STOPPED_S)  # the keep-alive goes on writing to the port
    finally:
        os.kill(pid, signal.SIGCONT)
    time.sleep(0.3)
    after, wall1 = module.read(), time.monotonic()
    assert after.faults == Fault.NONE
    assert not module.link.stats.events  # no EVENT(DEADMAN_TRIPPED)
    # The chip's clock stood still for the stop, less the 0.1 s it may catch up.
    lived_s = (after.uptime_ms - before.uptime_ms) / 1000.0
    assert lived_s <= (wall1 - wall0) - (STOPPED_S - 0.5)
    assert module.clock_steps >= 1  # and the host's estimate of it followed
