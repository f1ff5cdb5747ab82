"""The robot's configuration from measurements: snapped to the plan's states.

Measured SLG angles carry sensor noise, calibration offsets and the mechanism's
compliance (a degree or so). Taken as they are, the state they describe is slightly
off every state the planner made: an angle at a range limit reads 59.9 deg (outside
the module constraint), two faces brought together to lock overlap by 0.2 mm, a closed
loop does not quite close. Such a configuration is rejected by the validator and
cannot be planned from, although the robot is exactly where the plan put it.

So the configuration ``GET /robot`` shows takes, for its joint states, a state of the
last execution's plan (its start, or any waypoint of any step, every module at once)
that every measured angle is within the start tolerance of (3 deg by default, the
tolerance a plan's start is checked with): the state where the journal last confirmed
the robot at rest (the end of the last motion confirmed ``motion_done``, or where the
execution began) when the measurement is within the tolerance of it, else the nearest
such state (a motion cut short). That state was
checked by the planner and the simulator with the topology the journal gives at that
point, so it validates, and a plan from it passes the start check on the robot.
Measurements that are near no plan state (the robot was moved by hand, a hardware
robot with no execution yet) are used as measured, each angle within the tolerance of
an SLG range limit brought onto the limit and the six brought onto the one shape
they are nearest to (six measured angles only roughly agree on one: the validator
allows 0.5 deg RMS).
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from typing import Any

import numpy as np

from kinematics.constants import TABLE_I
from kinematics.module import pose_to_slg, slg_to_pose
from topology.units import deg_to_rad, rad_to_deg

__all__ = ["plan_states", "rest_index", "snap_measured"]

_LO_DEG = round(float(rad_to_deg(TABLE_I.delta_min_rad)), 9)
_HI_DEG = round(float(rad_to_deg(TABLE_I.delta_max_rad)), 9)

State = dict[str, list[float]]


def plan_states(plan: Mapping[str, Any]) -> list[State]:
    """Every state a plan passes through: its start, then each waypoint of each step
    (modules a waypoint does not name keep their angles)."""
    state: State = {m["id"]: [float(a) for a in m["slg_deg"]] for m in plan["start"]["modules"]}
    out = [dict(state)]
    for step in plan.get("steps", []):
        for waypoint in step.get("waypoints", []):
            for module_id, angles in waypoint.get("slg_deg", {}).items():
                state[module_id] = [float(a) for a in angles]
            out.append(dict(state))
    return out


def rest_index(plan: Mapping[str, Any], journal: Sequence[Mapping[str, Any]]) -> int:
    """Index into :func:`plan_states` of where ``journal`` last confirmed the robot at
    rest: the end of the last step whose motion it confirmed, else where it began."""
    ends, n = [], 0
    for step in plan.get("steps", []):
        n += len(step.get("waypoints", []))
        ends.append(n)
    rest = 0
    for entry in journal:
        step = entry.get("step")
        if entry.get("event") in ("motion_done", "step_succeeded") and isinstance(step, int):
            rest = max(rest, ends[step])
        elif entry.get("event") == "resumed" and isinstance(entry.get("from_step"), int):
            first = int(entry["from_step"])
            done = first if entry.get("motion_done") else first - 1
            rest = max(rest, ends[done] if done >= 0 else 0)
    return rest


def _distance(measured: Mapping[str, Sequence[float]], state: State) -> float | None:
    worst = 0.0
    for module_id, angles in measured.items():
        if module_id not in state:
            return None
        worst = max(worst, max(abs(a - b) for a, b in zip(angles, state[module_id], strict=True)))
    return worst


def snap_measured(
    measured: Mapping[str, Sequence[float]],
    states: Sequence[State],
    tolerance_deg: float,
    *,
    preferred: State | None = None,
) -> tuple[State, bool]:
    """The joint states to show for ``measured`` (module id -> six angles, deg).

    Returns ``preferred`` when every measured angle is within ``tolerance_deg`` of it,
    else the nearest of ``states`` within the tolerance (True), else the measured
    angles with those within the tolerance of a range limit on the limit (False).
    """
    if preferred is not None:
        d = _distance(measured, preferred)
        if d is not None and d <= tolerance_deg:
            return {m: list(preferred[m]) for m in measured}, True
    best: tuple[float, State] | None = None
    for state in states:
        d = _distance(measured, state)
        if d is not None and d <= tolerance_deg and (best is None or d < best[0]):
            best = (d, state)
    if best is not None:
        return {m: list(best[1][m]) for m in measured}, True
    out: State = {}
    for module_id, angles in measured.items():
        out[module_id] = _one_shape([_onto_limit(a, tolerance_deg) for a in angles], tolerance_deg)
    return out, False


def _onto_limit(angle: float, tolerance_deg: float) -> float:
    if _LO_DEG - tolerance_deg <= angle < _LO_DEG:
        return _LO_DEG
    if _HI_DEG < angle <= _HI_DEG + tolerance_deg:
        return _HI_DEG
    return float(angle)


def _one_shape(angles: list[float], tolerance_deg: float) -> list[float]:
    """The six angles of the shape nearest to ``angles`` (six measured angles only
    roughly agree on one shape: noise), when it is within the tolerance of them."""
    pose, _ = slg_to_pose(deg_to_rad(np.array(angles, dtype=float)))
    shape = np.asarray(rad_to_deg(pose_to_slg(pose)), dtype=float)
    if float(np.abs(shape - angles).max()) > tolerance_deg:
        return angles
    return [round(float(a), 9) for a in shape]
