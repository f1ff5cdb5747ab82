"""The project's own implementations of :class:`api.service.domain.Domain`'s calls.

Configuration checks speak the configuration file's JSON paths; they become the
problem items (JSON pointer and JSONPath) of the HTTP answers here.
"""

from __future__ import annotations

import json
import re
from collections.abc import Callable
from pathlib import Path
from typing import TYPE_CHECKING, Any

from pydantic import ValidationError

from api.service.domain import ConfigurationCheck, Domain
from api.service.problems import ProblemItem, item
from kinematics.assembly_validation import document_problems
from topology.canonical import canonical_key
from topology.configuration import Configuration
from topology.convert import configuration_from_document, configuration_to_document
from topology.document import ConfigurationDocument, document_from_data
from topology.errors import ConfigurationFormatError, ModurError, ReplayError
from topology.parts import Port
from topology.plan import PlanDocument

if TYPE_CHECKING:
    from kinematics.replay.report import ReplayReport

__all__ = [
    "EXAMPLES",
    "apply_changes",
    "check_configuration",
    "domain",
    "example_start",
    "parse_json_path",
    "plan_job",
    "preview_html",
    "replay_report",
    "slg_of",
    "topology_differences",
    "warm_up",
    "with_slg",
]

#: The example configurations of the checkout this package runs from.
EXAMPLES = Path(__file__).resolve().parents[2] / "examples" / "paper_transition"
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
    """Every problem of a configuration document: its format, then its structure, then
    (when the structure is sound) its geometry: joint states, loops, overlaps."""
    try:
        document = document_from_data(data)
    except ConfigurationFormatError as exc:
        return ConfigurationCheck(valid=False, errors=_format_items(exc))
    normalised = document.model_dump(mode="json")
    try:
        problems = document_problems(document)  # structure, then (when sound) geometry
    except ModurError as exc:  # a numerical failure on a strange document is its problem
        return ConfigurationCheck(
            valid=False, errors=[item([], str(exc), exc.code)], configuration=normalised
        )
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


def _plan_document(plan: dict[str, Any]) -> PlanDocument:
    try:
        return PlanDocument.model_validate(plan)
    except ValidationError as exc:
        raise ReplayError(f"the stored plan is not a plan document: {exc}") from exc


def _goal_joint_states(options: dict[str, Any]) -> tuple[str, ...]:
    wanted = options.get("goal_joint_states")
    return ("*",) if wanted is None else tuple(wanted)


def _replay(plan: dict[str, Any], options: dict[str, Any]) -> ReplayReport:
    from kinematics.replay import replay

    return replay(
        _plan_document(plan),
        up_to_renaming=options.get("match", "renaming") == "renaming",
        goal_joint_states=_goal_joint_states(options),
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


def plan_job(
    start: dict[str, Any],
    goal: dict[str, Any],
    options: dict[str, Any],
    *,
    should_stop: Callable[[], bool],
    progress: Callable[[dict[str, Any]], None],
) -> dict[str, Any]:
    """One planning call (:func:`planner.plan`) on configuration documents; runs in a
    planning worker process. Returns the plan document as JSON data.

    Raises:
        InvalidProblem, NoPlanFound, PlanningTimeout, PlanningCancelled: the planner's.
        InputError: an option the planner refuses.
    """
    from planner import ALL_MODULES, PlanOptions, plan

    wanted = options.get("goal_joint_states")
    plan_options = PlanOptions(
        planner=options.get("planner", "astar"),
        ompl_planner=options.get("ompl_planner", "RRTConnect"),
        time_limit_s=float(options["time_limit_s"]),
        max_expansions=options.get("max_expansions") or PlanOptions.max_expansions,
        seed=int(options.get("seed", 0)),
        match=options.get("match", "renaming"),
        goal_joint_states=ALL_MODULES if wanted is None else tuple(wanted),
    )
    document = plan(
        _configuration(start),
        _configuration(goal),
        plan_options,
        should_stop=should_stop,
        progress=progress,
    )
    out: dict[str, Any] = document.model_dump(mode="json")
    return out


def warm_up() -> None:
    """In a fresh planning process: load the planner before the first job needs it."""
    import planner
    import planner.reconfigure  # noqa: F401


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


def domain() -> Domain:
    """The project's planner, simulator, preview and topology rules."""
    return Domain(
        check_configuration=check_configuration,
        plan=plan_job,
        replay=replay_report,
        preview=preview_html,
        apply_changes=apply_changes,
        slg_of=slg_of,
        with_slg=with_slg,
        topology_differences=topology_differences,
        example_start=example_start,
        warm_up=warm_up,
    )
