"""Write the hand-built plan of the paper's transition experiment (the golden plan).

Built from docs/model.md's worked arrangement, independently of the planner: dock of
M_P at the origin, dock of M_R at (2L, 0, 0) turned 180 deg about z; A of M_P on A of
M_R, M_C on C of M_P by its D. One transition step moves the three modules from their
start joint states to the arrangement's poses, interpolated in pose space with
waypoints no more than the motion model's ``max_step_rad`` apart and timed at the
SLG rate; then C of M_C connects to B of M_R at 180 deg and M_C releases M_P.

The start keeps A of M_P and of M_R at elevation 0 (their loop stays closed) and
holds the other connectors away from their final places.

Run from the repository root: ``.venv/bin/python tests/data/make_paper_transition_plan.py``.
"""

from __future__ import annotations

import json
import math
from pathlib import Path
from typing import Any

import numpy as np

from kinematics.constants import TABLE_I
from kinematics.module import interpolate_poses, pose_to_slg
from kinematics.motion import DEFAULT_MOTION
from topology.units import rad_to_deg

OUT = Path(__file__).with_name("paper_transition_plan.json")

#: Final poses (phi_A, phi_B, theta_B, phi_C, theta_C), deg, each with input D.
FINAL = {
    "M_P": [0.0, 11.6, -175.4, 33.8, 53.0],
    "M_R": [0.0, 33.8, -53.0, 42.4, 179.3],
    "M_C": [48.2, -19.3, -40.3, -30.0, 166.9],
}
#: Start poses: C of M_C folded up away from M_R, B of M_R lowered.
START = {
    "M_P": [0.0, 11.6, -175.4, 30.0, 60.0],
    "M_R": [0.0, 20.0, -60.0, 42.4, 179.3],
    "M_C": [40.0, -10.0, -50.0, 5.0, 150.0],
}


def _slg_deg(pose_deg: list[float]) -> list[float]:
    slg = pose_to_slg(np.radians(pose_deg))
    return [round(float(x), 9) for x in rad_to_deg(slg)]


def configuration(poses: dict[str, list[float]], *, transitioned: bool) -> dict[str, Any]:
    """The configuration document of the experiment before or after the transition."""
    two_l = 2 * TABLE_I.L_mm
    connections: list[dict[str, Any]] = [
        {"a": {"dock": "dock_P"}, "b": {"module": "M_P", "connector": "D"}, "deflection_deg": 0},
        {"a": {"dock": "dock_R"}, "b": {"module": "M_R", "connector": "D"}, "deflection_deg": 0},
        {
            "a": {"module": "M_P", "connector": "A"},
            "b": {"module": "M_R", "connector": "A"},
            "deflection_deg": 0,
        },
        {
            "a": {"module": "M_P", "connector": "C"},
            "b": {"module": "M_C", "connector": "D"},
            "deflection_deg": 0,
            "locked": not transitioned,
        },
    ]
    if transitioned:
        connections.append(
            {
                "a": {"module": "M_C", "connector": "C"},
                "b": {"module": "M_R", "connector": "B"},
                "deflection_deg": 180,
            }
        )
    return {
        "format": "modur-configuration",
        "version": 1,
        "name": "paper transition, " + ("goal" if transitioned else "start"),
        "docks": [
            {"id": "dock_P", "position_mm": [0.0, 0.0, 0.0]},
            {"id": "dock_R", "position_mm": [two_l, 0.0, 0.0], "x_axis": [-1.0, 0.0, 0.0]},
        ],
        "modules": [{"id": m, "slg_deg": _slg_deg(p)} for m, p in poses.items()],
        "connections": connections,
    }


def waypoints() -> list[dict[str, Any]]:
    """Pose-space waypoints from START to FINAL, timed at the motion model's SLG rate."""
    start = {m: np.radians(p) for m, p in START.items()}
    final = {m: np.radians(p) for m, p in FINAL.items()}
    motion = DEFAULT_MOTION
    # enough waypoints that no SLG changes by more than max_step_rad between two
    n = 2
    while True:
        path = {m: interpolate_poses(start[m], final[m], n) for m in start}
        slg = {m: pose_to_slg(path[m]) for m in path}
        step = max(float(np.max(np.abs(np.diff(s, axis=0)))) for s in slg.values())
        if step <= motion.max_step_rad:
            break
        n += 1
    out = []
    t = 0.0
    for k in range(n):
        if k:
            change = max(float(np.max(np.abs(slg[m][k] - slg[m][k - 1]))) for m in slg)
            t += change / motion.slg_rate_rad_s
        out.append(
            {
                "t_s": round(t, 6),
                "slg_deg": {m: [round(float(x), 9) for x in rad_to_deg(slg[m][k])] for m in slg},
            }
        )
    return out


def plan() -> dict[str, Any]:
    """The plan document."""
    return {
        "version": 1,
        "start": configuration(START, transitioned=False),
        "goal": configuration(FINAL, transitioned=True),
        "steps": [
            {
                "kind": "transition",
                "modules": ["M_C", "M_P", "M_R"],
                "connectors": [
                    {"module": "M_C", "connector": "C"},
                    {"module": "M_R", "connector": "B"},
                ],
                "control": "global",
                "waypoints": waypoints(),
                "connect": {
                    "modules": ["M_C", "M_R"],
                    "connectors": ["C", "B"],
                    "deflection_deg": 180,
                },
                "release": {
                    "modules": ["M_P", "M_C"],
                    "connectors": ["C", "D"],
                    "deflection_deg": 0,
                },
                "note": "hand-built from docs/model.md's worked arrangement",
            }
        ],
        "stats": {"source": "tests/data/make_paper_transition_plan.py"},
        "seed": None,
    }


def main() -> None:
    OUT.write_text(json.dumps(plan(), indent=1) + "\n", encoding="utf-8")
    print(f"wrote {OUT} ({math.ceil(OUT.stat().st_size / 1024)} KiB)")


if __name__ == "__main__":
    main()
