"""Transitions at the level of topology: which are possible, and how far from the goal.

A transition moves M_C (the *mover*, whose input is on a connector of the module M_P)
onto a free connector of another module M_R (the *target*): the mover's free
connector is mated to the target's at a deflection of 0, 90, 180 or 270 deg, then
M_P is released. The mover's subtree moves with it. Not offered: a mover on a dock
(docks are never released), a target inside the mover's subtree, M_R = M_P (two
modules share one connection at most), and a mover whose subtree is held by a loop
to the rest.

The heuristics (:class:`GoalMeasure`) count what the topology lacks of the goal:
connections (a transition makes one) and module signatures (a transition changes
three modules); both are lower bounds of the transitions left. Matching up to
renaming compares what renaming cannot change (connector names, deflections, docks);
exact matching compares the connections themselves.
"""

from __future__ import annotations

from collections import Counter
from collections.abc import Hashable
from dataclasses import dataclass, field
from typing import Literal

from planner.assembly import AssemblyModel
from planner.space import subtree_of
from topology.configuration import Topology
from topology.parts import Connection, Connector, Port

__all__ = [
    "GoalMeasure",
    "Match",
    "Move",
    "TopologyCounts",
    "TransitionSpec",
    "apply_transition",
    "move_of",
    "offered",
    "transition_candidates",
]

Match = Literal["renaming", "exact"]


@dataclass(frozen=True, slots=True, order=True)
class TransitionSpec:
    """One transition: ``mover.mover_connector`` mates ``target.target_connector``.

    ``parent`` is M_P's port the mover leaves, ``mover_input`` the mover's connector
    on it and ``released_quarters`` that connection's deflection (released at the end).
    ``attempt`` says which alignment to look for: 0 the first, k > 0 another one, after
    no motion reached the one before. ``extra_path_modules`` lets that many more modules
    of the path between the two faces move than the run's ``max_path_modules`` (a goal
    move tried again with more of its path moving).
    """

    mover: str
    mover_connector: Connector
    target: str
    target_connector: Connector
    deflection_quarters: int
    parent: Port
    mover_input: Connector
    released_quarters: int
    attempt: int = 0
    extra_path_modules: int = 0

    @property
    def connection(self) -> Connection:
        """The connection the transition makes."""
        return Connection(
            Port(self.mover, self.mover_connector),
            Port(self.target, self.target_connector),
            self.deflection_quarters,
        )

    @property
    def released(self) -> Connection:
        """The connection the transition releases (M_P to the mover)."""
        return Connection(self.parent, Port(self.mover, self.mover_input), self.released_quarters)

    def __str__(self) -> str:
        return (
            f"{self.mover}.{self.mover_connector} -> {self.target}.{self.target_connector} "
            f"({90 * self.deflection_quarters} deg), releasing {self.parent}"
        )


def apply_transition(topology: Topology, spec: TransitionSpec) -> Topology:
    """The topology after ``spec``: the new connection made, the old one removed."""
    made = topology.connect(
        Port(spec.mover, spec.mover_connector),
        Port(spec.target, spec.target_connector),
        deflection_quarters=spec.deflection_quarters,
    )
    return made.disconnect(spec.parent)


def _held_by_loop(model: AssemblyModel, inside: set[int]) -> bool:
    for loop in model.off_tree:
        ends = {loop.module_a, loop.module_b}
        if len(ends & inside) == 1 or (loop.module_b < 0 and loop.module_a in inside):
            return True
    return False


def _mover_parts(model: AssemblyModel, i: int) -> tuple[set[int], Port, Connector, int] | None:
    """For module ``i`` as a mover: its subtree, M_P's port, its input connector and
    that connection's deflection; None when it cannot move (on a dock, held by a loop)."""
    topo = model.topology
    if model.parent[i] < 0:
        return None
    subtree = set(subtree_of(model, i))
    if _held_by_loop(model, subtree):
        return None
    parent_port = topo.tree.parent_port[i]
    assert parent_port is not None
    mover_input = topo.tree.input_connector[i]
    assert mover_input is not None
    released = topo.connections[topo.tree.parent_connection[i]].deflection_quarters
    return subtree, parent_port, mover_input, released


def transition_candidates(model: AssemblyModel) -> list[TransitionSpec]:
    """Every transition the topology allows, in a deterministic order."""
    topo = model.topology
    ids = topo.module_ids
    out: list[TransitionSpec] = []
    for i in range(model.n_modules):
        parts = _mover_parts(model, i)
        if parts is None:
            continue
        subtree, parent_port, mover_input, released = parts
        for c in _free(topo, ids[i]):
            for j in range(model.n_modules):
                if j in subtree or j == model.parent[i]:
                    continue
                for r in _free(topo, ids[j]):
                    for k in range(4):
                        out.append(
                            TransitionSpec(
                                ids[i],
                                c,
                                ids[j],
                                r,
                                k,
                                parent_port,
                                mover_input,
                                released,
                            )
                        )
    return out


