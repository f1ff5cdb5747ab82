"""Another alignment solves its position-and-axis alignment afresh when the first one,
from where the modules stand, was not found (inverse kinematics is a local solve)."""

from __future__ import annotations

from typing import Any

from planner.candidates import transition_candidates
from planner.context import PlanState
from planner.transition import prepare_transition
from planner.walks import walk_context
from tests.planner_problems import paper_start


class _FailedFromWhereTheyStand(dict[Any, Any]):
    """An alignment cache that has every solve from where the modules stand failed."""

    def __contains__(self, key: object) -> bool:
        return (isinstance(key, tuple) and key[-1] == 0) or super().__contains__(key)

    def __getitem__(self, key: Any) -> Any:
        return None if key[-1] == 0 else super().__getitem__(key)


def test_another_attempt_solves_the_alignment_from_a_perturbed_start() -> None:
    state = PlanState(paper_start())
    spec = next(
        s
        for s in transition_candidates(state.model)
        if (s.mover, s.mover_connector, s.target, s.target_connector, s.deflection_quarters)
        == ("M_C", "C", "M_R", "B", 2)
    )
    ctx = walk_context(0)
    assert prepare_transition(ctx, state, spec) is not None  # the paper's transition

    ctx = walk_context(0)
    ctx.axis_cache = _FailedFromWhereTheyStand()
    assert prepare_transition(ctx, state, spec) is None  # the first alignment: none
    found = [prepare_transition(ctx, state, spec, attempt=a) for a in (1, 2, 3)]
    assert any(p is not None for p in found)  # another one: solved from elsewhere
    assert all(key[-1] != 0 for key in dict.keys(ctx.axis_cache))  # cached by its start
