"""The replay simulator accepts the hand-built plan of the paper's transition and
catches every kind of corruption of it, naming the time, module and constraint."""

from __future__ import annotations

import copy
import json
import math
from collections.abc import Callable
from pathlib import Path
from typing import Any

import numpy as np
import pytest

from kinematics.constraints import ConstraintLimits
from kinematics.replay import replay
from kinematics.replay.report import ReplayReport
from tests.data import make_paper_transition_plan as paper
from tests.tolerances import assert_close_documents
from topology.errors import ConfigurationFormatError, StructureError
from topology.plan import PlanDocument

GOLDEN = Path(__file__).parent / "data" / "paper_transition_plan.json"
Plan = dict[str, Any]


def golden() -> Plan:
    data: Plan = json.loads(GOLDEN.read_text(encoding="utf-8"))
    return data


def run(plan: Plan, **kw: Any) -> ReplayReport:
    return replay(PlanDocument.model_validate(plan), **kw)


def test_golden_file_is_what_the_script_writes() -> None:
    # The script fits poses to the examples' joint states by least squares: the same
    # waypoints on every machine within 1e-4 deg and 1e-6 s (tests/tolerances.py); the
    # steps, modules and waypoint counts exactly.
    assert_close_documents(golden(), json.loads(json.dumps(paper.plan())))


def test_golden_plan_is_valid() -> None:
    report = run(golden())
    assert report.ok, report.first_violation
    out = report.to_json()
    assert out["ok"] is True and out["goal"] == {"ok": True}
    assert out["start"]["ok"] is True and "violation" not in out["start"]  # and its margins
    [step] = out["steps"]
    assert step["ok"] is True and "violation" not in step and step["kind"] == "transition"
    # every SLG moved at most max_step_rad between samples
    assert step["samples"] > 100


def test_goal_is_compared_up_to_renaming_by_default() -> None:
    plan = golden()
    text = json.dumps(plan["goal"])
    for old, new in (("M_P", "X1"), ("M_C", "X2"), ("M_R", "X3")):
        text = text.replace(old, new)
    plan["goal"] = json.loads(text)
    assert run(plan).ok
    strict = run(plan, up_to_renaming=False)
    assert not strict.ok and strict.goal.violation is not None
    assert strict.goal.violation.constraint == "goal"


def _via(module: str, pose: list[float]) -> Plan:
    return paper.plan({**paper.START, module: pose})


P_START = paper.START["M_P"]
C_FINAL = paper.FINAL["M_C"]
RELAXED_CROSSING = ConstraintLimits(require_centre_inside=False, gap_min_rad=0.0)
OPEN_RANGE = ConstraintLimits(delta_min_rad=math.radians(40.0))


def _halve_times(plan: Plan) -> Plan:
    for w in plan["steps"][0]["waypoints"]:
        w["t_s"] /= 2
    return plan


def _connect_deflection(plan: Plan) -> Plan:
    plan["steps"][0]["connect"]["deflection_deg"] = 90
    return plan


def _goal_angle(plan: Plan) -> Plan:
    plan["goal"]["modules"][2]["slg_deg"][0] += 2.0
    return plan


def _goal_structure(plan: Plan) -> Plan:
    plan["goal"]["connections"][-1]["deflection_deg"] = 90
    return plan


def _release_unknown(plan: Plan) -> Plan:
    plan["steps"][0]["release"] = {
        "modules": ["M_P", "M_C"],
        "connectors": ["B", "D"],
        "deflection_deg": 0,
    }
    return plan


def _second_step_too_early(plan: Plan) -> Plan:
    step = plan["steps"][0]
    last = copy.deepcopy(step["waypoints"][-1])
    plan["steps"].append({"kind": "rotation", "modules": ["M_P"], "waypoints": [last]})
    return plan


def _unknown_module(plan: Plan) -> Plan:
    plan["steps"][0]["waypoints"][3]["slg_deg"]["M_X"] = [100.0] * 6
    return plan


def _angle_190(plan: Plan) -> Plan:
    plan["steps"][0]["waypoints"][-1]["slg_deg"]["M_C"][0] = 190.0
    return plan


