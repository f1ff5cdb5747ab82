"""The project's own implementations of :class:`api.service.domain.Domain`'s calls.

Configuration checks speak the configuration file's JSON paths; they become the
problem items (JSON pointer and JSONPath) of the HTTP answers here.
"""

from __future__ import annotations

import re
from typing import Any

from pydantic import ValidationError

from api.service.domain import ConfigurationCheck
from api.service.problems import ProblemItem, item
from topology.canonical import canonical_key
from topology.configuration import Configuration
from topology.convert import configuration_from_document, configuration_to_document
from topology.document import ConfigurationDocument, document_from_data
from topology.errors import ConfigurationFormatError, ModurError
from topology.parts import Port
from topology.plan import PlanDocument
from topology.structure import structure_problems

__all__ = [
    "apply_changes",
    "check_configuration",
    "parse_json_path",
    "replay_report",
    "slg_of",
    "topology_differences",
    "with_slg",
]

_TOKEN = re.compile(r"\.([A-Za-z_][A-Za-z0-9_]*)|\[(\d+)\]|\[\"((?:[^\"\\]|\\.)*)\"\]")


def parse_json_path(path: str) -> list[str | int]:
    """``"$.connections[3].b"`` -> ``["connections", 3, "b"]`` (``"$"`` -> ``[]``)."""
    out: list[str | int] = []
    rest = path[1:] if path.startswith("$") else path
    pos = 0
    while pos < len(rest):
        m = _TOKEN.match(rest, pos)
        if m is None:
            out.append(rest[pos:].lstrip("."))
            break
        name, index, quoted = m.groups()
        out.append(name if name is not None else int(index) if index is not None else quoted)
        pos = m.end()
    return out


def _format_items(exc: ConfigurationFormatError) -> list[ProblemItem]:
    cause = exc.__cause__
    if isinstance(cause, ValidationError):
        items = []
        for err in cause.errors():
            loc = list(err["loc"])
            # pydantic names the union member of a connection's end; files have no such level
            loc = [
                p
                for i, p in enumerate(loc)
                if not (p in ("module", "dock") and i > 0 and loc[i - 1] in ("a", "b"))
            ]
            items.append(item(loc, str(err["msg"]), "bad_configuration_format"))
        return items
    text = str(exc)
    where, sep, detail = text.partition(": ")
    if sep and where.startswith("$"):
        return [item(parse_json_path(where), detail, "bad_configuration_format")]
    return [item([], text, "bad_configuration_format")]


def check_configuration(data: Any) -> ConfigurationCheck:
    """Every problem of a configuration document: format, then structure (all at once)."""
    try:
        document = document_from_data(data)
    except ConfigurationFormatError as exc:
        return ConfigurationCheck(valid=False, errors=_format_items(exc))
    problems = structure_problems(document)
    normalised = document.model_dump(mode="json")
    if problems:
        errors = [item(parse_json_path(p.path), p.message, p.code) for p in problems]
        return ConfigurationCheck(valid=False, errors=errors, configuration=normalised)
    key = canonical_key(configuration_from_document(document))
    return ConfigurationCheck(valid=True, key=key, configuration=normalised)


def _configuration(data: dict[str, Any]) -> Configuration:
    return configuration_from_document(ConfigurationDocument.model_validate(data))


def apply_changes(config: dict[str, Any], entries: list[dict[str, Any]]) -> dict[str, Any]:
    """The configuration after the journal's ``connected`` and ``released`` entries.

    A connection made between two faces that a released connection already joins
    locks it again; a release leaves the faces together (unlocked), as the plan says.
    """
    state = _configuration(config)
    for entry in entries:
        modules, connectors = entry.get("modules"), entry.get("connectors")
        if not (isinstance(modules, list) and isinstance(connectors, list)):
            continue
        a, b = (Port(m, c) for m, c in zip(modules, connectors, strict=True))
        if entry.get("event") == "connected":
            if state.topology.connection_at(a) is not None:
                state = state.set_locked(a, True)
            else:
                quarters = round(float(entry.get("deflection_deg", 0)) / 90.0) % 4
                state = state.connect(a, b, deflection_quarters=quarters)
        elif entry.get("event") == "released" and state.topology.connection_at(a) is not None:
            state = state.set_locked(a, False)
    out: dict[str, Any] = configuration_to_document(state).model_dump(mode="json")
    return out


