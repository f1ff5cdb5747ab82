"""Canonical keys and same_topology: properties over random topologies (hypothesis)."""

from __future__ import annotations

import itertools
import random

from hypothesis import given, settings
from hypothesis import strategies as st

from topology import Port, Topology, canonical_key, module_mapping, same_topology
from topology.canonical import KEY_PREFIX
from topology.parts import CONNECTOR_ORDER, Connection, Dock


@st.composite
def topologies(draw: st.DrawFn, min_modules: int = 1, max_modules: int = 9) -> Topology:
    """A random tree hanging from 1-3 docks, plus up to three extra (loop) connections."""
    n = draw(st.integers(min_modules, max_modules))
    docks = [Dock.create(f"d{k}", (300.0 * k, 0.0, 0.0)) for k in range(draw(st.integers(1, 3)))]
    ids = [f"m{i}" for i in range(n)]
    free = {m: list(CONNECTOR_ORDER) for m in ids}
    free_docks = [d.id for d in docks]
    conns: list[Connection] = []
    for i, m in enumerate(ids):
        options = [Port(d) for d in free_docks] + [Port(p, c) for p in ids[:i] for c in free[p]]
        parent = draw(st.sampled_from(options))
        child = Port(m, draw(st.sampled_from(free[m])))
        for port in (parent, child):
            if port.is_dock:
                free_docks.remove(port.node)
            else:
                free[port.node].remove(port.connector)  # type: ignore[arg-type]
        conns.append(Connection(parent, child, draw(st.integers(0, 3))))
    for _ in range(draw(st.integers(0, 3))):
        joined = {frozenset((c.a.node, c.b.node)) for c in conns}
        pairs = [(a, b) for a, b in itertools.combinations(ids, 2) if free[a] and free[b]]
        pairs = [p for p in pairs if frozenset(p) not in joined]
        if not pairs:
            break
        a, b = draw(st.sampled_from(pairs))
        pa, pb = Port(a, draw(st.sampled_from(free[a]))), Port(b, draw(st.sampled_from(free[b])))
        free[a].remove(pa.connector)  # type: ignore[arg-type]
        free[b].remove(pb.connector)  # type: ignore[arg-type]
        conns.append(Connection(pa, pb, draw(st.integers(0, 3)), draw(st.booleans())))
    return Topology(tuple(ids), tuple(docks), tuple(conns))


def renamed(topo: Topology, seed: int) -> tuple[Topology, dict[str, str]]:
    """New module ids, shuffled modules and connections, swapped connection ends."""
    rng = random.Random(seed)
    fresh = [f"x{k}" for k in range(len(topo.module_ids))]
    rng.shuffle(fresh)
    names = dict(zip(topo.module_ids, fresh, strict=True))

    def port(p: Port) -> Port:
        return p if p.is_dock else Port(names[p.node], p.connector)

    conns = []
    for c in topo.connections:
        a, b = port(c.a), port(c.b)
        if rng.random() < 0.5:
            a, b = b, a
        conns.append(Connection(a, b, c.deflection_quarters, c.locked))
    rng.shuffle(conns)
    modules = list(fresh)
    rng.shuffle(modules)
    docks = list(topo.docks)
    rng.shuffle(docks)
    return Topology(tuple(modules), tuple(docks), tuple(conns)), names


def rebuilt(topo: Topology, index: int, new: Connection) -> Topology:
    conns = list(topo.connections)
    conns[index] = new
    return Topology(topo.module_ids, topo.docks, tuple(conns))


@settings(max_examples=150, deadline=None)
@given(topologies(), st.integers(0, 2**32))
def test_renaming_keeps_the_key_and_maps_the_tree(topo: Topology, seed: int) -> None:
    other, names = renamed(topo, seed)
    assert canonical_key(other) == canonical_key(topo)
    assert same_topology(topo, other)
    for m in topo.module_ids:
        assert other.input_connector(names[m]) == topo.input_connector(m)
    mapping = module_mapping(topo, other)
    assert mapping is not None
    relabelled, _ = renamed(topo, seed)  # same seed: same shuffles
    assert (
        Topology(
            tuple(mapping[m] for m in topo.module_ids),
            topo.docks,
            tuple(
                Connection(
                    c.a if c.a.is_dock else Port(mapping[c.a.node], c.a.connector),
                    c.b if c.b.is_dock else Port(mapping[c.b.node], c.b.connector),
                    c.deflection_quarters,
                    c.locked,
                )
                for c in topo.connections
            ),
        )
        == relabelled
    )