# name, plan builder, replay options, expected constraint, expected module
CASES: list[tuple[str, Callable[[], Plan], dict[str, Any], str, str | None]] = [
    ("slg out of range", lambda: _via("M_P", [*P_START[:3], 33.8, 45.0]), {}, "edge_range", "M_P"),
    ("angle 190 deg", lambda: _angle_190(golden()), {}, "edge_range", "M_C"),
    (
        "crossing arcs",
        lambda: _via("M_C", [48.2, -19.3, -40.3, -19.3, 40.3]),
        {"limits": RELAXED_CROSSING},
        "crossing",
        "M_C",
    ),
    (
        "crossing arcs (centre leaves first)",
        lambda: _via("M_C", [48.2, -19.3, -40.3, -19.3, 40.3]),
        {},
        "clearance",
        "M_C",
    ),
    (
        "modules overlap",
        lambda: _via("M_P", [*P_START[:3], 25.0, 40.0]),
        {"limits": OPEN_RANGE},
        "collision",
        "M_R",
    ),
    ("below the base", lambda: _via("M_P", [*P_START[:3], -20.0, 80.0]), {}, "base", "M_C"),
    (
        "out of alignment",
        lambda: paper.plan(final={**paper.FINAL, "M_C": [*C_FINAL[:3], -28.0, C_FINAL[4]]}),
        {},
        "alignment",
        "M_C",
    ),
    ("wrong deflection", lambda: _connect_deflection(golden()), {}, "deflection", "M_C"),
    ("too fast", lambda: _halve_times(golden()), {}, "slg_rate", None),
    ("goal joint state", lambda: _goal_angle(golden()), {}, "goal", "M_C"),
    ("goal structure", lambda: _goal_structure(golden()), {}, "goal", None),
    (
        "release a connection that is not there",
        lambda: _release_unknown(golden()),
        {},
        "not_connected",
        "M_P",
    ),
    (
        "next step before the connectors are done",
        lambda: _second_step_too_early(golden()),
        {},
        "timing",
        None,
    ),
    ("unknown module", lambda: _unknown_module(golden()), {}, "unknown_module", "M_X"),
]


@pytest.mark.parametrize(
    ("name", "build", "options", "constraint", "module"), CASES, ids=[c[0] for c in CASES]
)
def test_replay_catches_corruption(
    name: str,
    build: Callable[[], Plan],
    options: dict[str, Any],
    constraint: str,
    module: str | None,
) -> None:
    report = run(build(), **options)
    assert not report.ok
    bad = [s for s in report.steps if not s.ok]
    assert bad, "a violated plan has a step that is not ok"
    v = bad[0].violation
    assert v is not None
    assert v.constraint == constraint, v.summary()
    if module is not None:
        assert v.module == module, v.summary()
    out = report.to_json()
    assert out["ok"] is False
    j = out["steps"][bad[0].index]["violation"]
    assert j["constraint"] == constraint and j["t_s"] == pytest.approx(v.t_s, abs=1e-6)
    assert 0.0 <= v.t_s <= report.duration_s + 1e-9


def test_violation_reports_measured_value_in_degrees() -> None:
    report = run(_via("M_P", [*P_START[:3], 33.8, 45.0]))
    v = report.steps[0].violation
    assert v is not None and v.slg == "AC" and v.unit == "rad"
    j = v.to_json()
    assert j["unit"] == "deg" and j["limit"] == pytest.approx(60.0)
    assert 59.0 < j["measured"] < 60.0
    # the violation lies on the way there, not at the end
    assert 0.0 < v.t_s < report.steps[0].t_end_s


def test_rate_violation_names_the_slg_and_its_speed() -> None:
    v = run(_halve_times(golden())).steps[0].violation
    assert v is not None and v.slg in {"AB", "AC", "AD", "BC", "BD", "CD"}
    assert v.measured is not None and v.limit is not None and v.measured > 1.05 * v.limit


def test_released_connection_must_have_been_locked() -> None:
    plan = golden()
    plan["start"]["connections"][3]["locked"] = False
    # M_C then hangs from no dock: the start is structurally invalid
    with pytest.raises(StructureError, match="plan start"):
        run(plan)


def _back_again(plan: Plan) -> Plan:
    """After the transition, lock M_C to M_P again and release it from M_R."""
    step = plan["steps"][0]
    hold = copy.deepcopy(step["waypoints"][-1])
    hold["t_s"] += 4.5  # connect_s + release_s of the default motion model
    plan["steps"].append(
        {
            "kind": "transition",
            "modules": ["M_C"],
            "waypoints": [hold],
            "connect": {"modules": ["M_P", "M_C"], "connectors": ["C", "D"], "deflection_deg": 0},
            "release": {"modules": ["M_C", "M_R"], "connectors": ["C", "B"], "deflection_deg": 180},
        }
    )
    goal = copy.deepcopy(plan["goal"])
    for c in goal["connections"]:
        c["locked"] = not (c["b"].get("module") == "M_R" and c["b"].get("connector") == "B")
    plan["goal"] = goal
    return plan