def slg_of(config: dict[str, Any]) -> dict[str, list[float]]:
    """Module id -> its six SLG angles (deg) in a configuration document."""
    return {m["id"]: [float(x) for x in m["slg_deg"]] for m in config.get("modules", [])}


def with_slg(config: dict[str, Any], slg_deg: dict[str, list[float]]) -> dict[str, Any]:
    """A copy of the document with the given modules' joint states replaced."""
    out = dict(config)
    out["modules"] = [
        {**m, "slg_deg": [round(float(x), 3) for x in slg_deg[m["id"]]]}
        if m["id"] in slg_deg
        else dict(m)
        for m in config.get("modules", [])
    ]
    return out


def _locked(config: dict[str, Any]) -> dict[frozenset[tuple[str, str]], float]:
    out: dict[frozenset[tuple[str, str]], float] = {}
    for conn in config.get("connections", []):
        if not conn.get("locked", True):
            continue
        ends = []
        for end in (conn["a"], conn["b"]):
            ends.append(
                ("dock:" + end["dock"], "") if "dock" in end else (end["module"], end["connector"])
            )
        out[frozenset(ends)] = float(conn.get("deflection_deg", 0)) % 360.0
    return out


def _name(ends: frozenset[tuple[str, str]]) -> str:
    return " - ".join(sorted(f"{n}.{c}" if c else n for n, c in ends))


def topology_differences(robot: dict[str, Any], start: dict[str, Any]) -> list[ProblemItem]:
    """How the plan's start differs from the robot's topology: modules, locked connections.

    Released connections are left out: whether their faces still touch is geometry.
    """
    out: list[ProblemItem] = []
    have = {m["id"] for m in robot.get("modules", [])}
    for i, module in enumerate(start.get("modules", [])):
        if module["id"] not in have:
            out.append(item(["start", "modules", i], f"module {module['id']} is not on the robot"))
    robot_conns, start_conns = _locked(robot), _locked(start)
    for i, conn in enumerate(start.get("connections", [])):
        ends = frozenset(
            ("dock:" + e["dock"], "") if "dock" in e else (e["module"], e["connector"])
            for e in (conn["a"], conn["b"])
        )
        if ends not in start_conns:
            continue
        if ends not in robot_conns:
            out.append(item(["start", "connections", i], f"{_name(ends)}: not locked on the robot"))
        elif robot_conns[ends] != start_conns[ends]:
            out.append(
                item(
                    ["start", "connections", i, "deflection_deg"],
                    f"{_name(ends)}: deflection {start_conns[ends]:g} deg in the plan, "
                    f"{robot_conns[ends]:g} deg on the robot",
                )
            )
    for ends in robot_conns.keys() - start_conns.keys():
        if all(n.startswith("dock:") or n in {m["id"] for m in start["modules"]} for n, _ in ends):
            out.append(
                item(
                    ["start", "connections"],
                    f"{_name(ends)}: locked on the robot, missing from the plan's start",
                )
            )
    return out


def replay_report(plan: dict[str, Any]) -> dict[str, Any]:
    """The simulator's report of a plan document (``kinematics.replay``) as JSON data.

    Raises:
        ModurError: the plan's start or goal is not a configuration at all.
    """
    from kinematics.replay import replay

    try:
        document = PlanDocument.model_validate(plan)
    except ValidationError as exc:
        raise ModurError(f"the stored plan is not a plan document: {exc}") from exc
    report: dict[str, Any] = replay(document).to_json()
    return report
