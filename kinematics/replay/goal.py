"""Does the state a plan ends in match its goal?

Compared: the modules, the docks, the locked connections (ends, connectors and
deflections) and the joint states (within a tolerance) of the goal modules asked for:
all by default (``("*",)``), some by goal module id, or none (``()``: the topology
alone, as a planner asked only for the topology delivers). Released
connections are left out: they carry no load and do not define the spanning tree,
and whether their faces still touch follows from the rest. By default modules are
interchangeable: the structure must have the goal's canonical key
(:func:`topology.canonical_key`), and some renaming that maps the structure onto the
goal's must also map the joint states.
"""

from __future__ import annotations

from typing import Any

import numpy as np
from networkx.algorithms.isomorphism import GraphMatcher

from kinematics.constants import SLG_NAMES
from kinematics.replay.report import Violation
from topology.canonical import canonical_key, module_mapping, topology_graph
from topology.configuration import Configuration, Topology

__all__ = ["goal_violation"]


def goal_violation(
    final: Configuration,
    goal: Configuration,
    *,
    t_s: float,
    tol_rad: float,
    up_to_renaming: bool = True,
    joint_states: tuple[str, ...] = ("*",),
) -> Violation | None:
    """The reason ``final`` is not ``goal``, or None when it is.

    ``joint_states``: goal module ids whose joint states must match, ``("*",)`` all.
    """
    wanted = set(goal.module_ids) if "*" in joint_states else set(joint_states)
    a, b = final.topology.locked_only(), goal.topology.locked_only()

    def fail(detail: str, **kw: Any) -> Violation:
        return Violation(t_s=t_s, constraint="goal", detail=detail, **kw)

    if len(a.module_ids) != len(b.module_ids):
        return fail(f"{len(a.module_ids)} modules, the goal has {len(b.module_ids)}")
    if set(a.docks) != set(b.docks):
        return fail("the docks differ from the goal's")
    if up_to_renaming:
        if canonical_key(a) != canonical_key(b):
            return fail("the locked connections differ from the goal's " + _diff(a, b))
        mapping = _joint_mapping(final, goal, a, b, tol_rad, wanted)
        if mapping is not None:
            return None
        mapping = module_mapping(a, b) or {}
    else:
        if set(a.module_ids) != set(b.module_ids):
            return fail("the module ids differ from the goal's")
        if a != b:
            return fail("the locked connections differ from the goal's " + _diff(a, b))
        mapping = {m: m for m in a.module_ids}
    mapping = {mine: theirs for mine, theirs in mapping.items() if theirs in wanted}
    return _joint_difference(final, goal, mapping, tol_rad, fail)


def _diff(a: Topology, b: Topology) -> str:
    ca = {str(c.normalized()) for c in a.connections}
    cb = {str(c.normalized()) for c in b.connections}
    parts = []
    if ca - cb:
        parts.append("extra: " + ", ".join(sorted(ca - cb)))
    if cb - ca:
        parts.append("missing: " + ", ".join(sorted(cb - ca)))
    return "(" + "; ".join(parts) + ")" if parts else "(up to renaming)"


def _joint_mapping(
    final: Configuration,
    goal: Configuration,
    a: Topology,
    b: Topology,
    tol_rad: float,
    wanted: set[str],
) -> dict[str, str] | None:
    ga, gb = topology_graph(a), topology_graph(b)
    for graph, cfg in ((ga, final), (gb, goal)):
        for _, data in graph.nodes(data=True):
            if "module" in data and (cfg is final or data["module"] in wanted):
                data["slg"] = cfg.slg_of(data["module"])

    def node_match(x: dict[str, Any], y: dict[str, Any]) -> bool:
        if x["colour"] != y["colour"]:
            return False
        if "slg" not in x or "slg" not in y:
            return True
        return bool(np.max(np.abs(x["slg"] - y["slg"])) <= tol_rad)

    matcher = GraphMatcher(ga, gb, node_match=node_match)
    if not matcher.is_isomorphic():
        return None
    return {
        ga.nodes[u]["module"]: gb.nodes[v]["module"]
        for u, v in matcher.mapping.items()
        if "module" in ga.nodes[u]
    }


def _joint_difference(
    final: Configuration,
    goal: Configuration,
    mapping: dict[str, str],
    tol_rad: float,
    fail: Any,
) -> Violation | None:
    worst: tuple[float, str, int] | None = None
    for mine, theirs in mapping.items():
        diff = np.abs(final.slg_of(mine) - goal.slg_of(theirs))
        k = int(np.argmax(diff))
        if worst is None or diff[k] > worst[0]:
            worst = (float(diff[k]), mine, k)
    if worst is None or worst[0] <= tol_rad:
        return None
    value, module, k = worst
    return fail(
        f"joint state differs from the goal's (goal module {mapping[module]!r})",
        module=module,
        slg=SLG_NAMES[k],
        measured=value,
        limit=tol_rad,
        unit="rad",
    )
