"""The internal configuration: an immutable topology plus the modules' joint states.

:class:`Topology` holds modules (by id), docks and connections; :class:`Configuration`
adds the joint state (six SLG angles per module, radians). Both are immutable; every
change returns a new object and shares what did not change, so a search can create
many cheaply: a joint-state change keeps the same :class:`Topology` (and with it the
cached spanning tree and canonical key); a connection change builds a new one.

Example::

    cfg = configuration_from_document(parse_document(text))
    cfg2 = cfg.connect(Port("m3", "C"), Port("m2", "B"), deflection_quarters=2)
    cfg3 = cfg2.set_locked(Port("m1", "C"), False)      # release the old parent
    cfg4 = cfg3.with_joint_state("m3", slg_rad)
"""

from __future__ import annotations

from collections.abc import Callable, Mapping, Sequence
from dataclasses import dataclass, field
from functools import cached_property
from typing import Any, TypeVar

import numpy as np
import numpy.typing as npt

from topology.changes import Change, Connect, Disconnect, SetJointState, SetLocked
from topology.errors import StructureError
from topology.parts import CONNECTOR_ORDER, Connection, Dock, Port
from topology.tree import SpanningTree, spanning_tree

__all__ = ["Configuration", "Topology"]

FloatArray = npt.NDArray[np.float64]
_T = TypeVar("_T")


@dataclass(frozen=True, eq=False)
class Topology:
    """Modules, docks and connections; validated on construction.

    Equality ignores order (of modules, docks, connections and of a connection's two
    ends); renamed modules are *not* equal (for that, see :mod:`topology.canonical`).

    Raises:
        StructureError: duplicate ids, an end naming an unknown module or dock or the
            wrong kind of port, a port used twice, two connections between one pair
            of modules. (Being linked to a dock is not required here: see
            :attr:`unlinked_modules`.)
    """

    module_ids: tuple[str, ...]
    docks: tuple[Dock, ...] = ()
    connections: tuple[Connection, ...] = ()
    _port_index: dict[Port, int] = field(init=False, repr=False)
    _derived: dict[str, Any] = field(init=False, repr=False)

    def __post_init__(self) -> None:
        object.__setattr__(self, "module_ids", tuple(self.module_ids))
        object.__setattr__(self, "docks", tuple(self.docks))
        object.__setattr__(self, "connections", tuple(self.connections))
        problems, port_index = _check(self.module_ids, self.docks, self.connections)
        if problems:
            raise StructureError("invalid topology: " + "; ".join(problems), problems)
        object.__setattr__(self, "_port_index", port_index)
        object.__setattr__(self, "_derived", {})

    # --- queries -------------------------------------------------------------------
    @cached_property
    def _module_index(self) -> dict[str, int]:
        return {m: i for i, m in enumerate(self.module_ids)}

    @property
    def dock_ids(self) -> tuple[str, ...]:
        return tuple(d.id for d in self.docks)

    def index_of(self, module_id: str) -> int:
        """Position of ``module_id`` in :attr:`module_ids`; raises StructureError."""
        try:
            return self._module_index[module_id]
        except KeyError:
            raise StructureError(f"unknown module {module_id!r}") from None

    def dock(self, dock_id: str) -> Dock:
        for d in self.docks:
            if d.id == dock_id:
                return d
        raise StructureError(f"unknown dock {dock_id!r}")

    def connection_at(self, port: Port) -> Connection | None:
        """The connection at ``port``, or None when the port is free."""
        ci = self._port_index.get(port)
        return None if ci is None else self.connections[ci]

    def connection_index(self, port: Port) -> int | None:
        """Index into :attr:`connections` of the connection at ``port``, or None."""
        return self._port_index.get(port)

    def free_connectors(self, module_id: str) -> tuple[Port, ...]:
        """The module's ports with no connection, in the order A, B, C, D."""
        self.index_of(module_id)
        ports = (Port(module_id, c) for c in CONNECTOR_ORDER)
        return tuple(p for p in ports if p not in self._port_index)

    @cached_property
    def tree(self) -> SpanningTree:
        """The deterministic spanning tree from the docks (see :mod:`topology.tree`)."""
        return spanning_tree(self.module_ids, self.dock_ids, self.connections, self._port_index)

    @property
    def unlinked_modules(self) -> tuple[str, ...]:
        """Ids of modules not linked to a dock through locked connections."""
        return tuple(self.module_ids[i] for i in self.tree.unreached)

    def input_connector(self, module_id: str) -> str | None:
        """The module's physical input connector (towards its parent), or None."""
        return self.tree.input_connector[self.index_of(module_id)]

    def derived(self, name: str, compute: Callable[[Topology], _T]) -> _T:
        """``compute(self)``, memoised under ``name`` for the life of this topology.

        For data other layers derive from the structure alone (index arrays of the
        kinematics, say), so joint-state changes, which share the topology, reuse it.
        """
        try:
            value: _T = self._derived[name]
        except KeyError:
            value = self._derived[name] = compute(self)
        return value

    @cached_property
    def canonical_key(self) -> str:
        """The canonical key (equal exactly when equal up to renaming modules)."""
        from topology.canonical import canonical_key

        return canonical_key(self)

    # --- changes ---------------------------------------------------------------------
    def connect(
        self, a: Port, b: Port, *, deflection_quarters: int = 0, locked: bool = True
    ) -> Topology:
        """A new topology with ``a`` and ``b`` mated; raises StructureError if not free."""
        for port in (a, b):
            if port in self._port_index:
                raise StructureError(f"cannot connect {a} - {b}: {port} is already connected")
        new = Connection(a, b, deflection_quarters, locked)
        return Topology(self.module_ids, self.docks, (*self.connections, new))

    def disconnect(self, port: Port) -> Topology:
        """A new topology without the connection at ``port`` (the faces part)."""
        ci = self._require(port)
        return Topology(self.module_ids, self.docks, _without(self.connections, ci))

    def set_locked(self, port: Port, locked: bool) -> Topology:
        """A new topology with the connection at ``port`` locked or released."""
        ci = self._require(port)
        old = self.connections[ci]
        if old.locked == locked:
            return self
        conns = list(self.connections)
        conns[ci] = Connection(old.a, old.b, old.deflection_quarters, locked)
        return Topology(self.module_ids, self.docks, tuple(conns))

    def locked_only(self) -> Topology:
        """The same modules and docks with only the locked connections (``self`` when
        none is released): what carries load and what a goal's structure compares."""
        if all(c.locked for c in self.connections):
            return self
        kept = tuple(c for c in self.connections if c.locked)
        return Topology(self.module_ids, self.docks, kept)

    def _require(self, port: Port) -> int:
        ci = self._port_index.get(port)
        if ci is None:
            raise StructureError(f"{port} has no connection")
        return ci

    # --- equality --------------------------------------------------------------------
    @cached_property
    def _identity(self) -> tuple[frozenset[str], frozenset[Dock], frozenset[Connection]]:
        return (
            frozenset(self.module_ids),
            frozenset(self.docks),
            frozenset(c.normalized() for c in self.connections),
        )

    def __eq__(self, other: object) -> bool:
        if not isinstance(other, Topology):
            return NotImplemented
        return self is other or self._identity == other._identity

    def __hash__(self) -> int:
        return hash(self._identity)