def test_a_released_connection_whose_faces_touch_can_be_locked_again() -> None:
    report = run(_back_again(golden()))
    assert report.ok, report.first_violation


def test_releasing_a_released_connection_is_reported() -> None:
    plan = _back_again(golden())
    plan["steps"][1]["release"] = {
        "modules": ["M_P", "M_C"],
        "connectors": ["B", "A"],
        "deflection_deg": 0,
    }
    v = run(plan).steps[1].violation
    assert v is not None and v.constraint == "not_connected"
    plan = _back_again(golden())
    # release M_P.C - M_C.D after locking M_C.C - M_R.B again: it is only released
    plan["steps"][1]["connect"] = {
        "modules": ["M_C", "M_R"],
        "connectors": ["C", "B"],
        "deflection_deg": 180,
    }
    plan["steps"][1]["release"] = {
        "modules": ["M_P", "M_C"],
        "connectors": ["C", "D"],
        "deflection_deg": 0,
    }
    v = run(plan).steps[1].violation
    assert v is not None and v.constraint == "connector_busy"  # M_C.C - M_R.B is locked


def test_release_of_a_connection_that_is_not_locked() -> None:
    from kinematics.motion import DEFAULT_MOTION
    from kinematics.replay import load_configuration
    from kinematics.replay.events import ConnectionEvents
    from kinematics.replay.report import DEFAULT_TOLERANCES
    from topology.plan import PlanStep

    goal = load_configuration(golden()["goal"], where="goal")  # M_P.C - M_C.D released
    slg = {m: list(np.degrees(goal.slg_of(m))) for m in goal.module_ids}
    step = PlanStep.model_validate(
        {
            "kind": "transition",
            "modules": [],
            "waypoints": [{"t_s": 0.0, "slg_deg": slg}],
            "connect": {"modules": ["M_P", "M_C"], "connectors": ["B", "A"], "deflection_deg": 0},
            "release": {"modules": ["M_P", "M_C"], "connectors": ["C", "D"], "deflection_deg": 0},
        }
    )
    events = ConnectionEvents(0, goal.topology, step, DEFAULT_TOLERANCES)
    _, found, _ = events.apply(goal, 0.0, DEFAULT_MOTION)
    names = [f[1].constraint for f in found if f is not None]
    assert "not_locked" in names


def test_bad_start_format_is_an_input_error() -> None:
    plan = golden()
    plan["start"]["format"] = "something-else"
    with pytest.raises(ConfigurationFormatError, match="plan start"):
        run(plan)


def test_max_step_must_be_positive() -> None:
    with pytest.raises(ValueError, match="max_step_rad"):
        run(golden(), max_step_rad=0.0)


def test_samples_respect_max_step() -> None:
    report = run(golden(), max_step_rad=math.radians(0.25))
    fine = sum(s.samples for s in report.steps)
    coarse = sum(s.samples for s in run(golden()).steps)
    # one segment per waypoint with at least two samples each; the rest scales
    waypoints = len(golden()["steps"][0]["waypoints"])
    assert fine - 2 * waypoints > 1.8 * (coarse - 2 * waypoints)
    assert np.isfinite(report.duration_s)


def _rename(plan: Plan, names: dict[str, str]) -> Plan:
    """The same plan with modules renamed everywhere (configurations, waypoints,
    connector changes)."""
    text = json.dumps(plan)
    for old, new in names.items():
        text = text.replace(f'"{old}"', f'"@{new}"')
    return json.loads(text.replace('"@', '"'))  # type: ignore[no-any-return]


@pytest.mark.parametrize("case", ["wrong deflection", "below the base", "too fast"])
def test_verdict_does_not_depend_on_module_names(case: str) -> None:
    names = {"M_P": "p", "M_R": "zz", "M_C": "a0"}
    _, build, options, _, _ = next(c for c in CASES if c[0] == case)
    plan = build()
    v = run(plan, **options).first_violation
    w = run(_rename(plan, names), **options).first_violation
    assert v is not None and w is not None
    assert (w.constraint, w.t_s, w.slg, w.connector) == (v.constraint, v.t_s, v.slg, v.connector)
    assert w.module == names.get(v.module or "", v.module)
    assert run(_rename(golden(), names)).ok