@settings(max_examples=150, deadline=None)
@given(topologies(), st.data())
def test_changing_a_deflection_or_lock_or_connector_changes_the_key(
    topo: Topology, data: st.DataObject
) -> None:
    key = canonical_key(topo)
    k = data.draw(st.integers(0, len(topo.connections) - 1))
    c = topo.connections[k]
    q = data.draw(st.sampled_from([q for q in range(4) if q != c.deflection_quarters]))
    changes = [
        rebuilt(topo, k, Connection(c.a, c.b, q, c.locked)),
        rebuilt(topo, k, Connection(c.a, c.b, c.deflection_quarters, not c.locked)),
    ]
    module_end = c.b if not c.b.is_dock else c.a
    free = topo.free_connectors(module_end.node)
    if free:
        moved = data.draw(st.sampled_from(free))
        a, b = (c.a, moved) if module_end == c.b else (moved, c.b)
        changes.append(rebuilt(topo, k, Connection(a, b, c.deflection_quarters, c.locked)))
    for changed in changes:
        assert canonical_key(changed) != key
        assert not same_topology(changed, topo)
        assert module_mapping(changed, topo) is None


def permutation_exists(a: Topology, b: Topology) -> bool:
    """Ground truth by brute force: some renaming of a's modules gives b."""
    if len(a.module_ids) != len(b.module_ids):
        return False
    for perm in itertools.permutations(b.module_ids):
        names = dict(zip(a.module_ids, perm, strict=True))

        def port(p: Port, names: dict[str, str] = names) -> Port:
            return p if p.is_dock else Port(names[p.node], p.connector)

        conns = tuple(
            Connection(port(c.a), port(c.b), c.deflection_quarters, c.locked) for c in a.connections
        )
        if Topology(b.module_ids, a.docks, conns) == b:
            return True
    return False


@settings(max_examples=300, deadline=None)
@given(topologies(1, 4), topologies(1, 4))
def test_keys_agree_with_brute_force_renaming(a: Topology, b: Topology) -> None:
    truth = permutation_exists(a, b)
    assert (canonical_key(a) == canonical_key(b)) == truth
    assert same_topology(a, b) == truth


@settings(max_examples=100, deadline=None)
@given(topologies(2, 9), st.data())
def test_moving_an_end_to_another_module_changes_the_key_exactly_when_not_isomorphic(
    topo: Topology, data: st.DataObject
) -> None:
    k = data.draw(st.integers(0, len(topo.connections) - 1))
    c = topo.connections[k]
    if c.a.is_dock or c.b.is_dock:
        return
    joined = {frozenset((x.a.node, x.b.node)) for x in topo.connections}
    targets = [
        p
        for m in topo.module_ids
        if m not in (c.a.node, c.b.node) and frozenset((m, c.b.node)) not in joined
        for p in topo.free_connectors(m)
    ]
    if not targets:
        return
    changed = rebuilt(
        topo,
        k,
        Connection(data.draw(st.sampled_from(targets)), c.b, c.deflection_quarters, c.locked),
    )
    assert (canonical_key(changed) == canonical_key(topo)) == same_topology(changed, topo)


def test_key_shape_loops_and_docks() -> None:
    docks = (Dock.create("base", (0.0, 0.0, 0.0)), Dock.create("far", (500.0, 0.0, 0.0)))
    ring = Topology(
        ("a", "b", "c"),
        docks[:1],
        (
            Connection(Port("base"), Port("a", "D")),
            Connection(Port("a", "A"), Port("b", "D")),
            Connection(Port("b", "A"), Port("c", "D")),
            Connection(Port("c", "A"), Port("a", "B")),  # closes the loop
        ),
    )
    key = canonical_key(ring)
    assert key.startswith(KEY_PREFIX) and len(key) == len(KEY_PREFIX) + 64
    assert ring.canonical_key == key  # cached on the topology
    # the same modules and connections on another dock, or with an unused dock, differ
    moved = Topology(
        ring.module_ids, docks[1:], (Connection(Port("far"), Port("a", "D")), *ring.connections[1:])
    )
    assert canonical_key(moved) != key
    assert canonical_key(Topology(ring.module_ids, docks, ring.connections)) != key
    # a chain is not a ring
    assert canonical_key(ring.disconnect(Port("c", "A"))) != key
    assert canonical_key(Topology(())) == canonical_key(Topology(()))
