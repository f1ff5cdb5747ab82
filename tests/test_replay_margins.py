"""The replay's margins: how far every step stays from failing, and where.

The smallest body gap is checked against every element pair measured exactly; the
constraint margins against the SLG angles and arm gaps of the sample they name (which
also checks that the kernel's role connectors are named as the physical ones); the
corrupted plans of ``tests/test_replay.py`` must show the margin they cross below zero
at the module the violation names.
"""

from __future__ import annotations

import json
import math
from pathlib import Path
from typing import Any

import numpy as np
import pytest

from kinematics.assembly import forward_kinematics
from kinematics.clearance import smallest_gaps
from kinematics.collision import _N_PUCKS, _element_gaps, mated_codes
from kinematics.collision_body import DEFAULT_BODY, body_elements
from kinematics.constants import CONNECTOR_INDEX, SLG_INDEX
from kinematics.constraints import ConstraintLimits
from kinematics.module import physical_vectors, pose_to_slg
from kinematics.replay.margins import StepMargins
from kinematics.replay.measures import _arm_angles
from kinematics.replay.report import ReplayReport
from tests.test_collision import pair_on_docks
from tests.test_replay import OPEN_RANGE, P_START, _halve_times, _via, golden, run
from topology import parse_configuration

EXAMPLES = Path(__file__).resolve().parent.parent / "examples"
# Margins of the same sample computed two ways agree to rounding (rad, mm).
EXACT_RAD = 1e-9
EXACT_MM = 1e-9


def _sample(report: ReplayReport, step: int, t_s: float) -> tuple[Any, np.ndarray]:
    """The topology and poses (N, 5) of the replay sample of ``step`` at ``t_s``."""
    for seg in report.trace:
        if seg.step == step and seg.phase in ("motion", "start"):
            k = int(np.argmin(np.abs(seg.times_s - t_s)))
            assert seg.times_s[k] == pytest.approx(t_s, abs=1e-9)
            return seg.topology, seg.poses[k]
    raise AssertionError(f"no trace segment of step {step}")


def _margins(report: ReplayReport, step: int) -> StepMargins:
    m = report.start.margins if step < 0 else report.steps[step].margins
    assert m is not None
    return m


