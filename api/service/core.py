"""What the service asks of the project's core, called directly: checking a
configuration, replaying and previewing a plan, following the robot's topology
through an execution's journal.

Configuration checks return the core's problem records (place, code, message); the
HTTP answers render them as problem items (JSON pointer and JSONPath) without reading
any text back. Planning, the one
call the service runs elsewhere (in worker processes) and lets a caller choose, is
:mod:`api.service.domain`'s.
"""

from __future__ import annotations

import json
from dataclasses import dataclass, field
from pathlib import Path
from typing import TYPE_CHECKING, Any

from pydantic import ValidationError

from api.service.problems import ProblemItem, item, problem_item
from kinematics.assembly_validation import document_problems
from topology.canonical import canonical_key
from topology.configuration import Configuration
from topology.convert import configuration_from_document, configuration_to_document
from topology.document import ConfigurationDocument, document_from_data
from topology.errors import ConfigurationFormatError, ModurError, ReplayError
from topology.parts import Port
from topology.plan import PlanDocument
from topology.problems import Problem

if TYPE_CHECKING:
    from kinematics.replay.report import ReplayReport

__all__ = [
    "EXAMPLES",
    "ConfigurationCheck",
    "apply_changes",
    "check_configuration",
    "configuration",
    "example_start",
    "goal_joint_states",
    "preview_html",
    "replay_report",
    "slg_of",
    "topology_differences",
    "with_slg",
]

#: The example configurations of the checkout this package runs from.
EXAMPLES = Path(__file__).resolve().parents[2] / "examples" / "paper_transition"


@dataclass(frozen=True)
class ConfigurationCheck:
    """The outcome of checking a configuration document.

    ``problems`` lists every problem (structural and geometric) as the core's records,
    located in the document; ``errors`` renders them as the HTTP answers' problem items.
    ``configuration`` is the normalised document when it parsed.
    """

    valid: bool
    problems: list[Problem] = field(default_factory=list)
    key: str | None = None
    configuration: dict[str, Any] | None = None

    @property
    def errors(self) -> list[ProblemItem]:
        return [problem_item(p) for p in self.problems]


def check_configuration(data: Any) -> ConfigurationCheck:
    """Every problem of a configuration document: its format, then its structure, then
    (when the structure is sound) its geometry: joint states, loops, overlaps."""
    try:
        document = document_from_data(data)
    except ConfigurationFormatError as exc:
        found = exc.records or [Problem((), str(exc), exc.code)]
        return ConfigurationCheck(valid=False, problems=found)
    normalised = document.model_dump(mode="json")
    try:
        problems = document_problems(document)  # structure, then (when sound) geometry
    except ModurError as exc:  # a numerical failure on a strange document is its problem
        return ConfigurationCheck(
            valid=False, problems=[Problem((), str(exc), exc.code)], configuration=normalised
        )
    if problems:
        return ConfigurationCheck(valid=False, problems=problems, configuration=normalised)
    key = canonical_key(configuration_from_document(document))
    return ConfigurationCheck(valid=True, key=key, configuration=normalised)


def configuration(data: dict[str, Any]) -> Configuration:
    """A checked configuration document (normalised JSON data) as a Configuration."""
    return configuration_from_document(ConfigurationDocument.model_validate(data))


def apply_changes(config: dict[str, Any], entries: list[dict[str, Any]]) -> dict[str, Any]:
    """The configuration after the journal's ``connected`` and ``released`` entries.

    A connection made between two faces that a released connection already joins
    locks it again; a release leaves the faces together (unlocked), as the plan says.
    """
    state = configuration(config)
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


def _plan_document(plan: dict[str, Any]) -> PlanDocument:
    try:
        return PlanDocument.model_validate(plan)
    except ValidationError as exc:
        raise ReplayError(f"the stored plan is not a plan document: {exc}") from exc


def goal_joint_states(options: dict[str, Any], plan: PlanDocument | None = None) -> tuple[str, ...]:
    """The goal joint states a request's options ask for, in the library's spelling; when
    they do not say, what the plan claims (a topology-only goal: none)."""
    from planner import ALL_MODULES

    wanted = options.get("goal_joint_states")
    if wanted is None and plan is not None and plan.goal_match is not None:
        wanted = plan.goal_match.joint_states
    return ALL_MODULES if wanted is None else tuple(wanted)


def _replay(plan: dict[str, Any], options: dict[str, Any]) -> ReplayReport:
    from kinematics.replay import replay

    document = _plan_document(plan)
    return replay(
        document,
        up_to_renaming=options.get("match", "renaming") == "renaming",
        goal_joint_states=goal_joint_states(options, document),
    )


def replay_report(plan: dict[str, Any], options: dict[str, Any]) -> dict[str, Any]:
    """The simulator's report of a plan document (``kinematics.replay``) as JSON data,
    checking the goal as the request asked (renaming, goal joint states).

    Raises:
        ReplayError: the stored plan is not a plan document.
        ConfigurationFormatError, StructureError: its start or goal is not a configuration.
    """
    report: dict[str, Any] = _replay(plan, options).to_json()
    return report


def preview_html(plan: dict[str, Any], options: dict[str, Any]) -> str:
    """The standalone HTML animation of a plan (``modur preview``'s page)."""
    from api.preview import render_html
    from kinematics.replay.preview_frames import plan_frames

    report = _replay(plan, options)
    data = plan_frames(report).to_json(report)
    data["kinds"] = [step["kind"] for step in plan["steps"]]
    return render_html(data, title="MODUR plan preview")


def example_start() -> dict[str, Any]:
    """The start of the paper's transition experiment (``examples/paper_transition``).

    Raises:
        ConfigurationFormatError: the example file is missing or unreadable.
    """
    path = EXAMPLES / "start.json"
    try:
        data: dict[str, Any] = json.loads(path.read_text(encoding="utf-8"))
    except (OSError, ValueError) as exc:
        raise ConfigurationFormatError(f"{path}: the paper's example is missing ({exc})") from exc
    return data
