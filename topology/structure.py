"""Structural validation of configuration documents: every problem at once, with its place.

Structure only, no geometry: ids, connectors used once, deflections, that every module
hangs from a dock through locked connections, that dock axes form a frame. Geometric
validity (joint states, loop closure, collisions) is :mod:`kinematics.validation`.
"""

from __future__ import annotations

import math
from collections import deque
from collections.abc import Sequence

from topology.document import ConfigurationDocument, ConnectionSpec, DockEnd, ModuleEnd
from topology.errors import StructureError
from topology.problems import Location, Problem, json_path

__all__ = ["AXIS_PERPENDICULAR_TOL", "check_structure", "structure_problems"]

#: Largest |cos| between a dock's normalised x and z axes that still counts as
#: perpendicular (about 0.06 deg): enough for hand-written decimals.
AXIS_PERPENDICULAR_TOL = 1e-3


def structure_problems(document: ConfigurationDocument) -> list[Problem]:
    """Every structural problem of ``document``, in file order within each kind.

    Kinds (``Problem.code``): ``duplicate_id``, ``unknown_module``, ``unknown_dock``,
    ``connector_reused``, ``dock_reused``, ``dock_to_dock``, ``self_connection``,
    ``double_connection``, ``bad_deflection``, ``bad_dock_axes``, ``no_dock``,
    ``unlinked_module``. An empty list means the structure is valid.
    """
    problems = _id_problems(document)
    problems += _dock_axis_problems(document)
    problems += _connection_problems(document)
    problems += _linkage_problems(document)
    return problems


def check_structure(document: ConfigurationDocument) -> None:
    """Raise :class:`StructureError` listing every problem, if there is any."""
    problems = structure_problems(document)
    if problems:
        n = len(problems)
        raise StructureError(
            f"configuration has {n} structural problem{'s' if n > 1 else ''}",
            problems,
        )


def _id_problems(document: ConfigurationDocument) -> list[Problem]:
    problems: list[Problem] = []
    seen: dict[str, str] = {}
    entries: list[tuple[Location, str, str]] = [
        (("docks", i, "id"), d.id, "dock") for i, d in enumerate(document.docks)
    ]
    entries += [(("modules", i, "id"), m.id, "module") for i, m in enumerate(document.modules)]
    for where, ident, kind in entries:
        if ident in seen:
            problems.append(
                Problem(
                    where, f"duplicate id {ident!r} ({kind}; also {seen[ident]})", "duplicate_id"
                )
            )
        else:
            seen[ident] = json_path(where)
    return problems


def _norm(v: Sequence[float]) -> float:
    return math.sqrt(sum(c * c for c in v))


def _dock_axis_problems(document: ConfigurationDocument) -> list[Problem]:
    problems: list[Problem] = []
    for i, dock in enumerate(document.docks):
        nz, nx = _norm(dock.z_axis), _norm(dock.x_axis)
        where: Location = ("docks", i)
        if nz < 1e-9 or nx < 1e-9:
            axis = "z_axis" if nz < 1e-9 else "x_axis"
            problems.append(
                Problem((*where, axis), f"dock {dock.id!r}: zero vector", "bad_dock_axes")
            )
            continue
        cos = sum(a * b for a, b in zip(dock.z_axis, dock.x_axis, strict=True)) / (nz * nx)
        if abs(cos) > AXIS_PERPENDICULAR_TOL:
            angle = math.degrees(math.acos(max(-1.0, min(1.0, cos))))
            problems.append(
                Problem(
                    (*where, "x_axis"),
                    f"dock {dock.id!r}: x_axis is not perpendicular to z_axis "
                    f"(angle {angle:.3f} deg)",
                    "bad_dock_axes",
                )
            )
    return problems


def _end_problem(
    ids: tuple[set[str], set[str]], end: ModuleEnd | DockEnd, where: Location
) -> Problem | None:
    module_ids, dock_ids = ids
    if isinstance(end, ModuleEnd):
        if end.module not in module_ids:
            return Problem(where, f"unknown module {end.module!r}", "unknown_module")
    elif end.dock not in dock_ids:
        return Problem(where, f"unknown dock {end.dock!r}", "unknown_dock")
    return None


