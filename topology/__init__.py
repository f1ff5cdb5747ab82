"""Structure of MODUR assemblies: modules, connectors, connections and docks (no geometry).

The file format (:mod:`topology.document`), its structural validation
(:mod:`topology.structure`), the networkx graph (:mod:`topology.graph`), the internal
immutable :class:`Configuration` (:mod:`topology.configuration`) with its spanning tree
(:mod:`topology.tree`) and canonical keys (:mod:`topology.canonical`).
"""

from topology.canonical import canonical_key, module_mapping, same_topology, topology_graph
from topology.changes import Change, Connect, Disconnect, SetJointState, SetLocked
from topology.configuration import Configuration, Topology
from topology.convert import (
    configuration_from_document,
    configuration_to_document,
    parse_configuration,
)
from topology.document import (
    ConfigurationDocument,
    configuration_json_schema,
    dump_document,
    parse_document,
)
from topology.graph import document_to_graph, graph_to_document
from topology.parts import CONNECTOR_ORDER, Connection, Connector, Dock, Port
from topology.problems import Problem
from topology.structure import check_structure, structure_problems
from topology.tree import SpanningTree

__all__ = [
    "CONNECTOR_ORDER",
    "Change",
    "Configuration",
    "ConfigurationDocument",
    "Connect",
    "Connection",
    "Connector",
    "Disconnect",
    "Dock",
    "Port",
    "Problem",
    "SetJointState",
    "SetLocked",
    "SpanningTree",
    "Topology",
    "canonical_key",
    "check_structure",
    "configuration_from_document",
    "configuration_json_schema",
    "configuration_to_document",
    "document_to_graph",
    "dump_document",
    "graph_to_document",
    "module_mapping",
    "parse_configuration",
    "parse_document",
    "same_topology",
    "structure_problems",
    "topology_graph",
]