#: A transition as the topology sees it, wherever its mover hangs: (mover, its connector,
#: target, the target's connector, deflection quarters).
Move = tuple[str, Connector, str, Connector, int]


def move_of(spec: TransitionSpec) -> Move:
    """The move a transition makes, without where its mover came from."""
    return (
        spec.mover,
        spec.mover_connector,
        spec.target,
        spec.target_connector,
        spec.deflection_quarters,
    )


def offered(model: AssemblyModel, move: Move) -> TransitionSpec | None:
    """The transition making ``move`` from the model's topology, when it allows one
    (as :func:`transition_candidates` would offer it)."""
    mover, mover_connector, target, target_connector, quarters = move
    topo = model.topology
    if mover not in topo.module_ids or target not in topo.module_ids:
        return None
    i, j = topo.index_of(mover), topo.index_of(target)
    parts = _mover_parts(model, i)
    if parts is None:
        return None
    subtree, parent_port, mover_input, released = parts
    if j in subtree or j == model.parent[i]:
        return None
    if mover_connector not in _free(topo, mover) or target_connector not in _free(topo, target):
        return None
    return TransitionSpec(
        mover,
        mover_connector,
        target,
        target_connector,
        quarters,
        parent_port,
        mover_input,
        released,
    )


def _free(topology: Topology, module_id: str) -> list[Connector]:
    return [p.connector for p in topology.free_connectors(module_id) if p.connector is not None]


def _signature(conn: Connection) -> Hashable:
    a, b = sorted((str(conn.a.connector), str(conn.b.connector)))
    return (a, b, conn.deflection_quarters)


def _exact(conn: Connection) -> Hashable:
    n = conn.normalized()
    return (n.a, n.b, n.deflection_quarters)


def _attachments(topology: Topology) -> Counter[Hashable]:
    """Tree edges between modules as (parent's connector, child's input, deflection)."""
    tree = topology.tree
    out: Counter[Hashable] = Counter()
    for i, port in enumerate(tree.parent_port):
        if port is not None and not port.is_dock:
            quarters = topology.connections[tree.parent_connection[i]].deflection_quarters
            out[(port.connector, tree.input_connector[i], quarters)] += 1
    return out


def _module_connections(topology: Topology) -> list[Connection]:
    return [c for c in topology.connections if not c.a.is_dock and not c.b.is_dock and c.locked]


@dataclass(eq=False)
class TopologyCounts:
    """What the heuristics count in one topology (see :class:`GoalMeasure`)."""

    connections: Counter[Hashable]
    signatures: dict[str, tuple[Hashable, ...]]
    signature_counts: Counter[Hashable]
    #: (connections, signatures) the goal has and these lack, once computed
    missing: tuple[int, int] | None = None
    #: per mover: its signature's other ends, its parent, the parent's new signature
    release: dict[str, tuple[list[Hashable], str, tuple[Hashable, ...]]] = field(
        default_factory=dict
    )


