"""Plan documents for the bridge tests, built from poses the kinematics core checks."""

from __future__ import annotations

from typing import Any

import numpy as np

from kinematics.module import interpolate_poses, pose_to_slg

POSE_A = np.radians([30.0, 10.0, 240.0, 30.0, 120.0])
POSE_B = np.radians([36.0, 14.0, 236.0, 38.0, 126.0])
POSE_C = np.radians([26.0, 6.0, 244.0, 24.0, 114.0])


def slg_deg(pose: np.ndarray) -> list[float]:
    return [round(float(x), 4) for x in np.degrees(pose_to_slg(pose))]


def _waypoints(
    moves: dict[str, tuple[np.ndarray, np.ndarray]], t0: float, n: int
) -> list[dict[str, Any]]:
    out = []
    paths = {mid: interpolate_poses(a, b, n) for mid, (a, b) in moves.items()}
    for k in range(n):
        out.append(
            {"t_s": t0 + k * 0.2, "slg_deg": {mid: slg_deg(p[k]) for mid, p in paths.items()}}
        )
    return out


def rotation_plan(modules: tuple[str, ...] = ("m1", "m2"), *, n: int = 6) -> dict[str, Any]:
    """One rotation step moving every module from POSE_A to POSE_B, then one back."""
    start = {"modules": [{"id": m, "slg_deg": slg_deg(POSE_A)} for m in modules]}
    goal = {"modules": [{"id": m, "slg_deg": slg_deg(POSE_A)} for m in modules]}
    there = _waypoints({m: (POSE_A, POSE_B) for m in modules}, 0.0, n)
    back = _waypoints({m: (POSE_B, POSE_A) for m in modules}, there[-1]["t_s"] + 0.2, n)
    steps = [
        {"kind": "rotation", "modules": list(modules), "control": "global", "waypoints": there},
        {"kind": "rotation", "modules": list(modules), "control": "global", "waypoints": back},
    ]
    return {"version": 1, "start": start, "goal": goal, "steps": steps, "stats": {}, "seed": 0}


def transition_plan() -> dict[str, Any]:
    """m3 moves, connects its C to m2's B, releases its D from m1's C."""
    plan = rotation_plan(("m1", "m2", "m3"), n=4)
    step = {
        "kind": "transition",
        "modules": ["m3", "m2", "m1"],
        "control": "global",
        "waypoints": _waypoints({"m3": (POSE_A, POSE_C)}, 10.0, 4),
        "connect": {"modules": ["m3", "m2"], "connectors": ["C", "B"], "deflection_deg": 180},
        "release": {"modules": ["m3", "m1"], "connectors": ["D", "C"], "deflection_deg": 0},
    }
    plan["steps"] = [plan["steps"][0], step]
    return plan
