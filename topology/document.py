"""The configuration file format (version 1): pydantic models, parsing, JSON Schema.

A configuration document is what a user writes down: the docks fixed to the world, the
modules with their joint states, and the connections between connectors. It is the
edge of the project, so it speaks degrees and millimetres; :mod:`topology.configuration`
turns it into the internal :class:`~topology.configuration.Configuration` (radians).

Example (two modules on one dock)::

    {
      "format": "modur-configuration",
      "version": 1,
      "docks": [{"id": "base", "position_mm": [0, 0, 0]}],
      "modules": [
        {"id": "m1", "slg_deg": [109.47, 109.47, 109.47, 109.47, 109.47, 109.47]},
        {"id": "m2", "slg_deg": [109.47, 109.47, 109.47, 109.47, 109.47, 109.47]}
      ],
      "connections": [
        {"a": {"dock": "base"}, "b": {"module": "m1", "connector": "D"},
         "deflection_deg": 0},
        {"a": {"module": "m1", "connector": "A"}, "b": {"module": "m2", "connector": "D"},
         "deflection_deg": 90, "locked": true}
      ]
    }

Parsing checks the shape of the file only (types, required fields, the version);
whether the ids, connectors and deflections make sense is
:func:`topology.structure.structure_problems`.
"""

from __future__ import annotations

import json
from typing import Annotated, Any, Final, Literal

from pydantic import (
    BaseModel,
    BeforeValidator,
    ConfigDict,
    Discriminator,
    Field,
    Strict,
    Tag,
    ValidationError,
    field_serializer,
)

from topology.errors import ConfigurationFormatError
from topology.problems import Location, Problem

__all__ = [
    "CONNECTOR_NAMES",
    "FORMAT_NAME",
    "FORMAT_VERSION",
    "ConfigurationDocument",
    "ConnectionSpec",
    "DockEnd",
    "DockSpec",
    "EndpointSpec",
    "ModuleEnd",
    "ModuleSpec",
    "configuration_json_schema",
    "document_from_data",
    "dump_document",
    "parse_document",
]

FORMAT_NAME: Final = "modur-configuration"
FORMAT_VERSION: Final = 1
CONNECTOR_NAMES: tuple[str, ...] = ("A", "B", "C", "D")

Identifier = Annotated[
    str,
    Field(
        min_length=1,
        max_length=64,
        pattern=r"^[A-Za-z0-9_.:-]+$",
        description="Letters, digits and _ . : - (at most 64).",
    ),
]
#: A number of the file: a JSON number, never ``true``/``false`` or a string of digits.
Number = Annotated[float, Strict()]
Vector3 = Annotated[list[Number], Field(min_length=3, max_length=3)]
ConnectorName = Literal["A", "B", "C", "D"]


class _Spec(BaseModel):
    model_config = ConfigDict(extra="forbid", frozen=True, allow_inf_nan=False)


class ModuleSpec(_Spec):
    """One module: its id, optional hardware address and joint state."""

    id: Identifier
    address: str | None = Field(
        default=None,
        description="Hardware address the bridge resolves (a serial port or a bus id); "
        "opaque to the planner.",
    )
    slg_deg: Annotated[list[Number], Field(min_length=6, max_length=6)] | None = Field(
        default=None,
        description="The six SLG arc angles in degrees, in the order AB, AC, AD, BC, BD, CD "
        "(physical connectors, independent of which connector is the input). Left out in "
        "a topology-only goal: the planner then matches the topology alone, and "
        "`modur config realize` finds joint states.",
    )


class DockSpec(_Spec):
    """A connector frame fixed to the world.

    position_mm is the centre of the dock's mating face; z_axis its outward
    normal (a module docked here has its centre at position_mm + L * z_axis);
    x_axis the deflection reference in the face (deflection 0 puts the docked
    connector's x axis along it). Axes need not be unit length; x_axis must be
    perpendicular to z_axis. A dock on the base plane has z = 0 and z_axis up.
    """

    id: Identifier
    position_mm: Vector3
    z_axis: Vector3 = Field(default_factory=lambda: [0.0, 0.0, 1.0])
    x_axis: Vector3 = Field(default_factory=lambda: [1.0, 0.0, 0.0])


class ModuleEnd(_Spec):
    """A connection's end on a module's physical connector."""

    module: Identifier
    connector: ConnectorName


class DockEnd(_Spec):
    """A connection's end on a dock."""

    dock: Identifier


def _module_entry(value: Any) -> Any:
    # A module given only as its id (a topology-only goal) is {"id": ...}.
    return {"id": value} if isinstance(value, str) else value


ModuleEntry = Annotated[ModuleSpec, BeforeValidator(_module_entry)]


def _end_kind(value: Any) -> str:
    if isinstance(value, dict):
        return "dock" if "dock" in value else "module"
    return "dock" if isinstance(value, DockEnd) else "module"


EndpointSpec = Annotated[
    Annotated[ModuleEnd, Tag("module")] | Annotated[DockEnd, Tag("dock")],
    Discriminator(_end_kind),
]


