"""Configuration documents (degrees, the file) to configurations (radians) and back."""

from __future__ import annotations

import numpy as np

from topology.configuration import Configuration, Topology
from topology.document import (
    FORMAT_NAME,
    FORMAT_VERSION,
    ConfigurationDocument,
    ConnectionSpec,
    DockEnd,
    DockSpec,
    ModuleEnd,
    ModuleSpec,
    parse_document,
)
from topology.errors import ConfigurationError
from topology.parts import Connection, Dock, Port
from topology.problems import Problem
from topology.structure import check_structure
from topology.units import deg_to_rad, rad_to_deg

__all__ = [
    "DEGREE_DECIMALS",
    "configuration_from_document",
    "configuration_to_document",
    "missing_joint_state_problems",
    "parse_configuration",
    "topology_from_document",
    "topology_to_document",
]

#: Decimals of the degrees written to files: far below any sensor's resolution, and
#: enough that degrees read, converted to radians and written back come out unchanged.
DEGREE_DECIMALS = 9


def _port(end: ModuleEnd | DockEnd) -> Port:
    if isinstance(end, DockEnd):
        return Port(end.dock)
    return Port(end.module, end.connector)


def _end(port: Port) -> ModuleEnd | DockEnd:
    if port.connector is None:
        return DockEnd(dock=port.node)
    return ModuleEnd(module=port.node, connector=port.connector)


def topology_from_document(document: ConfigurationDocument) -> Topology:
    """The topology a document describes (joint states, if any, are not read).

    Deflections become quarter turns (mod 360 deg), dock axes unit vectors (x made
    exactly perpendicular to z).

    Raises:
        StructureError: the document has structural problems; ``problems`` lists all of
            them with their JSON paths (see :func:`topology.structure.structure_problems`).
    """
    check_structure(document)
    docks = tuple(
        Dock.create(
            d.id,
            (d.position_mm[0], d.position_mm[1], d.position_mm[2]),
            (d.z_axis[0], d.z_axis[1], d.z_axis[2]),
            (d.x_axis[0], d.x_axis[1], d.x_axis[2]),
        )
        for d in document.docks
    )
    connections = tuple(
        Connection(_port(c.a), _port(c.b), round(c.deflection_deg / 90.0) % 4, locked=c.locked)
        for c in document.connections
    )
    return Topology(tuple(m.id for m in document.modules), docks, connections)


def missing_joint_state_problems(document: ConfigurationDocument) -> list[Problem]:
    """A ``missing_joint_state`` problem for every module without ``slg_deg``."""
    return [
        Problem(
            ("modules", i, "slg_deg"),
            f"module {document.modules[i].id!r} has no joint state (a topology-only "
            "module: `modur config realize` finds one)",
            "missing_joint_state",
        )
        for i in document.missing_joint_states
    ]


def configuration_from_document(document: ConfigurationDocument) -> Configuration:
    """The configuration a document describes.

    Deflections become quarter turns (mod 360 deg), SLG angles radians, dock axes unit
    vectors (x made exactly perpendicular to z).

    Raises:
        StructureError: the document has structural problems; ``problems`` lists all of
            them with their JSON paths (see :func:`topology.structure.structure_problems`).
        ConfigurationError: a module has no joint state (a topology-only document:
            see :func:`topology_from_document`); ``problems`` names every such module.
    """
    topology = topology_from_document(document)
    missing = missing_joint_state_problems(document)
    if missing:
        raise ConfigurationError(
            f"the configuration is topology-only: {len(missing)} module(s) have no joint state",
            missing,
        )
    slg_deg = np.array([m.slg_deg for m in document.modules], dtype=np.float64)
    return Configuration(
        topology,
        deg_to_rad(slg_deg.reshape(-1, 6)),
        tuple(m.address for m in document.modules),
        document.name,
    )


def _deg(value_rad: float) -> float:
    value = round(rad_to_deg(value_rad), DEGREE_DECIMALS)
    return value + 0.0  # no "-0.0" in files


def topology_to_document(
    topology: Topology, *, name: str | None = None, addresses: tuple[str | None, ...] = ()
) -> ConfigurationDocument:
    """The topology-only document of a topology (no joint states)."""
    addresses = addresses or (None,) * len(topology.module_ids)
    docks = [
        DockSpec(
            id=d.id,
            position_mm=list(d.position_mm),
            z_axis=list(d.z_axis),
            x_axis=list(d.x_axis),
        )
        for d in topology.docks
    ]
    connections = [
        ConnectionSpec(
            a=_end(c.a),
            b=_end(c.b),
            deflection_deg=90.0 * c.deflection_quarters,
            locked=c.locked,
        )
        for c in topology.connections
    ]
    return ConfigurationDocument(
        format=FORMAT_NAME,
        version=FORMAT_VERSION,
        name=name,
        docks=docks,
        modules=[ModuleSpec(id=m, address=addresses[i]) for i, m in enumerate(topology.module_ids)],
        connections=connections,
    )


def configuration_to_document(configuration: Configuration) -> ConfigurationDocument:
    """The document of a configuration (degrees with :data:`DEGREE_DECIMALS` decimals)."""
    document = topology_to_document(
        configuration.topology, name=configuration.name, addresses=configuration.addresses
    )
    modules = [
        spec.model_copy(update={"slg_deg": [_deg(float(v)) for v in configuration.slg_rad[i]]})
        for i, spec in enumerate(document.modules)
    ]
    return document.model_copy(update={"modules": modules})


def parse_configuration(text: str | bytes) -> Configuration:
    """Parse JSON text straight to a configuration.

    Raises:
        ConfigurationFormatError: the text is not a configuration document.
        StructureError: it is one, with structural problems (all listed).
    """
    return configuration_from_document(parse_document(text))
