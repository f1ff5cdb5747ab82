"""Shortening a plan once found: a module the plan moves more than once, moved less.

Weighted A* returns the first plan it can realise, at most ``weight`` times as long as
the fewest transitions it found feasible. Its usual excess is a detour: a module whose
goal move could not be realised when it was first tried goes elsewhere first and moves
on later (the plans longer than their walk that were traced on the random walks all
moved some module more often than the walk did). Such a move may well be realisable
at another point of the plan, once the moves around it are done in another order.

:func:`shorten` tries, for every module the plan moves r > 1 times, the plans with
fewer of its moves: its first and last move only (r > 2; the first frees a connector
the last may need), the last at each point between the first and where it was (the
modules it hangs on may move more easily with it on its goal place, or without it),
none when it ends where it began, and one move to its final attachment at each point
between its first and its last move; the latest points first. A
candidate is first checked on the topology alone: every move must be offered where
it stands (:func:`planner.candidates.offered`) and the last topology must be a goal.
Then the moves from the first that differs on are realised again from the state
there, in order; the first candidate realised completely becomes the plan, and the
search for a shorter one starts over. It ends when no candidate is left or none is
realised; the caller bounds its time (the budget of the primitives), and the plan
found so far is what it returns when that runs out.

>>> shorter = shorten(start, steps, realize=realize, is_goal=is_goal)  # doctest: +SKIP
>>> len(shorter) <= len(steps)  # doctest: +SKIP
True
"""

from __future__ import annotations

from collections.abc import Callable, Iterator
from dataclasses import dataclass

from planner.assembly import AssemblyModel
from planner.candidates import Move, TransitionSpec, apply_transition, move_of, offered
from planner.context import PlanState, StepDraft
from planner.matching import attachments
from topology.configuration import Topology
from topology.errors import PlanningTimeout

__all__ = ["Step", "shorten", "shorter_sequences"]


@dataclass(frozen=True)
class Step:
    """One transition of a plan: what it did, the state it led to and its motion."""

    spec: TransitionSpec
    after: PlanState
    draft: StepDraft


#: Realises one transition from a state: the new state and its motion, or None.
Realize = Callable[[PlanState, TransitionSpec], tuple[PlanState, StepDraft] | None]


def _feasible(topology: Topology, moves: list[Move], is_goal: Callable[[Topology], bool]) -> bool:
    """Whether every move is offered in turn from ``topology`` and the end is a goal."""
    for move in moves:
        spec = offered(AssemblyModel.of(topology), move)
        if spec is None:
            return False
        topology = apply_transition(topology, spec)
    return is_goal(topology)


def _options(moves: list[Move], module: str, home: bool) -> Iterator[list[Move]]:
    """The sequences with fewer moves of ``module`` (module docstring)."""
    where = [i for i, m in enumerate(moves) if m[0] == module]
    first, last = where[0], where[-1]
    between = sum(1 for i in range(first, last) if moves[i][0] != module)
    if len(where) > 2:  # its first move (a connector freed) and its last, nothing between
        kept = [m for i, m in enumerate(moves) if i not in where[1:]]
        for p in range(first + 1 + between, first, -1):  # the last where it was, then earlier
            yield [*kept[:p], moves[last], *kept[p:]]
    rest = [m for i, m in enumerate(moves) if m[0] != module]
    if home:
        yield rest  # it ends where it began: no move at all
    for p in range(first + between, first - 1, -1):  # the latest insertion point first
        yield [*rest[:p], moves[last], *rest[p:]]


def shorter_sequences(
    topologies: list[Topology], moves: list[Move], is_goal: Callable[[Topology], bool]
) -> Iterator[tuple[int, list[Move]]]:
    """Shorter move sequences that reach a goal on the topology alone (module docstring).

    ``topologies[i]`` is the topology before ``moves[i]`` (one more: the last is after
    the last move). Yields ``(k, sequence)``: the sequence agrees with ``moves`` before
    index ``k`` and is realised again from there; the most saved first.
    """
    found: list[tuple[int, int, int, list[Move]]] = []
    for module in sorted({m[0] for m in moves}):
        where = [i for i, m in enumerate(moves) if m[0] == module]
        if len(where) < 2:
            continue
        home = attachments(topologies[where[0]])[module] == attachments(topologies[-1])[module]
        for sequence in _options(moves, module, home):
            k = _diverge(sequence, moves)
            if _feasible(topologies[k], sequence[k:], is_goal):
                found.append((len(moves) - len(sequence), len(found), k, sequence))
    found.sort(key=lambda f: (-f[0], f[1]))
    for _, _, k, sequence in found:
        yield k, sequence


def _diverge(a: list[Move], b: list[Move]) -> int:
    """The first index where the two sequences differ (or the shorter one ends)."""
    return next(
        (i for i, (x, y) in enumerate(zip(a, b, strict=False)) if x != y), min(len(a), len(b))
    )


def shorten(
    start: PlanState,
    steps: list[Step],
    *,
    realize: Realize,
    is_goal: Callable[[Topology], bool],
) -> list[Step]:
    """The shortest plan found by replacing detours (module docstring); ``steps`` when
    none is realised. Stops at the budget's end (``realize`` raising PlanningTimeout)
    with the plan found so far.
    """
    best = list(steps)
    try:
        while True:
            shorter = _shorter_once(start, best, realize, is_goal)
            if shorter is None:
                return best
            best = shorter
    except PlanningTimeout:
        return best


def _shorter_once(
    start: PlanState, steps: list[Step], realize: Realize, is_goal: Callable[[Topology], bool]
) -> list[Step] | None:
    states = [start, *(s.after for s in steps)]
    topologies = [s.topology for s in states]
    moves = [move_of(s.spec) for s in steps]
    for k, sequence in shorter_sequences(topologies, moves, is_goal):
        state = states[k]
        new = list(steps[:k])
        for move in sequence[k:]:
            spec = offered(state.model, move)
            done = None if spec is None else realize(state, spec)
            if spec is None or done is None:
                break
            state = done[0]
            new.append(Step(spec, done[0], done[1]))
        else:
            if is_goal(state.topology):
                return new
    return None