def _without(connections: tuple[Connection, ...], index: int) -> tuple[Connection, ...]:
    return connections[:index] + connections[index + 1 :]


def _check(
    module_ids: Sequence[str], docks: Sequence[Dock], connections: Sequence[Connection]
) -> tuple[list[str], dict[Port, int]]:
    problems: list[str] = []
    dock_ids = [d.id for d in docks]
    ids = set(module_ids)
    if len(ids) != len(module_ids):
        problems.append("duplicate module ids")
    if len(set(dock_ids)) != len(dock_ids):
        problems.append("duplicate dock ids")
    if ids.intersection(dock_ids):
        problems.append(f"ids used by a module and a dock: {sorted(ids.intersection(dock_ids))}")
    docks_set = set(dock_ids)
    port_index: dict[Port, int] = {}
    pairs: set[frozenset[str]] = set()
    for ci, conn in enumerate(connections):
        for port in conn.ports:
            known = port.node in docks_set if port.is_dock else port.node in ids
            if not known:
                kind = "dock" if port.is_dock else "module"
                problems.append(f"connection {conn}: unknown {kind} {port.node!r}")
            if port in port_index:
                problems.append(f"connection {conn}: {port} is already used")
            port_index[port] = ci
        if not conn.a.is_dock and not conn.b.is_dock:
            pair = frozenset((conn.a.node, conn.b.node))
            if pair in pairs:
                problems.append(f"connection {conn}: the two modules are already connected")
            pairs.add(pair)
        elif conn.a.is_dock and conn.b.is_dock:
            problems.append(f"connection {conn}: connects two docks")
    return problems, port_index


