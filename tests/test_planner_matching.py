"""The matching heuristic is a lower bound of the transitions left, and a sharp one.

Checked against the truth on small problems: a breadth-first search over topologies
alone (every transition the topology offers, no geometry) gives the fewest transitions
from each topology to the goal; the heuristic must never exceed it (admissible) and
may change by at most one per transition (consistent).
"""

from __future__ import annotations

from collections import deque

from planner.assembly import AssemblyModel
from planner.candidates import GoalMeasure, apply_transition, transition_candidates
from planner.matching import MatchedMeasure
from planner.reconfigure import _transitions_needed
from tests.planner_problems import chain
from topology.configuration import Topology
from topology.parts import Connection, Port


def _moved(topology: Topology, child: str, parent: str, connector: str) -> Topology:
    """``topology`` with ``child`` re-hung on ``parent.connector`` (input D, 0 deg)."""
    conns = [c for c in topology.connections if Port(child, "D") not in c.ports]
    conns.append(Connection(Port(parent, connector), Port(child, "D"), 0))
    return Topology(topology.module_ids, topology.docks, tuple(conns))


def _distances(goal: Topology, depth: int) -> dict[Topology, int]:
    """Fewest transitions from every topology within ``depth`` of the goal (moves undo)."""
    seen = {goal: 0}
    queue = deque([goal])
    while queue:
        topo = queue.popleft()
        if seen[topo] == depth:
            continue
        for spec in transition_candidates(AssemblyModel.of(topo)):
            nxt = apply_transition(topo, spec)
            if nxt not in seen:
                seen[nxt] = seen[topo] + 1
                queue.append(nxt)
    return seen


def test_a_module_on_its_goal_parent_at_another_connector_counts_two() -> None:
    start = chain(3).topology
    goal = _moved(start, "m3", "m2", "B")  # m3 on m2.B instead of m2.C
    measure = MatchedMeasure(start, goal, exact=True)
    assert measure.out_of_place(start) == {"m3": 2}
    assert measure.h(start) == 2
    # and truly two transitions are needed, none can do it in one
    one = {apply_transition(start, s) for s in transition_candidates(AssemblyModel.of(start))}
    assert goal not in one
    assert _distances(goal, 2)[start] == 2


def test_a_module_that_must_hang_elsewhere_by_its_input_counts_two() -> None:
    # m4 hangs on m3.C by D; the goal hangs it on m2.B by D again: D is taken until a
    # first move frees it, so one transition cannot do it
    start = chain(4).topology
    goal = _moved(start, "m4", "m2", "B")
    measure = MatchedMeasure(start, goal, exact=True)
    assert measure.out_of_place(start) == {"m4": 2}
    one = {apply_transition(start, s) for s in transition_candidates(AssemblyModel.of(start))}
    assert goal not in one
    assert _distances(goal, 2)[start] == 2


def test_the_plans_lower_bound_counts_the_matching_only_for_exact_ids() -> None:
    # the same problem: by ids two transitions are needed; up to renaming the counts bound
    # (one connection missing) is all that holds for every matching
    start = chain(4).topology
    goal = _moved(start, "m4", "m2", "B")
    for match, least in (("exact", 2), ("renaming", 1)):
        measure = GoalMeasure(goal, match)
        matched = MatchedMeasure(start, goal, exact=match == "exact")
        assert _transitions_needed(measure, matched, start, match) == least
    assert _transitions_needed(GoalMeasure(goal, "exact"), None, start, "exact") == 1
    assert _distances(goal, 2)[start] == 2  # and 2 is the truth


def test_the_bound_is_admissible_and_consistent_on_every_nearby_topology() -> None:
    goal = _moved(chain(3).topology, "m3", "m1", "B")
    distances = _distances(goal, 2)
    assert len(distances) > 100  # the check covers many topologies
    for topo, true in distances.items():
        measure = MatchedMeasure(topo, goal, exact=True)
        h = measure.h(topo)
        assert h <= true, f"h {h} > {true} transitions for {sorted(map(str, topo.connections))}"
        wrong = measure.out_of_place(topo)
        for spec in transition_candidates(AssemblyModel.of(topo)):
            child = apply_transition(topo, spec)
            after = measure.child_h(wrong, spec)
            assert after == measure.h(child)
            assert abs(after - h) <= 1
