"""Reading configuration files for the sub-commands (the one place they are opened)."""

from __future__ import annotations

from pathlib import Path

from topology.configuration import Configuration, Topology
from topology.convert import configuration_from_document, topology_from_document
from topology.document import ConfigurationDocument, parse_document
from topology.errors import (
    ConfigurationError,
    ConfigurationFormatError,
    InputError,
    StructureError,
)
from topology.notation import looks_like_notation, parse_notation

__all__ = ["read_configuration", "read_document", "read_topology"]


def read_document(path: str | Path) -> ConfigurationDocument:
    """Read and parse a configuration file: the JSON format, or the compact notation
    of a topology (:mod:`topology.notation`) when the text does not start with ``{``.

    Raises:
        InputError: the file cannot be read.
        ConfigurationFormatError: it is not a configuration document (message names
            the file and the JSON paths, or the line and column in the notation).
        StructureError: notation whose topology has structural problems.
    """
    try:
        data = Path(path).read_bytes()
    except OSError as exc:
        raise InputError(f"{path}: cannot read: {exc.strerror or exc}") from exc
    try:
        if looks_like_notation(data):
            return parse_notation(data.decode("utf-8"), name=Path(path).stem)
        return parse_document(data)
    except UnicodeDecodeError as exc:
        raise ConfigurationFormatError(f"{path}: not UTF-8 text ({exc})") from exc
    except ConfigurationFormatError as exc:
        raise ConfigurationFormatError(f"{path}: {exc}", exc.records) from exc
    except StructureError as exc:
        raise StructureError(f"{path}: {exc}", exc.records or exc.problems) from exc


def read_configuration(path: str | Path) -> Configuration:
    """Read a configuration file and build the configuration.

    Raises:
        InputError, ConfigurationFormatError: see :func:`read_document`.
        StructureError: structural problems, all listed.
        ConfigurationError: a topology-only file (modules without joint states).
    """
    document = read_document(path)
    try:
        return configuration_from_document(document)
    except ConfigurationError as exc:
        raise type(exc)(f"{path}: {exc}", exc.records or exc.problems) from exc


def read_topology(path: str | Path) -> Topology:
    """Read a configuration or topology file for its topology (joint states not needed).

    Raises:
        InputError, ConfigurationFormatError: see :func:`read_document`.
        StructureError: structural problems, all listed.
    """
    document = read_document(path)
    try:
        return topology_from_document(document)
    except StructureError as exc:
        raise StructureError(f"{path}: {exc}", exc.records or exc.problems) from exc
