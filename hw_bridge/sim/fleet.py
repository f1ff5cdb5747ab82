"""Simulated robots made of several modules: on pseudo-terminals, or in-process.

:func:`start_sim_server` gives every module its own pty (and TCP port if asked), as
``modur hw sim`` and ``modur execute`` without ports use; :func:`virtual_clients`
runs the same engines in-process on a virtual clock for experiments and long tests.
"""

from __future__ import annotations

from collections.abc import Mapping
from dataclasses import dataclass, field
from typing import Any

import numpy as np
import numpy.typing as npt

from ..calibration import calibrate
from ..channel_map import ChannelMap, load_channel_map
from ..client import ModuleClient
from ..link import DEFAULT_LINK_SETTINGS, Link, LinkSettings
from ..transport import LoopbackTransport, VirtualClock
from .engine import SimEngine
from .mechanics import MechanicsParams, ModuleMechanics
from .server import SimServer

__all__ = [
    "SimModuleSpec",
    "locked_connectors",
    "make_engine",
    "start_sim_server",
    "virtual_clients",
]

_CONNECTOR_INDEX = {"A": 0, "B": 1, "C": 2, "D": 3}


def locked_connectors(configuration: Mapping[str, Any] | None) -> dict[str, frozenset[int]]:
    """Module id -> its connectors (0..3 = A..D) that a configuration document has in a
    locked connection (its hooks start locked)."""
    out: dict[str, set[int]] = {}
    for conn in (configuration or {}).get("connections", []):
        if not conn.get("locked", True):
            continue
        for end in (conn.get("a", {}), conn.get("b", {})):
            if "module" in end and end.get("connector") in _CONNECTOR_INDEX:
                out.setdefault(end["module"], set()).add(_CONNECTOR_INDEX[end["connector"]])
    return {m: frozenset(c) for m, c in out.items()}


@dataclass(frozen=True)
class SimModuleSpec:
    """One simulated module: id, start SLG angles (rad), removed SLG motors."""

    module_id: str
    start_slg_rad: npt.NDArray[np.float64] | None = None
    removed: frozenset[int] = frozenset()
    locked: frozenset[int] = frozenset()
    params: MechanicsParams = field(default_factory=MechanicsParams)


def make_engine(
    spec: SimModuleSpec, *, seed: int = 0, channel_map: ChannelMap | None = None, now: float = 0.0
) -> SimEngine:
    """A simulated Mega with the spec's mechanics and the channel map's motor mask."""
    cmap = (channel_map or load_channel_map()).with_unfitted(*spec.removed)
    mechanics = ModuleMechanics(spec.start_slg_rad, spec.params, spec.locked)
    rng = np.random.default_rng([seed, *spec.module_id.encode()])
    return SimEngine(
        spec.module_id,
        mechanics,
        motor_mask=cmap.motor_mask,
        rng=rng,
        now=now,
        noise_lsb=spec.params.noise_lsb,
    )


def start_sim_server(
    specs: list[SimModuleSpec], *, seed: int = 0, tcp: bool = False, pty: bool = True
) -> SimServer:
    """A running :class:`SimServer` with one engine per spec."""
    server = SimServer()
    for spec in specs:
        server.add(
            make_engine(spec, seed=seed, now=server.now()), pty=pty, tcp_port=0 if tcp else None
        )
    return server.start()


def virtual_clients(
    specs: list[SimModuleSpec],
    clock: VirtualClock,
    *,
    seed: int = 0,
    settings: LinkSettings = DEFAULT_LINK_SETTINGS,
    reference: Mapping[str, npt.NDArray[np.float64]] | None = None,
) -> tuple[dict[str, ModuleClient], dict[str, SimEngine]]:
    """In-process simulated modules with open links on ``clock``.

    With ``reference`` (module id -> SLG angles the module holds now), each module is
    calibrated there first.
    """
    clients: dict[str, ModuleClient] = {}
    engines: dict[str, SimEngine] = {}
    for spec in specs:
        engine = make_engine(spec, seed=seed, now=clock.now())
        link = Link(LoopbackTransport(engine, clock), clock=clock, settings=settings)
        link.open()
        client = ModuleClient(link)
        if reference is not None and spec.module_id in reference:
            calibrate(client, reference[spec.module_id])
        clients[spec.module_id] = client
        engines[spec.module_id] = engine
    return clients, engines