class GoalMeasure:
    """The heuristics towards one goal topology, and the goal test.

    Two lower bounds of the transitions left, both admissible: the goal connections the
    topology lacks (a transition makes one; without loops, and up to renaming, counted
    as attachments: the parent's connector, the child's input and the deflection, of
    which a transition changes one, the mover's), and a third of the goal *module
    signatures* it lacks, rounded up (a transition changes the signatures of three
    modules: the mover, M_P and M_R). A module's signature lists its locked
    connections: its connector, the other end (a dock's id, or a module: by id only
    for exact matching), the other connector and the deflection. The heuristic is the
    larger bound; the count of missing signatures also breaks ties.

    Args:
        goal: the goal topology.
        match: "renaming" (modules are interchangeable) or "exact" (by id).
    """

    def __init__(self, goal: Topology, match: Match) -> None:
        self.goal = goal
        self.match = match
        self._code = _signature if match == "renaming" else _exact
        # Without loops every connection between modules is a tree edge (and stays one:
        # a transition keeps the number of connections), so renaming can count them
        # oriented, parent's connector first: a transition changes one such attachment.
        self._oriented = match == "renaming" and not goal.tree.off_tree
        goal_counts = self.counts(goal)
        self._goal_counts = goal_counts.connections
        self._goal_signatures = goal_counts.signature_counts
        self._goal_key = goal.canonical_key if match == "renaming" else None

    def _end(self, own: str, other: Port, quarters: int) -> Hashable:
        """One entry of a module signature: a connection seen from connector ``own``."""
        if other.is_dock:
            partner = f"dock:{other.node}"
        else:
            partner = other.node if self.match == "exact" else ""
        return (own, partner, other.connector or "", quarters)

    def counts(self, topology: Topology) -> TopologyCounts:
        """The counts of ``topology`` (connections and module signatures)."""
        ends: dict[str, list[Hashable]] = {m: [] for m in topology.module_ids}
        for c in topology.connections:
            if not c.locked:
                continue
            for end, other in ((c.a, c.b), (c.b, c.a)):
                if not end.is_dock:
                    ends[end.node].append(
                        self._end(str(end.connector), other, c.deflection_quarters)
                    )
        signatures = {m: tuple(sorted(v)) for m, v in ends.items()}  # type: ignore[type-var]
        if self._oriented and not topology.tree.off_tree:
            connections = _attachments(topology)
        else:
            connections = Counter(self._code(c) for c in _module_connections(topology))
        return TopologyCounts(
            connections,
            signatures,
            Counter(signatures.values()),
        )

    def heuristic(self, topology: Topology) -> int:
        """The larger lower bound of the transitions left (see the class docstring)."""
        c = self.counts(topology)
        missing = _missing(self._goal_signatures, c.signature_counts)
        return max(_missing(self._goal_counts, c.connections), -(-missing // 3))

    def child_measures(self, counts: TopologyCounts, spec: TransitionSpec) -> tuple[int, int]:
        """(heuristic, missing module signatures) after ``spec``, from the parent's counts.

        Incremental: only the entries the transition changes are looked at (two
        attachments and three signatures), against the parent's missing counts.
        """
        base_conn, base_sig = self._base_missing(counts)
        if self._oriented:
            released: Hashable = (spec.parent.connector, spec.mover_input, spec.released_quarters)
            made: Hashable = (spec.target_connector, spec.mover_connector, spec.deflection_quarters)
        else:
            released, made = self._code(spec.released), self._code(spec.connection)
        h_conn = base_conn + _delta(self._goal_counts, counts.connections, {released: -1, made: +1})
        sig = counts.signatures
        # the release side depends on the mover alone: once per node and mover
        release = counts.release.get(spec.mover)
        if release is None:
            parent = str(spec.parent.node)
            mover_in = Port(spec.mover, spec.mover_input)
            kept = _swap(
                sig[spec.mover], self._end(spec.mover_input, spec.parent, spec.released_quarters)
            )
            parent_end = self._end(str(spec.parent.connector), mover_in, spec.released_quarters)
            parent_sig = tuple(sorted(_swap(sig[parent], parent_end)))  # type: ignore[type-var]
            release = (kept, parent, parent_sig)
            counts.release[spec.mover] = release
        kept, parent, parent_sig = release
        q_new = spec.deflection_quarters
        target_new = Port(spec.target, spec.target_connector)
        mover_new = Port(spec.mover, spec.mover_connector)
        mover_sig = tuple(sorted([*kept, self._end(spec.mover_connector, target_new, q_new)]))  # type: ignore[type-var]
        target_sig = tuple(
            sorted([*sig[spec.target], self._end(spec.target_connector, mover_new, q_new)])  # type: ignore[type-var]
        )
        change: dict[Hashable, int] = {}
        for module, new in (
            (spec.mover, mover_sig),
            (parent, parent_sig),
            (spec.target, target_sig),
        ):
            old = sig[module]
            change[old] = change.get(old, 0) - 1
            change[new] = change.get(new, 0) + 1
        missing = base_sig + _delta(self._goal_signatures, counts.signature_counts, change)
        return max(h_conn, -(-missing // 3)), missing

    def _base_missing(self, counts: TopologyCounts) -> tuple[int, int]:
        """The goal connections and signatures ``counts`` lacks (kept with the counts)."""
        if counts.missing is None:
            counts.missing = (
                _missing(self._goal_counts, counts.connections),
                _missing(self._goal_signatures, counts.signature_counts),
            )
        return counts.missing

    def key(self, topology: Topology) -> Hashable:
        """Equal for topologies the search must treat as one node."""
        if self.match == "renaming":
            return topology.canonical_key
        return topology

    def is_goal(self, topology: Topology) -> bool:
        if self.match == "renaming":
            return topology.canonical_key == self._goal_key
        return topology == self.goal


def _swap(
    ends: tuple[Hashable, ...], remove: Hashable | None, add: Hashable | None = None
) -> list[Hashable]:
    out = list(ends)
    if remove is not None:
        out.remove(remove)
    if add is not None:
        out.append(add)
    return out


def _missing(goal: Counter[Hashable], have: Counter[Hashable]) -> int:
    return sum(max(0, n - have.get(k, 0)) for k, n in goal.items())


def _delta(goal: Counter[Hashable], have: Counter[Hashable], change: dict[Hashable, int]) -> int:
    """How :func:`_missing` changes when ``have`` changes by ``change`` (a few keys)."""
    out = 0
    for k, d in change.items():
        if d == 0:
            continue
        g, h = goal.get(k, 0), have.get(k, 0)
        out += max(0, g - h - d) - max(0, g - h)
    return out