class ConnectionSpec(_Spec):
    """Two mated connector faces. deflection_deg: a multiple of 90 (0, 90, 180, 270).

    locked: the hooks hold (carries load, defines the spanning tree); released
    faces still touch (a connection whose faces part is removed from the file).
    """

    a: EndpointSpec
    b: EndpointSpec
    deflection_deg: Number
    locked: Annotated[bool, Strict()] = True

    @field_serializer("deflection_deg")
    def _whole_degrees(self, value: float) -> float | int:
        return int(value) if float(value).is_integer() else value


class ConfigurationDocument(_Spec):
    """A whole configuration file (format version 1).

    A module without ``slg_deg`` makes the document topology-only
    (:attr:`topology_only`): a goal the planner matches by its topology alone, or the
    input of realisation; it is not yet a configuration the robot can be in.
    """

    format: Literal["modur-configuration"]
    version: Literal[1]
    name: str | None = None
    docks: list[DockSpec] = Field(default_factory=list)
    modules: list[ModuleEntry] = Field(
        default_factory=list,
        description="The modules: objects, or (in a topology-only goal) bare ids.",
    )
    connections: list[ConnectionSpec] = Field(default_factory=list)

    @property
    def topology_only(self) -> bool:
        """True when some module has no joint state (``slg_deg`` left out)."""
        return any(m.slg_deg is None for m in self.modules)

    @property
    def missing_joint_states(self) -> list[int]:
        """Indices of the modules without a joint state."""
        return [i for i, m in enumerate(self.modules) if m.slg_deg is None]


def _format_location(loc: tuple[int | str, ...]) -> Location:
    # pydantic puts the union tag ("module"/"dock") after a connection's end; a user's
    # file has no such level, so it is left out of the place.
    return tuple(
        part
        for i, part in enumerate(loc)
        if isinstance(part, int)
        or not (part in ("module", "dock") and i > 0 and loc[i - 1] in ("a", "b"))
    )


def _format_error(message: str, location: Location = ()) -> ConfigurationFormatError:
    problem = Problem(location, message, ConfigurationFormatError.code)
    return ConfigurationFormatError(str(problem), [problem])


def document_from_data(data: object) -> ConfigurationDocument:
    """Validate already-decoded JSON data as a configuration document.

    Raises:
        ConfigurationFormatError: not an object, an unsupported format or version, or
            fields of the wrong shape; the message lists every problem with its JSON
            path, ``records`` the same as :class:`~topology.problems.Problem` records.
    """
    if not isinstance(data, dict):
        raise _format_error("a configuration must be a JSON object")
    fmt, version = data.get("format"), data.get("version")
    if fmt is not None and fmt != FORMAT_NAME:
        raise _format_error(f"expected {FORMAT_NAME!r}, got {fmt!r}", ("format",))
    if version is not None and (isinstance(version, bool) or version != FORMAT_VERSION):
        raise _format_error(
            f"unsupported configuration version {version!r} "
            f"(this program reads version {FORMAT_VERSION})",
            ("version",),
        )
    try:
        return ConfigurationDocument.model_validate(data)
    except ValidationError as exc:
        problems = [
            Problem(_format_location(e["loc"]), str(e["msg"]), ConfigurationFormatError.code)
            for e in exc.errors()
        ]
        raise ConfigurationFormatError(
            "configuration does not match the format:\n  " + "\n  ".join(str(p) for p in problems),
            problems,
        ) from exc


def parse_document(text: str | bytes) -> ConfigurationDocument:
    """Parse JSON text as a configuration document.

    Raises:
        ConfigurationFormatError: invalid JSON (with line and column) or a document that
            does not match the format (see :func:`document_from_data`).
    """
    try:
        data = json.loads(text)
    except json.JSONDecodeError as exc:
        raise ConfigurationFormatError(
            f"not valid JSON: {exc.msg} at line {exc.lineno} column {exc.colno}"
        ) from exc
    except UnicodeDecodeError as exc:
        raise ConfigurationFormatError(f"not UTF-8 text: {exc}") from exc
    return document_from_data(data)


def dump_document(document: ConfigurationDocument) -> str:
    """The document as JSON text, one dock, module or connection per line, unset
    optional fields (address, name) left out; ``parse_document(dump_document(d)) == d``."""
    data = document.model_dump(mode="json", exclude_none=True)
    lines = []
    for key, value in data.items():
        if isinstance(value, list) and value:
            items = ",\n".join(f"    {json.dumps(item)}" for item in value)
            lines.append(f"  {json.dumps(key)}: [\n{items}\n  ]")
        else:
            lines.append(f"  {json.dumps(key)}: {json.dumps(value)}")
    return "{\n" + ",\n".join(lines) + "\n}\n"


def configuration_json_schema() -> dict[str, Any]:
    """The JSON Schema (draft 2020-12) of configuration documents, version 1."""
    schema = ConfigurationDocument.model_json_schema()
    modules = schema["properties"]["modules"]
    modules["items"] = {
        "anyOf": [modules["items"], schema["$defs"]["ModuleSpec"]["properties"]["id"]]
    }
    schema["$schema"] = "https://json-schema.org/draft/2020-12/schema"
    schema["title"] = "MODUR configuration (version 1)"
    return schema
