"""Canonical keys of topologies: equal exactly when equal up to renaming modules.

Modules are interchangeable; their physical connectors (A, B, C, D), the docks (by id),
and every connection's ends, deflection and locked state are not. The topology becomes
a vertex-coloured graph:

* one vertex per module (colour ``M``) and per dock (colour ``d:<id>``);
* per used module connector, a vertex coloured ``c:<name>`` joined to its module;
* per connection, a vertex coloured ``l:<quarter turns>:<L|R>`` (locked or released)
  joined to its two ends (connector vertices, or a dock vertex).

Unused connectors are left out (every module has all four, so they carry nothing).
nauty (through pynauty) computes the canonical form of this graph exactly, loops and
all; the key is the SHA-256 of the ordered colour classes and nauty's certificate.
Joint states, addresses, names and dock poses are not part of the key.
:func:`same_topology` decides the same question independently, by networkx
isomorphism, and :func:`module_mapping` returns the renaming.
"""

from __future__ import annotations

import hashlib
from collections.abc import Callable
from typing import Any

import networkx as nx
import pynauty

from topology.configuration import Configuration, Topology

__all__ = ["KEY_PREFIX", "canonical_key", "module_mapping", "same_topology", "topology_graph"]

#: Prefix of every key; it changes whenever the encoding does.
KEY_PREFIX = "t1-"


def _topology(x: Topology | Configuration) -> Topology:
    return x.topology if isinstance(x, Configuration) else x


def _coloured(topology: Topology) -> tuple[list[str], list[tuple[int, int]], list[str]]:
    """Vertex colours, edges and, per module vertex, its id (module vertices come first)."""
    ids = list(topology.module_ids)
    colours = ["M"] * len(ids)
    vertex: dict[str, int] = {m: i for i, m in enumerate(ids)}
    for dock in sorted(topology.dock_ids):
        vertex[dock] = len(colours)
        colours.append(f"d:{dock}")
    edges: list[tuple[int, int]] = []
    for conn in topology.connections:
        link = len(colours)
        colours.append(f"l:{conn.deflection_quarters}:{'L' if conn.locked else 'R'}")
        for port in conn.ports:
            if port.connector is None:
                edges.append((link, vertex[port.node]))
            else:
                end = len(colours)
                colours.append(f"c:{port.connector}")
                edges.append((end, vertex[port.node]))
                edges.append((end, link))
    return colours, edges, ids


def canonical_key(x: Topology | Configuration) -> str:
    """The canonical key of a topology (a configuration's joint state is ignored).

    Two keys are equal exactly when the topologies are the same up to renaming
    modules (up to SHA-256 collisions). About 1 ms for 100 modules.

    >>> canonical_key(cfg) == canonical_key(renamed_cfg)  # doctest: +SKIP
    True
    """
    colours, edges, _ = _coloured(_topology(x))
    classes: dict[str, set[int]] = {}
    for v, colour in enumerate(colours):
        classes.setdefault(colour, set()).add(v)
    order = sorted(classes)
    adjacency: dict[int, list[int]] = {}
    for u, v in edges:
        adjacency.setdefault(u, []).append(v)
    graph = pynauty.Graph(
        len(colours),
        directed=False,
        adjacency_dict=adjacency,
        vertex_coloring=[classes[c] for c in order],
    )
    digest = hashlib.sha256()
    digest.update(repr([(c, len(classes[c])) for c in order]).encode())
    digest.update(pynauty.certificate(graph))
    return KEY_PREFIX + digest.hexdigest()


def topology_graph(x: Topology | Configuration) -> nx.Graph:
    """The coloured graph the key is computed from (node attribute ``colour``; module
    vertices also carry ``module`` = their id)."""
    colours, edges, ids = _coloured(_topology(x))
    graph = nx.Graph()
    for v, colour in enumerate(colours):
        graph.add_node(v, colour=colour)
    for i, module_id in enumerate(ids):
        graph.nodes[i]["module"] = module_id
    graph.add_edges_from(edges)
    return graph


def _same_colour(a: dict[str, Any], b: dict[str, Any]) -> bool:
    return bool(a["colour"] == b["colour"])


def _matcher(a: Topology | Configuration, b: Topology | Configuration) -> Any:
    node_match: Callable[[dict[str, Any], dict[str, Any]], bool] = _same_colour
    return nx.algorithms.isomorphism.GraphMatcher(
        topology_graph(a), topology_graph(b), node_match=node_match
    )


def same_topology(a: Topology | Configuration, b: Topology | Configuration) -> bool:
    """Whether ``a`` and ``b`` are the same up to renaming modules (networkx VF2)."""
    return bool(_matcher(a, b).is_isomorphic())


def module_mapping(
    a: Topology | Configuration, b: Topology | Configuration
) -> dict[str, str] | None:
    """A renaming of ``a``'s module ids onto ``b``'s that makes them equal, or None."""
    matcher = _matcher(a, b)
    if not matcher.is_isomorphic():
        return None
    ga, gb = matcher.G1, matcher.G2
    return {
        ga.nodes[u]["module"]: gb.nodes[v]["module"]
        for u, v in matcher.mapping.items()
        if "module" in ga.nodes[u]
    }
