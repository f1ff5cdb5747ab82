"""A matching of the start's modules to the goal's, and the heuristic it gives.

A transition changes the *attachment* of exactly one module, the mover's: which
module (or dock) it hangs on, at which of that module's connectors, by which of its
own, at which deflection. Its subtree keeps theirs, M_P and M_R keep theirs. So once
every start module is matched to a goal module, the modules whose attachment differs
from their match's are a lower bound of the transitions left to reach the goal *as
matched* (admissible, and consistent: a transition changes the count by at most one),
and each of them has one move that puts it in place: its *goal move*.

A sharper bound counts two for a module out of place that hangs on its goal parent
already (at another connector or deflection): a transition never mates a module to
the parent it releases (M_R differs from M_P), so that module must move away and come
back. Two as well for one whose goal input is its input now: a transition mates the
mover by a free connector, never by the input it hangs by, so the first move leaves
that connector free and a second one mates it (a chain's module that must hang by the
same connector elsewhere). Still admissible and consistent: one transition changes
one module's count, by at most one (2 to 1, 1 to 0, or up).

The matching: the identity when the start and the goal name the same modules (the
goal was written from the start, or ``match="exact"``); otherwise the modules at the
same place (the same path of attachments from a dock) are matched top-down, and the
rest in the order of their attachment's kind, then of their ids. Up to renaming, the
goal reached may be matched otherwise: the search tests the goal up to renaming, so it
only stops sooner.
"""

from __future__ import annotations

from collections.abc import Hashable

from planner.candidates import TransitionSpec
from topology.configuration import Topology

__all__ = ["Attachment", "MatchedMeasure", "attachments", "match_modules"]

#: (parent module id or dock id, the parent's connector or None, own input, quarters)
Attachment = tuple[str, str | None, str | None, int]


def attachments(topology: Topology) -> dict[str, Attachment]:
    """Every module's attachment along the spanning tree (locked connections)."""
    tree = topology.tree
    out: dict[str, Attachment] = {}
    for i, m in enumerate(topology.module_ids):
        port = tree.parent_port[i]
        if port is None:
            continue
        quarters = topology.connections[tree.parent_connection[i]].deflection_quarters
        out[m] = (port.node, port.connector, tree.input_connector[i], quarters)
    return out


def _places(topology: Topology) -> dict[str, tuple[Hashable, ...]]:
    """Each module's place: the attachments' kinds along its path from a dock."""
    att = attachments(topology)
    tree = topology.tree
    out: dict[str, tuple[Hashable, ...]] = {}
    for i in tree.order:
        m = topology.module_ids[i]
        parent, pc, ic, q = att[m]
        up = () if tree.parent_module[i] < 0 else out[parent]
        root = parent if tree.parent_module[i] < 0 else ""
        out[m] = (*up, (root, pc, ic, q))
    return out


def match_modules(start: Topology, goal: Topology) -> dict[str, str]:
    """Start module id -> goal module id (see the module docstring)."""
    if set(start.module_ids) == set(goal.module_ids):
        return {m: m for m in start.module_ids}
    s_places, g_places = _places(start), _places(goal)
    by_place: dict[tuple[Hashable, ...], list[str]] = {}
    for g in sorted(goal.module_ids):
        by_place.setdefault(g_places.get(g, ()), []).append(g)
    out: dict[str, str] = {}
    for m in sorted(start.module_ids, key=lambda x: (len(s_places.get(x, ())), x)):
        same = by_place.get(s_places.get(m, ()), [])
        if same:
            out[m] = same.pop(0)
    left = sorted(g for g in goal.module_ids if g not in set(out.values()))
    kind = {g: repr(g_places.get(g, ())[-1:]) for g in left}
    left.sort(key=lambda g: (kind[g], g))
    rest = sorted(
        (m for m in start.module_ids if m not in out),
        key=lambda m: (repr(s_places.get(m, ())[-1:]), m),
    )
    out.update(zip(rest, left, strict=True))
    return out


class MatchedMeasure:
    """Modules out of place under a matching (see the module docstring).

    Args:
        start: the start topology (its module ids are the search's).
        goal: the goal topology.
        exact: the goal's module ids count (the matching is the identity).
    """

    def __init__(self, start: Topology, goal: Topology, *, exact: bool = False) -> None:
        pi = {m: m for m in start.module_ids} if exact else match_modules(start, goal)
        back = {g: m for m, g in pi.items()}
        self.matching = pi
        self.want: dict[str, Attachment] = {}
        goal_att = attachments(goal)
        for m, g in pi.items():
            parent, pc, ic, q = goal_att[g]
            self.want[m] = (back.get(parent, parent), pc, ic, q)

    def _moves_left(self, module: str, attachment: Attachment | None) -> int:
        """0 in place, 2 on its goal parent or by its goal input but otherwise wrong,
        else 1 (module docstring)."""
        want = self.want[module]
        if attachment == want:
            return 0
        if attachment is not None and (attachment[0] == want[0] or attachment[2] == want[2]):
            return 2
        return 1

    def out_of_place(self, topology: Topology) -> dict[str, int]:
        """The modules whose attachment is not their match's, each with its moves left."""
        have = attachments(topology)
        out = {m: self._moves_left(m, have.get(m)) for m in self.want}
        return {m: n for m, n in out.items() if n}

    def h(self, topology: Topology) -> int:
        """The lower bound of the transitions left (the module docstring)."""
        return sum(self.out_of_place(topology).values())

    def child_h(self, wrong: dict[str, int], spec: TransitionSpec) -> int:
        """The bound after ``spec`` from the parent's modules out of place."""
        placed = (
            spec.target,
            spec.target_connector,
            spec.mover_connector,
            spec.deflection_quarters,
        )
        total = sum(wrong.values())
        return total - wrong.get(spec.mover, 0) + self._moves_left(spec.mover, placed)

    def is_goal_move(self, spec: TransitionSpec) -> bool:
        """Whether ``spec`` puts its mover where the matching wants it."""
        placed = (
            spec.target,
            spec.target_connector,
            spec.mover_connector,
            spec.deflection_quarters,
        )
        return self.want[spec.mover] == placed
