"""A face still touching a released partner can mate another face: the motion parts them.

A transition leaves the faces it released touching. Before, a later transition could
not use such a face for its new connection until some other motion had parted it, so
moves done in another order than a walk's reached a dead end (the benchmark's
chain8_k3_s1 took 5 transitions for a walk of 3). Now the face is exempt from its
released partner on the way (they start in contact) and not at the contact, and the
simulator frees a released connection at the end of the motion that parted it, before
the step's own connection is made.
"""

from __future__ import annotations

import numpy as np
import pytest

from kinematics.replay import replay
from planner import PlanOptions, plan
from planner.candidates import TransitionSpec, transition_candidates
from planner.context import PlanState, StepDraft
from planner.document import build_document
from planner.transition import realize_transition
from planner.walks import as_configuration, walk_context
from tests.plan_checks import check_plan
from tests.planner_problems import chain
from topology.parts import Port

#: The walk chain8_k3_s1's moves, in another order: m6 first, then m5, whose connector
#: C still touches m6's input when it is asked to mate m7.B, then m8.
MOVES = (("m6", "B", "m3", "A", 1), ("m5", "C", "m7", "B", 0), ("m8", "B", "m6", "A", 1))


def _spec(state: PlanState, move: tuple[str, str, str, str, int]) -> TransitionSpec:
    mover, mc, target, tc, quarters = move
    return next(
        s
        for s in transition_candidates(state.model)
        if (s.mover, s.mover_connector, s.target, s.target_connector, s.deflection_quarters)
        == (mover, mc, target, tc, quarters)
    )


def _walk() -> tuple[list[PlanState], list[StepDraft]]:
    ctx = walk_context(0)
    states, drafts = [PlanState(chain(8))], []
    for move in MOVES:
        done = realize_transition(ctx, states[-1], _spec(states[-1], move))
        assert done is not None, f"{move} was not realised"
        states.append(done[0])
        drafts.append(done[1])
    return states, drafts


def test_a_face_touching_a_released_partner_mates_another_face() -> None:
    states, drafts = _walk()
    before, after = states[1], states[2]
    held = Port("m5", "C")
    assert any(held in c.ports for c in before.touching), "m5.C should still touch m6"
    # the released pair is gone once m5.C has mated m7.B
    assert not any(held in c.ports and not c.locked for c in after.touching)
    made = after.topology.connection_at(held)
    assert made is not None and made.locked and made.other(held) == Port("m7", "B")
    doc = build_document(
        chain(8),
        as_configuration(after),
        drafts[:2],
        stats={},
        seed=0,
        motion=walk_context(0).settings.motion,
    )
    report = replay(doc)
    assert report.ok, [s.violation for s in report.steps if not s.ok] or report.goal
    check_plan(doc, as_configuration(after))  # the independent check of every waypoint


@pytest.mark.slow
def test_the_walk_done_in_another_order_is_planned_as_long_as_the_walk() -> None:
    states, _ = _walk()
    goal = as_configuration(states[-1])
    doc = plan(chain(8), goal, PlanOptions(seed=0, time_limit_s=600.0))
    assert sum(s.kind == "transition" for s in doc.steps) == len(MOVES)
    report = replay(doc)
    assert report.ok, [s.violation for s in report.steps if not s.ok] or report.goal
    assert np.isfinite(doc.stats["time_s"])
