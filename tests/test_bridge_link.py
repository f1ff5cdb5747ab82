"""Links over real pseudo-terminal pairs (and TCP) to simulated modules."""

from __future__ import annotations

import os
import statistics
import time
from dataclasses import replace

import pytest

from hw_bridge.codes import ResetCause
from hw_bridge.discovery import discover, open_link, reconnect
from hw_bridge.framing import Frame, encode_frame
from hw_bridge.link import Link
from hw_bridge.messages import Hello, Ping
from hw_bridge.sim.fleet import SimModuleSpec
from hw_bridge.transport import SerialTransport
from topology.errors import DeviceFault, LinkError, VersionMismatch

from .bridge_helpers import FAST, clients_for, sim_server


def test_session_waits_for_hello_not_a_fixed_sleep() -> None:
    with sim_server([SimModuleSpec("m1")]) as server:
        port = server.modules["m1"].port
        assert port is not None
        # A bridge that slept for the boot time instead of waiting for HELLO would take
        # the whole (long) boot timeout; waiting for HELLO takes the 50 ms boot plus the
        # host's delays, far less than half of it even on a loaded machine.
        patient = replace(FAST, boot_timeout_s=10.0)
        t0 = time.monotonic()
        link = open_link(port, settings=patient)
        elapsed = time.monotonic() - t0
        try:
            assert link.hello is not None
            assert link.hello.module_id == "m1"
            assert link.hello.reset_cause == ResetCause.EXTERNAL  # the open reset it (DTR)
            assert elapsed < patient.boot_timeout_s / 2  # HELLO ends the wait, not a timer
        finally:
            link.close()


def test_port_is_opened_exclusively() -> None:
    with sim_server([SimModuleSpec("m1")]) as server, clients_for(server, ["m1"]):
        port = server.modules["m1"].port
        assert port is not None
        with pytest.raises(LinkError, match="cannot open port"):
            SerialTransport(port)


def test_a_device_with_another_id_is_refused() -> None:
    with sim_server([SimModuleSpec("m2")]) as server:
        port = server.modules["m2"].port
        assert port is not None
        with pytest.raises(DeviceFault, match=r"expected module 'm1'.*'m2'"):
            open_link(port, expect_id="m1", settings=FAST)


def test_round_trips_over_a_pty_are_fast() -> None:
    # The bench measures the figure; this only guards against a broken loop (sleeps).
    with sim_server([SimModuleSpec("m1")]) as server, clients_for(server, ["m1"]) as c:
        link = c["m1"].link
        times = []
        for _ in range(50):
            t0 = time.perf_counter()
            link.request(Ping())
            times.append(time.perf_counter() - t0)
        # a loop that polls with sleeps of the ack timeout or longer shows in the median;
        # a loaded machine's scheduling delays (tens of ms) do not reach 0.2 s
        assert statistics.median(times) < 0.2


def test_tcp_transport_speaks_the_same_protocol() -> None:
    with sim_server([SimModuleSpec("m1")], tcp=True) as server:
        url = server.modules["m1"].tcp_url
        assert url is not None
        link = Link(SerialTransport(url), settings=FAST, expect_id="m1")
        try:
            assert link.open().module_id == "m1"
            assert link.request(Ping())
        finally:
            link.close()


def test_discovery_maps_ids_to_ports() -> None:
    with sim_server([SimModuleSpec("left"), SimModuleSpec("right")]) as server:
        ports = [server.modules[m].port for m in ("left", "right")]
        found = discover([p for p in ports if p] + ["/dev/does-not-exist"], settings=FAST)
        assert found == {"left": ports[0], "right": ports[1]}


def test_reconnect_finds_the_module_on_its_new_port_after_unplugging() -> None:
    with sim_server([SimModuleSpec("m1")]) as server, clients_for(server, ["m1"]) as c:
        client = c["m1"]
        old = server.modules["m1"].port
        server.vanish("m1")
        with pytest.raises(LinkError):
            client.link.request(Ping())
        new = server.replug("m1").port
        assert new is not None
        port = reconnect(client, lambda: [p for p in (old, new) if p], timeout_s=3.0)
        assert port == new
        assert client.link.request(Ping())


def test_a_device_with_older_firmware_is_refused_with_a_clear_error() -> None:
    master, slave = os.openpty()
    name = os.ttyname(slave)
    os.close(slave)
    try:
        transport = SerialTransport(name)
        link = Link(transport, settings=FAST)
        os.write(
            master,
            encode_frame(Frame(seq=0, type=0x82, payload=Hello("m1", (1, 0, 0)).pack(), version=1)),
        )
        with pytest.raises(VersionMismatch, match=r"version 1.*version 2.*must be updated"):
            link.open()
        transport.close()
    finally:
        os.close(master)
