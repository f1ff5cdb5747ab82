"""Shared pieces of the bridge tests: simulated modules on real pseudo-terminals."""

from __future__ import annotations

from collections.abc import Iterator, Sequence
from contextlib import contextmanager

from hw_bridge.client import ModuleClient
from hw_bridge.codes import MsgType
from hw_bridge.discovery import open_link
from hw_bridge.link import LinkSettings
from hw_bridge.sim.engine import SimEngine
from hw_bridge.sim.fleet import SimModuleSpec, start_sim_server
from hw_bridge.sim.server import SimServer

# Quick retransmissions, and as many as the default's 1 s: a loaded machine can
# starve the simulated devices' thread that long.
FAST = LinkSettings(ack_timeout_s=0.05, retries=19, boot_timeout_s=1.0)


@contextmanager
def sim_server(
    specs: Sequence[SimModuleSpec], *, seed: int = 0, tcp: bool = False
) -> Iterator[SimServer]:
    server = start_sim_server(list(specs), seed=seed, tcp=tcp)
    try:
        yield server
    finally:
        server.stop()


@contextmanager
def clients_for(
    server: SimServer, ids: Sequence[str], *, settings: LinkSettings = FAST
) -> Iterator[dict[str, ModuleClient]]:
    clients: dict[str, ModuleClient] = {}
    try:
        for mid in ids:
            port = server.modules[mid].port
            assert port is not None
            clients[mid] = ModuleClient(open_link(port, expect_id=mid, settings=settings))
        yield clients
    finally:
        for client in clients.values():
            client.link.close()


def assert_nothing_ran_twice_or_unasked(engine: SimEngine, sent: Sequence[tuple[int, int]]) -> None:
    """Every motor command the device ran was sent by the host, in order, and ran once.

    Motor commands are DRIVE and CONNECTOR. (STOP runs on every receipt by design,
    and under heavy bit-flip injection a 16-bit CRC lets about one corrupted frame in
    65536 through: a harmless PING or READ_STATE may then run with a mangled seq,
    which the host's resynchronisation absorbs. A mangled frame that is still a
    valid DRIVE would need its type byte and 18 payload bytes to survive as well.)
    """
    motor = (MsgType.DRIVE, MsgType.CONNECTOR)
    executed = [e for e in engine.executed if e[1] in motor]
    wanted = [e for e in sent if e[1] in motor]
    pointer = 0
    for item in executed:
        while pointer < len(wanted) and wanted[pointer] != item:
            pointer += 1
        assert pointer < len(wanted), f"device executed {item} the host did not send (then)"
        pointer += 1
