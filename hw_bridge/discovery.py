"""Finding modules: which port holds which module id, and getting a lost one back.

A module is identified by the id in its EEPROM, reported in HELLO/INFO; ports are
not trusted to keep their names across an unplug (USB re-enumerates).
"""

from __future__ import annotations

from collections.abc import Callable, Iterable

from serial.tools import list_ports

from topology.errors import BridgeError, LinkError, StructureError

from .client import ModuleClient
from .link import DEFAULT_LINK_SETTINGS, Link, LinkSettings
from .messages import Hello
from .transport import Clock, RealClock, SerialTransport

__all__ = ["candidate_ports", "discover", "identify", "open_link", "reconnect"]

_ARDUINO_VIDS = frozenset({0x2341, 0x2A03, 0x1A86})  # Arduino, Arduino.org, CH340 clones


def candidate_ports() -> list[str]:
    """Serial ports that look like a Mega2560 (by USB vendor id or device name)."""
    out = []
    for info in list_ports.comports():
        name = info.device
        if info.vid in _ARDUINO_VIDS or "ttyACM" in name or "ttyUSB" in name:
            out.append(name)
    return sorted(out)


def open_link(
    port: str,
    *,
    expect_id: str | None = None,
    clock: Clock | None = None,
    settings: LinkSettings = DEFAULT_LINK_SETTINGS,
    keepalive: bool = True,
) -> Link:
    """Open ``port``, start a session and (by default) its keep-alive thread.

    The transport is closed again on failure.
    """
    transport = SerialTransport(port)
    link = Link(transport, clock=clock or RealClock(), settings=settings, expect_id=expect_id)
    try:
        link.open()
    except BaseException:
        transport.close()
        raise
    if keepalive:
        link.start_keepalive()
    return link


def identify(port: str, *, settings: LinkSettings = DEFAULT_LINK_SETTINGS) -> Hello | None:
    """The HELLO/INFO of the device on ``port``, or None if nothing answers."""
    try:
        link = open_link(port, settings=settings, keepalive=False)
    except BridgeError:
        return None
    try:
        return link.hello
    finally:
        link.close()


def discover(
    ports: Iterable[str] | None = None, *, settings: LinkSettings = DEFAULT_LINK_SETTINGS
) -> dict[str, str]:
    """Map module ids to ports by asking every candidate port.

    Raises:
        StructureError: two ports report the same module id.
    """
    found: dict[str, str] = {}
    clashes = []
    for port in candidate_ports() if ports is None else ports:
        hello = identify(port, settings=settings)
        if hello is None:
            continue
        if hello.module_id in found:
            clashes.append(
                f"module id {hello.module_id!r} on both {found[hello.module_id]} and {port}"
            )
        found[hello.module_id] = port
    if clashes:
        raise StructureError("two devices report the same module id", clashes)
    return found


def reconnect(
    client: ModuleClient,
    ports: Callable[[], Iterable[str]],
    *,
    timeout_s: float = 10.0,
    retry_s: float = 0.2,
    clock: Clock | None = None,
) -> str:
    """Find ``client``'s module again (by id) among ``ports()`` and reopen its link.

    Returns the port it was found on. Raises LinkError after ``timeout_s``.
    """
    clock = clock or RealClock()
    module_id = client.module_id
    client.link.close()
    deadline = clock.now() + timeout_s
    while clock.now() < deadline:
        for port in ports():
            try:
                client.link = open_link(
                    port, expect_id=module_id, clock=clock, settings=client.link.settings
                )
                return port
            except BridgeError:
                continue
        clock.sleep(retry_s)
    raise LinkError(f"{module_id}: not found again within {timeout_s:.1f} s")
