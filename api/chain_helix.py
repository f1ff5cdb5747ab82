"""The paper's tracking experiment (Sec. V-A) generalised to a chain: the end connector
of a docked chain of 2-4 modules follows a helix in space on simulated modules.

Design: the face centre of the chain's end connector (``mN.C`` of
``examples/chains/chain_N.json``) on a helix about the vertical through a centre
point: ``GOALS`` points over ``TURNS`` turns of radius ``RADIUS_MM``, rising
``RISE_MM``, starting at the face's start position and turning on the side of the
chain's fixed centre, rising towards its height (this project's choice: the paper's
helix is on one module's sphere). As in the paper, the position is tracked;
the face's axis is free. Inverse kinematics (:func:`planner.reach.reach`, the
trajectory of targets) gives every module's joint state at every point; HAPID with
global control drives the simulated modules to each in turn
(:func:`hw_bridge.chain_tracking.track_goals`), and the face's error is measured
with the reference kinematics on the mechanisms' actual angles (the IMU) and on the
sensors'. The single module's figure (:func:`hw_bridge.helix.run_helix`, C's
direction in deg, and the same as a face displacement in mm, L times the chord) is
reported beside it.
"""

from __future__ import annotations

import json
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from hw_bridge.chain_tracking import track_goals
from hw_bridge.helix import run_helix
from kinematics.assembly import forward_kinematics
from kinematics.constants import CONNECTOR_INDEX, TABLE_I
from kinematics.module import pose_to_vectors
from planner.reach import ReachOptions, ReachProblem, reach
from planner.reach_limits import top_module
from planner.reach_target import ReachTarget
from topology.configuration import Configuration
from topology.convert import configuration_from_document
from topology.document import document_from_data
from topology.plan import PlanDocument
from topology.units import deg_to_rad

__all__ = ["ChainHelixResult", "chain_start", "helix_targets", "run_chain_helix"]

GOALS = 50
TURNS = 2
RADIUS_MM = 25.0
RISE_MM = 30.0


def helix_targets(
    start: Configuration, module: str, connector: str, n: int = GOALS
) -> list[ReachTarget]:
    """The designed helix of the end connector's face centre."""
    problem = ReachProblem.of(start, module, connector)
    centres, conn_T = problem.state.model.frames(problem.state.poses)
    face = conn_T[problem.end][:3, 3]
    fixed = centres[top_module(problem.space())]
    inward = (fixed - face) * np.array([1.0, 1.0, 0.0])
    u = inward / max(float(np.linalg.norm(inward)), 1e-9)
    v = np.cross([0.0, 0.0, 1.0], u)
    rise = RISE_MM * (1.0 if fixed[2] >= face[2] else -1.0)
    t = np.arange(1, n + 1) / n
    angle = 2.0 * np.pi * TURNS * t
    points = (
        face
        + RADIUS_MM * (1.0 - np.cos(angle))[:, None] * u
        + RADIUS_MM * np.sin(angle)[:, None] * v
        + (rise * t)[:, None] * np.array([0.0, 0.0, 1.0])
    )
    return [ReachTarget(p, None) for p in points]


@dataclass(frozen=True)
class ChainHelixResult:
    modules: int
    goals: int
    rmse_position_mm: float
    rmse_axis_deg: float
    rmse_sensor_position_mm: float
    single_rmse_deg: float
    single_rmse_mm: float
    plan_time_s: float
    duration_s: float
    design_mm: np.ndarray
    actual_mm: np.ndarray

    def to_json(self) -> dict[str, Any]:
        return {
            "modules": self.modules,
            "goals": self.goals,
            "rmse_position_mm": round(self.rmse_position_mm, 4),
            "rmse_axis_deg": round(self.rmse_axis_deg, 4),
            "rmse_sensor_position_mm": round(self.rmse_sensor_position_mm, 4),
            "single_module": {
                "rmse_deg": round(self.single_rmse_deg, 4),
                "rmse_mm": round(self.single_rmse_mm, 4),
            },
            "plan_time_s": round(self.plan_time_s, 2),
            "duration_s": round(self.duration_s, 2),
        }


def _goal_slg(plan: PlanDocument) -> list[dict[str, np.ndarray]]:
    """Every module's angles (rad) at the end of each step (one step per target)."""
    current: dict[str, np.ndarray] = {}
    out = []
    for step in plan.steps:
        for m, deg in step.waypoints[-1].slg_deg.items():
            current[m] = deg_to_rad(np.asarray(deg))
        out.append(dict(current))
    return out


def _faces(configuration: Configuration, slg: np.ndarray, module: str, connector: str) -> Any:
    fk = forward_kinematics(configuration, slg_rad=slg)
    i = configuration.module_ids.index(module)
    return fk.connector_frames[:, i, CONNECTOR_INDEX[connector]]


def run_chain_helix(start: Configuration, *, goals: int = GOALS, seed: int = 0) -> ChainHelixResult:
    """Plan the helix for the chain's last module's C, track it, and measure."""
    module = start.module_ids[-1]
    targets = helix_targets(start, module, "C", goals)
    plan = reach(start, module, "C", targets, ReachOptions(seed=seed, time_limit_s=600.0))
    if len(plan.steps) != len(targets):
        raise AssertionError("a helix point needed no motion")  # pragma: no cover
    per_goal = _goal_slg(plan)
    ids = start.module_ids
    start_slg = {m: start.slg_of(m) for m in ids}
    run = track_goals(start_slg, per_goal, seed=seed)
    assert run.module_ids == tuple(ids)
    design = np.array([t.position_mm for t in targets])
    planned_slg = np.array([[goal[m] for m in ids] for goal in per_goal])
    axes = _faces(start, planned_slg, module, "C")[:, :3, 2]  # the plan's face axes
    actual = _faces(start, run.actual_slg_rad, module, "C")
    sensed = _faces(start, run.sensed_slg_rad, module, "C")
    pos_err = np.linalg.norm(actual[:, :3, 3] - design, axis=-1)
    axis_err = np.degrees(np.arccos(np.clip(np.sum(actual[:, :3, 2] * axes, -1), -1.0, 1.0)))
    sensor_err = np.linalg.norm(sensed[:, :3, 3] - design, axis=-1)
    single = run_helix(seed=seed)
    design_c = pose_to_vectors(single.goals_rad)[:, 2]
    single_mm = TABLE_I.L_mm * np.linalg.norm(single.actual_c - design_c, axis=-1)
    return ChainHelixResult(
        modules=len(ids),
        goals=len(targets),
        rmse_position_mm=float(np.sqrt(np.mean(pos_err**2))),
        rmse_axis_deg=float(np.sqrt(np.mean(axis_err**2))),
        rmse_sensor_position_mm=float(np.sqrt(np.mean(sensor_err**2))),
        single_rmse_deg=single.rmse_actual_deg,
        single_rmse_mm=float(np.sqrt(np.mean(single_mm**2))),
        plan_time_s=float(plan.stats["time_s"]),
        duration_s=run.duration_s,
        design_mm=design,
        actual_mm=actual[:, :3, 3],
    )


def chain_start(n: int) -> Configuration:
    """``examples/chains/chain_N.json`` (N from 2 to 4)."""
    path = Path(__file__).resolve().parent.parent / "examples" / "chains" / f"chain_{n}.json"
    return configuration_from_document(document_from_data(json.loads(path.read_text())))
