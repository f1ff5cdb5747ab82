"""Another alignment solves its position-and-axis alignment afresh when the first one,
from where the modules stand, was not found (inverse kinematics is a local solve); a
move of a shorter plan gets more such alignments than the search gives a goal move."""

from __future__ import annotations

from typing import Any

from planner.candidates import TransitionSpec, transition_candidates
from planner.context import PlanState
from planner.reconfigure import (
    GOAL_MOVE_ATTEMPTS,
    SHORTEN_ALIGNMENTS,
    _goal_move_retries,
    _shortening_tries,
)
from planner.transition import prepare_transition
from planner.walks import walk_context
from tests.planner_problems import paper_start


def _paper_transition() -> tuple[PlanState, TransitionSpec]:
    """The paper's start and its transition (M_C.C to M_R.B at 180 deg)."""
    state = PlanState(paper_start())
    spec = next(
        s
        for s in transition_candidates(state.model)
        if (s.mover, s.mover_connector, s.target, s.target_connector, s.deflection_quarters)
        == ("M_C", "C", "M_R", "B", 2)
    )
    return state, spec


class _FailedFromWhereTheyStand(dict[Any, Any]):
    """An alignment cache that has every solve from where the modules stand failed."""

    def __contains__(self, key: object) -> bool:
        return (isinstance(key, tuple) and key[-1] == 0) or super().__contains__(key)

    def __getitem__(self, key: Any) -> Any:
        return None if key[-1] == 0 else super().__getitem__(key)


def test_another_attempt_solves_the_alignment_from_a_perturbed_start() -> None:
    state, spec = _paper_transition()
    ctx = walk_context(0)
    assert prepare_transition(ctx, state, spec) is not None  # the paper's transition

    ctx = walk_context(0)
    ctx.axis_cache = _FailedFromWhereTheyStand()
    assert prepare_transition(ctx, state, spec) is None  # the first alignment: none
    found = [prepare_transition(ctx, state, spec, attempt=a) for a in (1, 2, 3)]
    assert any(p is not None for p in found)  # another one: solved from elsewhere
    assert all(key[-1] != 0 for key in dict.keys(ctx.axis_cache))  # cached by its start


class _FailedForTheSearch(dict[Any, Any]):
    """An alignment cache that has every solve the search tries for a goal move failed
    (from where the modules stand, and from the starts of its further attempts)."""

    def __contains__(self, key: object) -> bool:
        searched = isinstance(key, tuple) and key[-1] < GOAL_MOVE_ATTEMPTS
        return searched or super().__contains__(key)

    def __getitem__(self, key: Any) -> Any:
        return None if key[-1] < GOAL_MOVE_ATTEMPTS else super().__getitem__(key)


def test_a_move_of_a_shorter_plan_gets_more_alignments_than_the_search_gives() -> None:
    state, spec = _paper_transition()
    ctx = walk_context(0)
    ctx.axis_cache = _FailedForTheSearch()
    searched = [spec, *_goal_move_retries(state, spec, 4)]
    assert all(prepare_transition(ctx, state, s, attempt=s.attempt) is None for s in searched)
    tries = _shortening_tries(state, spec, 4)
    assert tries[: len(searched)] == searched  # the search's tries first, then more
    assert max(t.attempt for t in tries) == SHORTEN_ALIGNMENTS - 1
    assert any(prepare_transition(ctx, state, s, attempt=s.attempt) is not None for s in tries)
