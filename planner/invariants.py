"""What no sequence of moves can change: checked before the search, each one named.

A rotation changes no connection. A transition locks one connection and releases
another on the same mover (M_C leaves M_P for M_R), so it keeps the number of locked
connections, and it never releases a dock (a mover is never on a dock, and the
subtree it carries holds no module on a dock: such a module would tie it by a loop,
and then it is not offered). Hence:

* **modules on docks**: which connector of which kind of module sits on each dock,
  at which deflection (by module id too with ``match="exact"``), never changes;
* **connections**: the number of locked connections between modules never changes;
* **docked groups**: the docks that locked connections join into one group stay
  joined, and no two groups ever merge (the moving subtree leaves one group whole);
* **reach between groups**: a module crosses from group X to group Y only while
  M_C hangs on M_P in X and mates M_R in Y, 2 L from both. A module of a group of s
  modules is at most 2 L (s - 1) from the centre of one of the group's modules on a
  dock (the path to it has at most s - 1 connections of 2 L), so the two groups'
  dock modules are then at most ``2 L (s_X + s_Y - 1)`` apart, and s_X + s_Y is at
  most the modules not held on other groups' docks. Groups farther apart never
  exchange a module: the modules of every set of groups that can exchange
  (transitively) are counted, and must be as many in the goal (the same ids with
  ``match="exact"``);
* **frozen groups**: a set of groups that together hold at most two modules has no
  transition at all (M_C, M_P and M_R are three modules), so its connections stay.

:func:`impossibility` returns the first broken invariant as a sentence, or None.
"""

from __future__ import annotations

from collections import Counter
from collections.abc import Hashable
from dataclasses import dataclass

import numpy as np

from kinematics.constants import TABLE_I
from topology.configuration import Topology
from topology.parts import Connection

__all__ = ["DockedGroup", "docked_groups", "impossibility"]


@dataclass(frozen=True)
class DockedGroup:
    """The modules that locked connections join to one set of docks.

    Attributes:
        docks: the dock ids, sorted.
        modules: the module ids, sorted.
        roots: the modules on a dock (they never move).
    """

    docks: tuple[str, ...]
    modules: tuple[str, ...]
    roots: tuple[str, ...]

    @property
    def name(self) -> str:
        return "+".join(self.docks)


def docked_groups(topology: Topology) -> list[DockedGroup]:
    """The groups of ``topology`` (locked connections only), sorted by their docks."""
    parent: dict[str, str] = {}

    def find(x: str) -> str:
        while parent.setdefault(x, x) != x:
            parent[x] = parent[parent[x]]
            x = parent[x]
        return x

    def node(port_node: str, is_dock: bool) -> str:
        return ("dock:" if is_dock else "module:") + port_node

    roots: set[str] = set()
    for c in topology.connections:
        if not c.locked:
            continue
        a, b = node(c.a.node, c.a.is_dock), node(c.b.node, c.b.is_dock)
        parent[find(a)] = find(b)
        for end, other in ((c.a, c.b), (c.b, c.a)):
            if other.is_dock and not end.is_dock:
                roots.add(end.node)
    members: dict[str, tuple[list[str], list[str]]] = {}
    for d in topology.dock_ids:
        members.setdefault(find(node(d, True)), ([], []))[0].append(d)
    for m in topology.module_ids:
        members.setdefault(find(node(m, False)), ([], []))[1].append(m)
    groups = [
        DockedGroup(tuple(sorted(docks)), tuple(sorted(mods)), tuple(sorted(roots & set(mods))))
        for docks, mods in members.values()
        if docks
    ]
    return sorted(groups, key=lambda g: g.docks)


def _root_centres(topology: Topology, group: DockedGroup) -> np.ndarray:
    """Centres of the group's modules on a dock: L along the dock's normal."""
    out = []
    for c in topology.connections:
        if c.locked and (c.a.is_dock != c.b.is_dock):
            dock = c.a if c.a.is_dock else c.b
            if dock.node in group.docks:
                d = topology.dock(dock.node)
                out.append(np.asarray(d.position_mm) + TABLE_I.L_mm * np.asarray(d.z_axis))
    return np.array(out).reshape(-1, 3)


