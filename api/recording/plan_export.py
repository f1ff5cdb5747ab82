"""A plan as an MCAP file (``modur preview PLAN --mcap FILE.mcap``).

The same topics as an execution's recording (:mod:`api.recording.writer`), so that
one Foxglove layout shows both and plan and run compare side by side:

* ``/modules/{id}/planned``: the plan's SLG angles, linear between its waypoints
  (the times ``t_s`` the plan gives), every module at every frame;
* ``/tf`` and ``/scene``: the replay simulator's states (:mod:`kinematics.replay`),
  frames evenly spaced at ``fps`` (at least one per replay segment, so connector
  events show);
* ``/journal``: one Log per step; ``/faults``: the replay's violations.

A plan's time starts at 0 (the Unix epoch): it has no wall-clock time of its own.
"""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np
from foxglove.messages import LogLevel

from api.recording.scene import Geometry, lock_states
from api.recording.writer import McapRecording
from kinematics.assembly import forward_kinematics
from kinematics.replay.report import ReplayReport, Violation
from topology.plan import PlanDocument

__all__ = ["export_plan", "planned_knots"]


def planned_knots(plan: PlanDocument) -> dict[str, tuple[np.ndarray, np.ndarray]]:
    """Per module, the times (s) and angles (rad, (K, 6)) the plan passes through: its
    start at 0, then every waypoint that lists the module."""
    out: dict[str, tuple[list[float], list[np.ndarray]]] = {}
    for module in plan.start.get("modules", []):
        out[module["id"]] = ([0.0], [np.radians(np.asarray(module["slg_deg"], dtype=float))])
    for step in plan.steps:
        for w in step.waypoints:
            for mid, deg in w.slg_deg.items():
                times, angles = out.setdefault(mid, ([], []))
                times.append(w.t_s)
                angles.append(np.radians(np.asarray(deg, dtype=float)))
    return {mid: (np.array(t), np.array(a)) for mid, (t, a) in out.items() if t}


def _interp(knots: tuple[np.ndarray, np.ndarray], t_s: float) -> np.ndarray:
    times, angles = knots
    return np.array([np.interp(t_s, times, angles[:, j]) for j in range(6)])


def export_plan(
    plan: PlanDocument, report: ReplayReport, path: Path | str, *, fps: float = 20.0
) -> Path:
    """Write ``plan`` (replayed in ``report``) into the MCAP file ``path``.

    Raises:
        OSError: the file cannot be written.
        ValueError: ``fps`` is not positive.
    """
    if not (math.isfinite(fps) and fps > 0):
        raise ValueError("the frame rate must be > 0")
    out = McapRecording(path, metadata={"kind": "plan", "steps": str(len(plan.steps))})
    try:
        knots = planned_knots(plan)
        period = 1.0 / fps
        last = -math.inf
        for segment in report.trace:
            if segment.times_s.size == 0:
                continue
            picks = []
            for k, t in enumerate(segment.times_s):
                if t - last >= period - 1e-9 or k in (0, segment.times_s.size - 1):
                    picks.append(k)
                    last = float(t)
            world = forward_kinematics(
                segment.topology, poses_rad=segment.poses[picks], unlinked="nan"
            )
            locks = lock_states(segment.topology)
            for row, k in enumerate(picks):
                t_s = float(segment.times_s[k])
                t_ns = round(t_s * 1e9)
                out.pose(t_ns, Geometry.of(world, (row,)), locks)
                step = segment.step
                for mid, kn in knots.items():
                    out.angles(t_ns, mid, "planned", step, _interp(kn, t_s))
        for i, plan_step in enumerate(plan.steps):
            t_ns = round(plan_step.waypoints[0].t_s * 1e9)
            text = f"step {i}: {plan_step.kind} of {', '.join(plan_step.modules)}"
            out.log(t_ns, "step_started", f"{text} ({plan_step.control})")
        for v in _violations(report):
            out.log(round(v.t_s * 1e9), v.constraint, v.summary(), level=LogLevel.Error,
                    faults=True)  # fmt: skip
    except BaseException:
        out.discard()
        raise
    return out.close()


def _violations(report: ReplayReport) -> list[Violation]:
    found = [report.start.violation, *(s.violation for s in report.steps), report.goal.violation]
    return [v for v in found if v is not None]
