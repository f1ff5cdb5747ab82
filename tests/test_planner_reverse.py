"""A plan turned round (planner.reverse): from where it ends back to where it began."""

from __future__ import annotations

import numpy as np
import pytest

from kinematics.replay import replay
from planner import PlanOptions, plan, reconfigure
from planner.budget import Budget
from planner.candidates import apply_transition
from planner.context import PlanContext, PlanSettings, PlanState
from planner.document import build_document
from planner.reconfigure import _end_joint_states
from planner.reverse import _connection, final_topology, reversed_drafts
from tests.planner_problems import paper_goal, paper_start
from topology.errors import InputError
from topology.parts import Connection, Port
from topology.plan import GoalMatch


def test_the_paper_transition_turned_round_replays_back_to_its_start() -> None:
    start = paper_start()
    forward = plan(start, paper_goal(), PlanOptions(seed=0, reverse=False))
    (step,) = forward.steps
    assert step.kind == "transition" and step.modules  # it has an approach motion
    assert step.connect is not None and step.release is not None
    made, released = _connection(step.connect, {}), _connection(step.release, {})
    # where the plan ends: the new connection locked, the old one released, faces touching
    ends = final_topology(start.topology, forward).connect(
        released.a, released.b, deflection_quarters=released.deflection_quarters, locked=False
    )
    end = start.with_topology(ends).with_joint_states(_end_joint_states(start, forward))

    drafts = reversed_drafts(forward, {m: m for m in start.module_ids})

    # the released faces locked again where they stand, then the motion retraced
    assert [d.kind for d in drafts] == ["transition", "rotation"]
    undo, retrace = drafts
    assert undo.module_ids == () and len(undo.times_s) == 1
    assert undo.connect == released and undo.release == made
    assert retrace.module_ids == tuple(step.modules)
    assert np.all(np.diff(retrace.times_s) >= 0) and retrace.times_s[0] == 0.0
    first = np.radians(step.waypoints[0].slg_deg[step.modules[0]])
    assert np.allclose(retrace.slg_rad[-1, 0], first, atol=1e-9)
    back = build_document(
        end,
        start,
        drafts,
        stats={},
        seed=0,
        goal_match=GoalMatch(match="exact", joint_states=["*"]),
    )
    report = replay(back)
    assert report.ok, report.first_violation


def test_reverse_is_an_option_checked_like_the_others() -> None:
    with pytest.raises(InputError, match="reverse must be true or false"):
        PlanOptions(reverse="yes")  # type: ignore[arg-type]


def test_a_plan_back_that_does_not_replay_turned_round_is_followed_forward(
    monkeypatch: pytest.MonkeyPatch,
) -> None:
    start, goal = paper_goal(), paper_start()  # the paper's transition reversed
    ctx = PlanContext(settings=PlanSettings(), budget=Budget(max_time_s=60.0), seed=0)
    first = PlanState(start.with_topology(start.topology.locked_only()), frozenset())
    guides: list[reconfigure.Guide] = []

    def follow(guide: reconfigure.Guide, allowance_s: float) -> list[str]:
        assert 0.0 < allowance_s <= 10.0 + reconfigure.REVERSE_RESERVE_S
        guides.append(guide)
        return ["the nodes followed"]

    reports: list[dict[str, object]] = []
    turn = reconfigure._Turn(
        ctx,
        first,
        start,
        goal,
        PlanOptions(seed=0),
        None,
        reports.append,
        follow,  # type: ignore[arg-type]
    )
    # the turned plan (the plan back is the paper's transition) is made not to replay
    monkeypatch.setattr(reconfigure, "replay", lambda *a, **k: _Report(ok=False))
    assert turn.run(2, 10.0) is None  # not returned
    assert turn.outcome == "followed" and turn.followed == ["the nodes followed"]
    assert turn.summary()["reversed"] is True
    assert turn.summary()["reverse_outcome"] == "followed"
    # the guide: the start's topology, then the one the paper's transition makes, with
    # the joint states where the plan back released the faces the move locks again:
    # there, M_P.C and M_C.D sit mated
    (guide,) = guides
    assert guide.topologies[0] == first.topology
    assert guide.topologies[-1] == goal.topology.locked_only()
    assert len(guide.topologies) == 2
    (mating,) = guide.joint_states
    model = first.model
    poses = model.poses_of(first.configuration.with_joint_states(mating))[0]
    _, conn_T = model.frames_full(poses)
    a = model.port_frame(conn_T, Port("M_P", "C"))
    b = model.port_frame(conn_T, Port("M_C", "D"))
    assert np.linalg.norm(a[:3, 3] - b[:3, 3]) < 0.5  # mm
    assert any(r.get("direction") == "back" for r in reports)  # a display can say so


class _Report:
    def __init__(self, ok: bool) -> None:
        self.ok = ok


def test_a_guided_search_offers_only_the_moves_of_its_guide() -> None:
    start = paper_start()
    state = PlanState(start.with_topology(start.topology.locked_only()), frozenset())
    goal = paper_goal(with_released=False).topology
    expand = reconfigure._guided([state.topology, goal], 4)
    first, *again = list(expand(reconfigure._Node(state)))
    # the move, then its further tries (other alignments): there is no other way on
    assert first.action.attempt == 0 and again
    assert [c.hint for c in again] == sorted(c.hint for c in again) and again[0].hint > 0
    for cand in (first, *again):
        assert apply_transition(state.topology, cand.action) == goal
        assert cand.heuristic == 0.0  # no move left along the guide after it
    # at the guide's end, or off the guide, nothing is offered
    goal_state = PlanState(paper_goal(with_released=False), frozenset())
    assert list(expand(reconfigure._Node(goal_state))) == []
    other = reconfigure._guided([goal, state.topology], 4)
    assert list(other(reconfigure._Node(state))) == []


def test_the_join_exempts_the_faces_locked_again_before_a_start_face_on_the_same_connector() -> (
    None
):
    topology = paper_start().topology
    # the turned plan locks M_C.A - M_R.B again, and the start's face M_C.B touches M_R.B:
    # a face touches one other at a time, so only the one the turned plan needs is exempt
    relocked = Connection(Port("M_C", "A"), Port("M_R", "B"), 0, locked=False)
    held = Connection(Port("M_C", "B"), Port("M_R", "B"), 0, locked=False)
    assert topology.connection_at(Port("M_R", "B")) is None
    assert reconfigure._faces(topology, [relocked], frozenset({held})) == {relocked}
    assert reconfigure._faces(topology, [], frozenset({held})) == {held}
    # two modules join once: a second face between M_C and M_R is left out too
    twice = Connection(Port("M_C", "B"), Port("M_R", "C"), 0, locked=False)
    assert reconfigure._faces(topology, [relocked, twice], frozenset()) == {relocked}