def _exchange_classes(topology: Topology, groups: list[DockedGroup]) -> list[list[int]]:
    """Indices of groups that may ever exchange modules, transitively (see the module doc)."""
    n = len(topology.module_ids)
    held = [len(g.roots) for g in groups]
    centres = [_root_centres(topology, g) for g in groups]
    link = list(range(len(groups)))

    def find(i: int) -> int:
        while link[i] != i:
            i = link[i]
        return i

    for i in range(len(groups)):
        for j in range(i + 1, len(groups)):
            most = n - (sum(held) - held[i] - held[j])
            d = np.linalg.norm(centres[i][:, None, :] - centres[j][None, :, :], axis=-1)
            if d.size and float(d.min()) <= 2 * TABLE_I.L_mm * (most - 1):
                link[find(i)] = find(j)
    classes: dict[int, list[int]] = {}
    for i in range(len(groups)):
        classes.setdefault(find(i), []).append(i)
    return list(classes.values())


def _dock_signature(topology: Topology, exact: bool) -> Counter[Hashable]:
    out: Counter[Hashable] = Counter()
    for c in topology.connections:
        if c.locked and (c.a.is_dock or c.b.is_dock):
            dock, end = (c.a, c.b) if c.a.is_dock else (c.b, c.a)
            out[(dock.node, end.node if exact else "", end.connector, c.deflection_quarters)] += 1
    return out


def _module_connections(topology: Topology, modules: set[str], exact: bool) -> Counter[Hashable]:
    def code(c: Connection) -> Hashable:
        if exact:
            n = c.normalized()
            return (n.a, n.b, c.deflection_quarters)
        return (*sorted((str(c.a.connector), str(c.b.connector))), c.deflection_quarters)

    return Counter(
        code(c)
        for c in topology.connections
        if c.locked and not c.a.is_dock and not c.b.is_dock and c.a.node in modules
    )


def _locked_between_modules(topology: Topology) -> int:
    return sum(c.locked and not c.a.is_dock and not c.b.is_dock for c in topology.connections)


def impossibility(start: Topology, goal: Topology, *, exact: bool) -> str | None:
    """The first invariant on which ``start`` and ``goal`` differ, as a sentence; or None.

    Both topologies must have the same modules (up to renaming) and docks.
    """
    if _dock_signature(start, exact) != _dock_signature(goal, exact):
        return (
            "invariant 'modules on docks': the modules on docks differ between start and "
            "goal, and no move ever releases a dock"
        )
    n_start, n_goal = _locked_between_modules(start), _locked_between_modules(goal)
    if n_start != n_goal:
        return (
            f"invariant 'connections': a transition keeps the number of connections "
            f"between modules, but the start has {n_start} locked and the goal {n_goal}"
        )
    s_groups, g_groups = docked_groups(start), docked_groups(goal)
    s_docks, g_docks = [g.docks for g in s_groups], [g.docks for g in g_groups]
    if s_docks != g_docks:
        return (
            f"invariant 'docked groups': the docks are joined as {_sets(s_docks)} in the "
            f"start and as {_sets(g_docks)} in the goal; groups never merge or split"
        )
    for members in _exchange_classes(start, s_groups):
        found = _class_problem(start, goal, s_groups, g_groups, members, exact)
        if found is not None:
            return found
    return None


def _class_problem(
    start: Topology,
    goal: Topology,
    s_groups: list[DockedGroup],
    g_groups: list[DockedGroup],
    members: list[int],
    exact: bool,
) -> str | None:
    names = ", ".join(s_groups[i].name for i in members)
    s_mods = [m for i in members for m in s_groups[i].modules]
    g_mods = [m for i in members for m in g_groups[i].modules]
    if len(members) < len(s_groups):
        counts = ", ".join(
            f"{g.name}: {len(g.modules)} -> {len(h.modules)}"
            for g, h in zip(s_groups, g_groups, strict=True)
        )
        reach = (
            f"no module can cross between the group(s) on {names} and the others: their "
            f"dock modules are farther apart than a chain of the modules they can hold "
            f"reaches (2 L = {2 * TABLE_I.L_mm:.2f} mm per connection)"
        )
        if len(s_mods) != len(g_mods):
            return f"invariant 'reach between groups': {reach}; modules (start -> goal) {counts}"
        if exact and sorted(s_mods) != sorted(g_mods):
            return f"invariant 'reach between groups': {reach}; the goal has other module ids there"
    if len(s_mods) <= 2:
        where = set(s_mods)
        if _module_connections(start, where, exact) != _module_connections(
            goal, set(g_mods), exact
        ):
            return (
                f"invariant 'frozen groups': the groups on {names} hold {len(s_mods)} "
                "module(s), too few for any transition (M_C, M_P and M_R are three), and "
                "their connections differ in the goal"
            )
    return None


def _sets(groups: list[tuple[str, ...]]) -> str:
    return ", ".join("{" + ", ".join(g) + "}" for g in groups)