def _end_name(end: ModuleEnd | DockEnd) -> str:
    return f"{end.module}.{end.connector}" if isinstance(end, ModuleEnd) else end.dock


def _connection_problems(document: ConfigurationDocument) -> list[Problem]:
    problems: list[Problem] = []
    used: dict[tuple[str, str], str] = {}
    pairs: dict[frozenset[str], str] = {}
    ids = ({m.id for m in document.modules}, {d.id for d in document.docks})
    for i, conn in enumerate(document.connections):
        where: Location = ("connections", i)
        known = True
        for side, end in (("a", conn.a), ("b", conn.b)):
            problem = _end_problem(ids, end, (*where, side))
            if problem is not None:
                problems.append(problem)
                known = False
                continue
            key = (end.module, end.connector) if isinstance(end, ModuleEnd) else (end.dock, "")
            if key in used:
                what = "connector" if isinstance(end, ModuleEnd) else "dock"
                problems.append(
                    Problem(
                        (*where, side),
                        f"{what} {_end_name(end)} is already used by {used[key]}",
                        "connector_reused" if what == "connector" else "dock_reused",
                    )
                )
            else:
                used[key] = json_path((*where, side))
        problems += _pair_problems(conn, where, known, pairs)
        if not math.isclose(math.remainder(conn.deflection_deg, 90.0), 0.0, abs_tol=1e-9):
            problems.append(
                Problem(
                    (*where, "deflection_deg"),
                    f"deflection {conn.deflection_deg:g} deg of {_end_name(conn.a)} - "
                    f"{_end_name(conn.b)} is not a multiple of 90",
                    "bad_deflection",
                )
            )
    return problems


def _pair_problems(
    conn: ConnectionSpec, where: Location, known: bool, pairs: dict[frozenset[str], str]
) -> list[Problem]:
    a, b = conn.a, conn.b
    if isinstance(a, DockEnd) and isinstance(b, DockEnd):
        return [Problem(where, f"connects dock {a.dock!r} to dock {b.dock!r}", "dock_to_dock")]
    if isinstance(a, ModuleEnd) and isinstance(b, ModuleEnd):
        if a.module == b.module:
            return [Problem(where, f"connects module {a.module!r} to itself", "self_connection")]
        pair = frozenset((a.module, b.module))
        if known and pair in pairs:
            return [
                Problem(
                    where,
                    f"modules {a.module!r} and {b.module!r} are already connected by "
                    f"{pairs[pair]} (two modules can share one connection only)",
                    "double_connection",
                )
            ]
        pairs.setdefault(pair, json_path(where))
    return []


def _linkage_problems(document: ConfigurationDocument) -> list[Problem]:
    if not document.modules:
        return []
    problems: list[Problem] = []
    if not document.docks:
        problems.append(Problem(("docks",), "the configuration has modules but no dock", "no_dock"))
    locked = _reachable_from_docks(document, locked_only=True)
    anyhow = _reachable_from_docks(document, locked_only=False)
    for i, module in enumerate(document.modules):
        if module.id in locked:
            continue
        how = " (only through released connections)" if module.id in anyhow else ""
        problems.append(
            Problem(
                ("modules", i),
                f"module {module.id!r} is not linked to any dock by locked connections{how}",
                "unlinked_module",
            )
        )
    return problems


def _reachable_from_docks(document: ConfigurationDocument, *, locked_only: bool) -> set[str]:
    """Ids of nodes reachable from any dock over (locked) connections."""
    adjacency: dict[str, list[str]] = {}
    for conn in document.connections:
        if locked_only and not conn.locked:
            continue
        a, b = _node_of(conn.a), _node_of(conn.b)
        adjacency.setdefault(a, []).append(b)
        adjacency.setdefault(b, []).append(a)
    seen = {d.id for d in document.docks}
    queue = deque(seen)
    while queue:
        for nxt in adjacency.get(queue.popleft(), []):
            if nxt not in seen:
                seen.add(nxt)
                queue.append(nxt)
    return seen


def _node_of(end: ModuleEnd | DockEnd) -> str:
    return end.module if isinstance(end, ModuleEnd) else end.dock
