"""A plan turned round (planner.reverse): from where it ends back to where it began."""

from __future__ import annotations

import numpy as np
import pytest

from kinematics.replay import replay
from planner import PlanOptions, plan
from planner.document import build_document
from planner.reconfigure import _end_joint_states
from planner.reverse import _connection, final_topology, reversed_drafts
from tests.planner_problems import paper_goal, paper_start
from topology.errors import InputError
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
