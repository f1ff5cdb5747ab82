"""Reading configuration files for the sub-commands (the one place they are opened)."""

from __future__ import annotations

from pathlib import Path

from topology.configuration import Configuration
from topology.convert import configuration_from_document
from topology.document import ConfigurationDocument, parse_document
from topology.errors import ConfigurationFormatError, InputError, StructureError

__all__ = ["read_configuration", "read_document"]


def read_document(path: str | Path) -> ConfigurationDocument:
    """Read and parse a configuration file.

    Raises:
        InputError: the file cannot be read.
        ConfigurationFormatError: it is not a configuration document (message names
            the file and the JSON paths).
    """
    try:
        data = Path(path).read_bytes()
    except OSError as exc:
        raise InputError(f"{path}: cannot read: {exc.strerror or exc}") from exc
    try:
        return parse_document(data)
    except ConfigurationFormatError as exc:
        raise ConfigurationFormatError(f"{path}: {exc}") from exc


def read_configuration(path: str | Path) -> Configuration:
    """Read a configuration file and build the configuration.

    Raises:
        InputError, ConfigurationFormatError: see :func:`read_document`.
        StructureError: structural problems, all listed.
    """
    document = read_document(path)
    try:
        return configuration_from_document(document)
    except StructureError as exc:
        raise StructureError(f"{path}: {exc}", exc.problems) from exc
