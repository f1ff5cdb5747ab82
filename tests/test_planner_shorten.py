"""Shortening a found plan: detours of one module replaced, the rest realised again.

The realisation here is the topology alone (every offered transition succeeds, or a
chosen one fails), so that what is tested is which shorter plans are tried, in which
order, and that a plan is never lost: the geometry is the planner's own, tested with
the planner.
"""

from __future__ import annotations

from collections.abc import Callable

import numpy as np
import pytest

from planner.candidates import Move, TransitionSpec, apply_transition, move_of, offered
from planner.context import PlanState, StepDraft
from planner.shorten import Step, shorten, shorter_sequences
from tests.planner_problems import chain
from topology.configuration import Topology
from topology.errors import PlanningTimeout

_DRAFT = StepDraft("transition", (), (), np.zeros(1), np.zeros((1, 0, 6)))


def _realize(state: PlanState, spec: TransitionSpec) -> tuple[PlanState, StepDraft]:
    topology = apply_transition(state.topology, spec)
    return PlanState(state.configuration.with_topology(topology)), _DRAFT


def _plan(start: PlanState, moves: list[Move]) -> list[Step]:
    steps, state = [], start
    for move in moves:
        spec = offered(state.model, move)
        assert spec is not None, f"{move} is not offered"
        state, draft = _realize(state, spec)
        steps.append(Step(spec, state, draft))
    return steps


def _goal(topology: Topology) -> Callable[[Topology], bool]:
    return lambda t: t == topology


# chain m1-m2-m3-m4 (each on C of the one before, by D). m4 to m2.B by D needs two
# moves (D is taken); the detour plan takes three: away by A, on by B, back by D.
DETOUR: list[Move] = [
    ("m4", "A", "m1", "B", 0),
    ("m4", "B", "m3", "A", 0),
    ("m4", "D", "m2", "B", 0),
]


def test_a_module_moved_three_times_keeps_its_first_and_last_move() -> None:
    start = PlanState(chain(4))
    steps = _plan(start, DETOUR)
    shorter = shorten(start, steps, realize=_realize, is_goal=_goal(steps[-1].after.topology))
    assert [move_of(s.spec) for s in shorter] == [DETOUR[0], DETOUR[2]]
    assert shorter[-1].after.topology == steps[-1].after.topology
    assert shorter[0] is steps[0]  # the unchanged prefix is kept as it was realised


def test_a_module_that_ends_where_it_began_does_not_move() -> None:
    # m4 goes away and comes back while m3 gets to its goal: only m3's move is needed
    start = PlanState(chain(4))
    moves: list[Move] = [
        ("m4", "A", "m1", "B", 0),
        ("m3", "A", "m1", "A", 0),
        ("m4", "D", "m3", "C", 0),
    ]
    steps = _plan(start, moves)
    goal = steps[-1].after.topology
    states = [start, *(s.after for s in steps)]
    found = list(shorter_sequences([s.topology for s in states], moves, _goal(goal)))
    assert found[0] == (0, [("m3", "A", "m1", "A", 0)])
    shorter = shorten(start, steps, realize=_realize, is_goal=_goal(goal))
    assert [move_of(s.spec) for s in shorter] == [("m3", "A", "m1", "A", 0)]


def test_a_last_move_refused_where_it_was_is_tried_earlier() -> None:
    # m3 moves (carrying m4) between m4's second and last move; m4's last move is refused
    # once m3 has moved, so first-and-last-only fails there and works one point earlier
    start = PlanState(chain(4))
    m3_moves: Move = ("m3", "B", "m1", "A", 0)
    moves = [DETOUR[0], DETOUR[1], m3_moves, DETOUR[2]]
    steps = _plan(start, moves)
    goal = _goal(steps[-1].after.topology)
    states = [start, *(s.after for s in steps)]
    found = list(shorter_sequences([s.topology for s in states], moves, goal))
    assert found[:2] == [
        (1, [DETOUR[0], m3_moves, DETOUR[2]]),  # the last where it was first
        (1, [DETOUR[0], DETOUR[2], m3_moves]),
    ]

    def after_m3_refused(
        state: PlanState, spec: TransitionSpec
    ) -> tuple[PlanState, StepDraft] | None:
        m3_on_m1 = any(
            {p.node for p in c.ports} == {"m1", "m3"} for c in state.topology.connections
        )
        if move_of(spec) == DETOUR[2] and m3_on_m1:
            return None
        return _realize(state, spec)

    shorter = shorten(start, steps, realize=after_m3_refused, is_goal=goal)
    assert [move_of(s.spec) for s in shorter] == [DETOUR[0], DETOUR[2], m3_moves]


def test_a_plan_whose_shortcuts_all_fail_is_returned_as_found() -> None:
    start = PlanState(chain(4))
    steps = _plan(start, DETOUR)
    tried: list[Move] = []

    def refuse_last(state: PlanState, spec: TransitionSpec) -> tuple[PlanState, StepDraft] | None:
        tried.append(move_of(spec))
        return None

    goal = _goal(steps[-1].after.topology)
    assert shorten(start, steps, realize=refuse_last, is_goal=goal) == steps
    assert tried  # a shortcut was tried


def test_the_time_running_out_keeps_the_plan_found() -> None:
    start = PlanState(chain(4))
    steps = _plan(start, DETOUR)

    def out_of_time(state: PlanState, spec: TransitionSpec) -> tuple[PlanState, StepDraft]:
        raise PlanningTimeout("the time limit ran out")

    goal = _goal(steps[-1].after.topology)
    assert shorten(start, steps, realize=out_of_time, is_goal=goal) == steps


def test_nothing_to_shorten_when_no_module_moves_twice() -> None:
    start = PlanState(chain(4))
    steps = _plan(start, [("m4", "A", "m1", "B", 0)])
    moves = [move_of(s.spec) for s in steps]
    topologies = [start.topology, steps[0].after.topology]
    assert list(shorter_sequences(topologies, moves, _goal(topologies[-1]))) == []


@pytest.mark.parametrize("bad", [0, 1])
def test_a_shortcut_the_topology_refuses_is_not_tried(bad: int) -> None:
    # the goal is the detour's end; asking for another goal leaves no shortcut
    start = PlanState(chain(4))
    steps = _plan(start, DETOUR)
    states = [start, *(s.after for s in steps)]
    other = states[bad + 1].topology  # a topology the shortened plans do not end in
    found = shorter_sequences(
        [s.topology for s in states], [move_of(s.spec) for s in steps], _goal(other)
    )
    assert list(found) == []
