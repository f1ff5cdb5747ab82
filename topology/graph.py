"""The networkx graph of a configuration document, and back, losslessly.

Nodes are modules and docks, keyed by id, with ``kind`` ("module" or "dock"), ``order``
(position in the file's list) and the document's fields (``address``, ``slg_deg``;
``position_mm``, ``z_axis``, ``x_axis``). Edges are connections in a
:class:`networkx.MultiGraph` keyed by their position in the file, with ``a`` and ``b``
(``(node_id, connector)``, connector None on a dock), ``deflection_deg`` and
``locked``. ``graph_to_document(document_to_graph(d)) == d`` for every document whose
ids are unique, even one with other structural problems (an edge may name an unknown
id: its node then has no ``kind``).
"""

from __future__ import annotations

from typing import Any

import networkx as nx
from pydantic import ValidationError

from topology.document import (
    FORMAT_NAME,
    FORMAT_VERSION,
    ConfigurationDocument,
    ConnectionSpec,
    DockEnd,
    DockSpec,
    ModuleEnd,
    ModuleSpec,
)
from topology.errors import ConfigurationFormatError, StructureError

__all__ = ["document_to_graph", "graph_to_document"]


def _end_tuple(end: ModuleEnd | DockEnd) -> tuple[str, str | None]:
    return (end.module, end.connector) if isinstance(end, ModuleEnd) else (end.dock, None)


def _end_spec(end: tuple[str, str | None]) -> ModuleEnd | DockEnd:
    node, connector = end
    if connector is None:
        return DockEnd(dock=node)
    return ModuleEnd.model_validate({"module": node, "connector": connector})


def document_to_graph(document: ConfigurationDocument) -> nx.MultiGraph:
    """The graph of ``document`` (see the module docstring for its attributes).

    Raises:
        StructureError: two modules or docks share an id (a graph cannot hold both).
    """
    graph = nx.MultiGraph(format=document.format, version=document.version, name=document.name)
    duplicates: list[str] = []
    for i, d in enumerate(document.docks):
        if d.id in graph:
            duplicates.append(f"$.docks[{i}].id: duplicate id {d.id!r}")
        graph.add_node(
            d.id,
            kind="dock",
            order=i,
            position_mm=list(d.position_mm),
            z_axis=list(d.z_axis),
            x_axis=list(d.x_axis),
        )
    for i, m in enumerate(document.modules):
        if m.id in graph:
            duplicates.append(f"$.modules[{i}].id: duplicate id {m.id!r}")
        graph.add_node(
            m.id,
            kind="module",
            order=i,
            address=m.address,
            slg_deg=None if m.slg_deg is None else list(m.slg_deg),
        )
    if duplicates:
        raise StructureError("ids must be unique to build the graph", duplicates)
    for i, c in enumerate(document.connections):
        a, b = _end_tuple(c.a), _end_tuple(c.b)
        graph.add_edge(
            a[0], b[0], key=i, order=i, a=a, b=b, deflection_deg=c.deflection_deg, locked=c.locked
        )
    return graph


def _sorted_by_order(items: list[tuple[Any, dict[str, Any]]]) -> list[tuple[Any, dict[str, Any]]]:
    # Graphs built by hand may lack ``order``: such items keep their insertion order,
    # after the ordered ones.
    indexed = list(enumerate(items))
    indexed.sort(key=lambda t: (t[1][1].get("order", float("inf")), t[0]))
    return [item for _, item in indexed]


def graph_to_document(graph: nx.MultiGraph) -> ConfigurationDocument:
    """The document of a graph made by :func:`document_to_graph` (or alike by hand).

    Raises:
        ConfigurationFormatError: a missing attribute or one of the wrong shape.
    """
    try:
        return _graph_to_document(graph)
    except (KeyError, TypeError, ValidationError) as exc:
        raise ConfigurationFormatError(f"graph is not a configuration: {exc}") from exc


def _graph_to_document(graph: nx.MultiGraph) -> ConfigurationDocument:
    nodes = list(graph.nodes(data=True))
    docks = [
        DockSpec(id=n, position_mm=a["position_mm"], z_axis=a["z_axis"], x_axis=a["x_axis"])
        for n, a in _sorted_by_order([x for x in nodes if x[1].get("kind") == "dock"])
    ]
    modules = [
        ModuleSpec(id=n, address=a.get("address"), slg_deg=a["slg_deg"])
        for n, a in _sorted_by_order([x for x in nodes if x[1].get("kind") == "module"])
    ]
    edges = [(None, attrs) for _, _, attrs in graph.edges(data=True)]
    connections = [
        ConnectionSpec(
            a=_end_spec(attrs["a"]),
            b=_end_spec(attrs["b"]),
            deflection_deg=attrs["deflection_deg"],
            locked=attrs.get("locked", True),
        )
        for _, attrs in _sorted_by_order(edges)
    ]
    return ConfigurationDocument(
        format=graph.graph.get("format", FORMAT_NAME),
        version=graph.graph.get("version", FORMAT_VERSION),
        name=graph.graph.get("name"),
        docks=docks,
        modules=modules,
        connections=connections,
    )