def test_smallest_gap_is_the_smallest_of_every_element_pair() -> None:
    for name in ("paper_transition/start.json", "paper_transition/goal.json", "loop.json"):
        cfg = parse_configuration((EXAMPLES / name).read_text())
        pose = forward_kinematics(cfg)
        el = body_elements(pose, DEFAULT_BODY)
        mated, _ = mated_codes(pose.configuration.topology)
        n, e = el.radii.shape[1:]
        rows = []
        for i in range(n):
            for j in range(i + 1, n):
                for ei in range(e):
                    for ej in range(e):
                        puck_pair = ei < _N_PUCKS and ej < _N_PUCKS
                        if puck_pair and mated[i, ei // 2] == 4 * j + ej // 2:
                            continue  # mated faces are exempt, as in the collision test
                        rows.append((0, i, ei, j, ej))
        pairs = tuple(np.array(c) for c in zip(*rows, strict=True))
        every = _element_gaps(el, pairs, DEFAULT_BODY.tolerance_mm, None, exact=True)  # type: ignore[arg-type]
        gaps = smallest_gaps(pose)
        assert gaps.pair_mm[0] == pytest.approx(every.min(), abs=EXACT_MM), name
        k = int(np.argmin(every))
        assert (gaps.module_a[0], gaps.module_b[0]) == (pairs[1][k], pairs[3][k]), name


def test_two_faces_pressed_together_show_a_negative_gap_at_the_faces() -> None:
    gaps = smallest_gaps(
        forward_kinematics(pair_on_docks(2 * DEFAULT_BODY.L_mm - 3.0, joined=False))
    )
    assert gaps.pair_mm[0] == pytest.approx(-3.0, abs=1e-6)
    names = DEFAULT_BODY.element_names
    assert names[gaps.element_a[0]] == names[gaps.element_b[0]] == "connector A"
    # joined, the same faces are exempt: the gap is measured elsewhere, and positive
    joined = smallest_gaps(forward_kinematics(pair_on_docks(2 * DEFAULT_BODY.L_mm, joined=True)))
    assert joined.pair_mm[0] > 0


def test_valid_plan_stays_within_every_limit_and_names_where() -> None:
    report = run(golden())
    assert report.ok
    for step in (-1, 0):
        m = _margins(report, step)
        assert m.bodies is not None and m.bodies.value >= -DEFAULT_BODY.tolerance_mm
        assert {m.bodies.module, m.bodies.other} <= set(report.module_ids)
        assert m.base is not None and m.base.value >= -DEFAULT_BODY.tolerance_mm
        edge = m.constraint("edge_range")
        assert edge is not None and edge.value >= -math.radians(0.05)  # the kernel's tol_rad
        clearance = m.constraint("clearance")
        assert clearance is not None and clearance.value > 0
    rate = _margins(report, 0).slg_rate
    assert rate is not None and rate.limit is not None
    assert 0.5 * rate.limit < rate.value <= 1.05 * rate.limit  # the plan is timed near the rate
    assert _margins(report, -1).slg_rate is None  # one state: no rate


@pytest.mark.parametrize("step", [-1, 0])
def test_constraint_margins_are_the_named_angle_to_its_limit(step: int) -> None:
    report = run(golden())
    m = _margins(report, step)
    edge, clearance = m.constraint("edge_range"), m.constraint("clearance")
    assert edge is not None and clearance is not None and edge.where and clearance.where
    limits = ConstraintLimits()  # the defaults the replay ran with
    topo, poses = _sample(report, step, edge.t_s)
    i = topo.index_of(edge.module)
    slg = pose_to_slg(poses[i], topo.input_connector(edge.module) or "D")
    angle = float(slg[SLG_INDEX[edge.where]])
    limit = limits.delta_min_rad if edge.bound == "delta_min" else limits.delta_max_rad
    signed = angle - limit if edge.bound == "delta_min" else limit - angle
    assert signed == pytest.approx(edge.value, abs=EXACT_RAD)
    # no SLG of any module is nearer its limits than the margin says
    all_slg = np.stack(
        [
            pose_to_slg(poses[k], topo.input_connector(mid) or "D")
            for k, mid in enumerate(topo.module_ids)
        ]
    )
    nearest = np.minimum(all_slg - limits.delta_min_rad, limits.delta_max_rad - all_slg).min()
    assert nearest == pytest.approx(edge.value, abs=EXACT_RAD)

    topo, poses = _sample(report, step, clearance.t_s)
    i = topo.index_of(clearance.module)
    v = physical_vectors(poses[i], topo.input_connector(clearance.module) or "D")
    _, ang = _arm_angles(v, CONNECTOR_INDEX[clearance.where])
    gaps = np.diff(np.append(ang, ang[0] + 2 * math.pi))
    expected = min(float(gaps.min()) - limits.gap_min_rad, math.pi - float(gaps.max()))
    assert clearance.value == pytest.approx(expected, abs=EXACT_RAD)


def test_a_violated_edge_range_has_a_negative_margin_at_the_violating_slg() -> None:
    report = run(_via("M_P", [*P_START[:3], 33.8, 45.0]))
    v = report.steps[0].violation
    edge = _margins(report, 0).constraint("edge_range")
    assert v is not None and edge is not None
    assert (edge.module, edge.where, edge.bound) == ("M_P", v.slg, "delta_min")
    assert edge.value < -math.radians(0.05)


def test_overlapping_modules_have_a_negative_gap_between_the_violating_pair() -> None:
    report = run(_via("M_P", [*P_START[:3], 25.0, 40.0]), limits=OPEN_RANGE)
    v = report.steps[0].violation
    bodies = _margins(report, 0).bodies
    assert v is not None and v.constraint == "collision" and bodies is not None
    assert bodies.value < -DEFAULT_BODY.tolerance_mm
    assert v.measured is not None and -bodies.value >= v.measured - 1e-9  # the deepest
    assert v.module in {bodies.module, bodies.other}


def test_a_module_below_the_base_has_a_negative_base_gap() -> None:
    report = run(_via("M_P", [*P_START[:3], -20.0, 80.0]))
    base = _margins(report, 0).base
    assert base is not None and base.value < -DEFAULT_BODY.tolerance_mm
    assert base.module == "M_C" and base.other == "base"


def test_too_fast_shows_the_peak_rate_above_its_limit() -> None:
    report = run(_halve_times(golden()))
    v = report.steps[0].violation
    rate = _margins(report, 0).slg_rate
    assert v is not None and v.constraint == "slg_rate" and rate is not None
    assert rate.limit is not None and rate.value > 1.05 * rate.limit
    assert v.measured is not None and rate.value >= v.measured - 1e-12


def test_margins_in_json_are_degrees_and_millimetres() -> None:
    report = run(golden())
    m = _margins(report, 0)
    out = report.to_json()
    j = out["steps"][0]["margins"]
    assert out["start"]["margins"]["slg_rate"] is None
    assert m.bodies is not None and m.slg_rate is not None and m.slg_rate.limit is not None
    assert j["bodies"]["gap_mm"] == pytest.approx(m.bodies.value, abs=1e-4)
    assert {j["bodies"]["module"], j["bodies"]["other"]} == {m.bodies.module, m.bodies.other}
    assert j["slg_rate"]["limit_deg_s"] == pytest.approx(math.degrees(m.slg_rate.limit))
    edge = m.constraint("edge_range")
    assert edge is not None
    assert j["constraints"]["edge_range"]["margin_deg"] == pytest.approx(
        math.degrees(edge.value), abs=1e-4
    )
    assert set(j["constraints"]) == {"edge_range", "clearance", "handedness"}
    assert "margin" in j["constraints"]["handedness"]  # dimensionless: no _deg
    json.dumps(out, allow_nan=False)
