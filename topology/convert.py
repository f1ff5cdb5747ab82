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
from topology.parts import Connection, Dock, Port
from topology.structure import check_structure
from topology.units import deg_to_rad, rad_to_deg

__all__ = [
    "DEGREE_DECIMALS",
    "configuration_from_document",
    "configuration_to_document",
    "parse_configuration",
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


def configuration_from_document(document: ConfigurationDocument) -> Configuration:
    """The configuration a document describes.

    Deflections become quarter turns (mod 360 deg), SLG angles radians, dock axes unit
    vectors (x made exactly perpendicular to z).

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
    topology = Topology(tuple(m.id for m in document.modules), docks, connections)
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


def configuration_to_document(configuration: Configuration) -> ConfigurationDocument:
    """The document of a configuration (degrees with :data:`DEGREE_DECIMALS` decimals)."""
    topo = configuration.topology
    modules = [
        ModuleSpec(
            id=module_id,
            address=configuration.addresses[i],
            slg_deg=[_deg(float(v)) for v in configuration.slg_rad[i]],
        )
        for i, module_id in enumerate(topo.module_ids)
    ]
    docks = [
        DockSpec(
            id=d.id,
            position_mm=list(d.position_mm),
            z_axis=list(d.z_axis),
            x_axis=list(d.x_axis),
        )
        for d in topo.docks
    ]
    connections = [
        ConnectionSpec(
            a=_end(c.a),
            b=_end(c.b),
            deflection_deg=90.0 * c.deflection_quarters,
            locked=c.locked,
        )
        for c in topo.connections
    ]
    return ConfigurationDocument(
        format=FORMAT_NAME,
        version=FORMAT_VERSION,
        name=configuration.name,
        docks=docks,
        modules=modules,
        connections=connections,
    )


def parse_configuration(text: str | bytes) -> Configuration:
    """Parse JSON text straight to a configuration.

    Raises:
        ConfigurationFormatError: the text is not a configuration document.
        StructureError: it is one, with structural problems (all listed).
    """
    return configuration_from_document(parse_document(text))