@dataclass(frozen=True, eq=False)
class Configuration:
    """A topology and the joint state of every module.

    Attributes:
        topology: the structure (shared between joint-state variants).
        slg_rad: (N, 6) read-only array, the six SLG angles of module
            ``topology.module_ids[i]`` in the physical order AB, AC, AD, BC, BD, CD.
        addresses: per module, the hardware address or None (empty: all None).
        name: a free-form label carried to and from files.

    Raises:
        StructureError: ``slg_rad`` of the wrong shape, not finite, or addresses of
            the wrong length.
    """

    topology: Topology
    slg_rad: FloatArray
    addresses: tuple[str | None, ...] = ()
    name: str | None = None

    def __post_init__(self) -> None:
        n = len(self.topology.module_ids)
        slg = np.array(self.slg_rad, dtype=np.float64, copy=True)
        if n == 0 and slg.size == 0:
            slg = slg.reshape(0, 6)
        if slg.shape != (n, 6) or not np.all(np.isfinite(slg)):
            raise StructureError(f"joint state must be {n} x 6 finite SLG angles")
        slg.flags.writeable = False
        object.__setattr__(self, "slg_rad", slg)
        addresses = tuple(self.addresses) or (None,) * n
        if len(addresses) != n:
            raise StructureError(f"{len(addresses)} addresses for {n} modules")
        object.__setattr__(self, "addresses", addresses)

    # --- pass-through of the structure ---------------------------------------------
    @property
    def module_ids(self) -> tuple[str, ...]:
        return self.topology.module_ids

    @property
    def docks(self) -> tuple[Dock, ...]:
        return self.topology.docks

    @property
    def connections(self) -> tuple[Connection, ...]:
        return self.topology.connections

    @property
    def tree(self) -> SpanningTree:
        return self.topology.tree

    def slg_of(self, module_id: str) -> FloatArray:
        """The (6,) SLG angles of ``module_id`` (radians, read-only view)."""
        return self.slg_rad[self.topology.index_of(module_id)]

    # --- changes ---------------------------------------------------------------------
    def with_topology(self, topology: Topology) -> Configuration:
        """The same joint states on another topology with the same modules, same order."""
        if topology.module_ids != self.topology.module_ids:
            raise StructureError("a topology change must keep the modules and their order")
        return Configuration(topology, self.slg_rad, self.addresses, self.name)

    def with_joint_state(self, module_id: str, slg_rad: npt.ArrayLike) -> Configuration:
        """A new configuration where ``module_id`` has the (6,) SLG angles ``slg_rad``."""
        slg = np.array(self.slg_rad)
        slg[self.topology.index_of(module_id)] = np.asarray(slg_rad, dtype=np.float64)
        return Configuration(self.topology, slg, self.addresses, self.name)

    def with_joint_states(
        self, slg_rad: npt.ArrayLike | Mapping[str, npt.ArrayLike]
    ) -> Configuration:
        """New joint states: an (N, 6) array for all modules, or {module_id: (6,)}."""
        if isinstance(slg_rad, Mapping):
            slg = np.array(self.slg_rad)
            for module_id, value in slg_rad.items():
                slg[self.topology.index_of(module_id)] = np.asarray(value, dtype=np.float64)
        else:
            slg = np.asarray(slg_rad, dtype=np.float64)
        return Configuration(self.topology, slg, self.addresses, self.name)

    def connect(
        self, a: Port, b: Port, *, deflection_quarters: int = 0, locked: bool = True
    ) -> Configuration:
        """See :meth:`Topology.connect`."""
        topo = self.topology.connect(a, b, deflection_quarters=deflection_quarters, locked=locked)
        return self.with_topology(topo)

    def disconnect(self, port: Port) -> Configuration:
        """See :meth:`Topology.disconnect`."""
        return self.with_topology(self.topology.disconnect(port))

    def set_locked(self, port: Port, locked: bool) -> Configuration:
        """See :meth:`Topology.set_locked`."""
        return self.with_topology(self.topology.set_locked(port, locked))

    def apply(self, change: Change) -> Configuration:
        """The configuration after one :mod:`topology.changes` value."""
        if isinstance(change, SetJointState):
            return self.with_joint_state(change.module_id, change.slg_rad)
        if isinstance(change, Connect):
            return self.connect(
                change.a,
                change.b,
                deflection_quarters=change.deflection_quarters,
                locked=change.locked,
            )
        if isinstance(change, SetLocked):
            return self.set_locked(change.port, change.locked)
        if isinstance(change, Disconnect):
            return self.disconnect(change.port)
        raise TypeError(f"not a configuration change: {change!r}")

    # --- equality --------------------------------------------------------------------
    def _ordered_slg(self) -> tuple[Any, ...]:
        order = sorted(range(len(self.module_ids)), key=self.module_ids.__getitem__)
        return tuple((self.module_ids[i], self.slg_rad[i].tobytes()) for i in order)

    def __eq__(self, other: object) -> bool:
        if not isinstance(other, Configuration):
            return NotImplemented
        return self.topology == other.topology and self._ordered_slg() == other._ordered_slg()

    def __hash__(self) -> int:
        return hash((self.topology, self._ordered_slg()))

    def close_to(self, other: Configuration, *, atol_rad: float = 1e-9) -> bool:
        """Same topology and joint states within ``atol_rad`` per SLG."""
        if self.topology != other.topology:
            return False
        idx = [other.topology.index_of(m) for m in self.module_ids]
        return bool(np.allclose(self.slg_rad, other.slg_rad[idx], rtol=0.0, atol=atol_rad))
