"""Write the hand-built plan of the paper's transition experiment (the golden plan).

Built from docs/model.md's worked arrangement, independently of the planner: dock of
M_P at the origin, dock of M_R at (2L, 0, 0) turned 180 deg about z; A of M_P on A of
M_R, M_C on C of M_P by its D. One transition step moves the three modules from their
start joint states to the arrangement's poses, interpolated in pose space with
waypoints no more than the motion model's ``max_step_rad`` apart and timed at the
SLG rate; then C of M_C connects to B of M_R at 180 deg and M_C releases M_P.

Start and goal are the examples' ``examples/paper_transition/start.json`` and
``goal.json`` (the arrangement refined so that the loop closes exactly).

Run from the repository root: ``.venv/bin/python tests/data/make_paper_transition_plan.py``.
"""

from __future__ import annotations

import itertools
import json
import math
from pathlib import Path
from typing import Any

import numpy as np

from kinematics.module import interpolate_poses, pose_to_slg, slg_to_pose
from kinematics.motion import DEFAULT_MOTION
from topology.units import rad_to_deg

OUT = Path(__file__).with_name("paper_transition_plan.json")

EXAMPLE = Path(__file__).resolve().parents[2] / "examples" / "paper_transition"


def _load(name: str) -> dict[str, Any]:
    data: dict[str, Any] = json.loads((EXAMPLE / name).read_text(encoding="utf-8"))
    return data


def _poses(doc: dict[str, Any]) -> dict[str, list[float]]:
    """Pose parameters (deg) of every module relative to connector D (its input
    before the transition), from the document's SLG angles."""
    out = {}
    for m in doc["modules"]:
        pose, _ = slg_to_pose(np.radians(m["slg_deg"]), "D")
        out[m["id"]] = [float(x) for x in rad_to_deg(pose)]
    return out


#: The example start and goal (M_C on M_P; M_C on M_R, released from M_P).
START_DOC, GOAL_DOC = _load("start.json"), _load("goal.json")
START, FINAL = _poses(START_DOC), _poses(GOAL_DOC)


def _leg(start: dict[str, Any], final: dict[str, Any]) -> dict[str, np.ndarray]:
    """SLG angles (n, 6) per module along one pose-space leg, n just large enough."""
    n = 2
    while True:
        slg = {m: pose_to_slg(interpolate_poses(start[m], final[m], n)) for m in start}
        step = max(float(np.max(np.abs(np.diff(s, axis=0)))) for s in slg.values())
        if step <= DEFAULT_MOTION.max_step_rad:
            return slg
        n += 1


def _peak_change(slg0: np.ndarray, slg1: np.ndarray, sub: int = 16) -> float:
    """The SLG change a segment needs, measured at its fastest: between two waypoints
    the pose moves linearly, the SLG angles do not, so the endpoints understate it."""
    p0, _ = slg_to_pose(slg0)
    p1, _ = slg_to_pose(slg1)
    fine = pose_to_slg(interpolate_poses(p0, p1, sub + 1))
    return float(np.max(np.abs(np.diff(fine, axis=0)))) * sub


def waypoints(
    *via: dict[str, list[float]], final: dict[str, list[float]] | None = None
) -> list[dict[str, Any]]:
    """Pose-space waypoints from START through ``via`` to FINAL (poses in deg, each
    dict naming every module), timed at the motion model's SLG rate; no SLG changes by
    more than the motion model's ``max_step_rad`` between two."""
    legs = [START, *via, FINAL if final is None else final]
    slg: dict[str, np.ndarray] = {}
    for a, b in itertools.pairwise(legs):
        part = _leg(
            {m: np.radians(p) for m, p in a.items()}, {m: np.radians(p) for m, p in b.items()}
        )
        slg = {m: part[m] if m not in slg else np.vstack([slg[m], part[m][1:]]) for m in part}
    n = len(next(iter(slg.values())))
    motion = DEFAULT_MOTION
    out = []
    t = 0.0
    for k in range(n):
        if k:
            t += max(_peak_change(slg[m][k - 1], slg[m][k]) for m in slg) / motion.slg_rate_rad_s
        out.append(
            {
                "t_s": round(t, 6),
                "slg_deg": {m: [round(float(x), 9) for x in rad_to_deg(slg[m][k])] for m in slg},
            }
        )
    return out


def plan(
    *via: dict[str, list[float]], final: dict[str, list[float]] | None = None
) -> dict[str, Any]:
    """The plan document (``via``: poses to pass through; ``final``: other end poses
    than the goal's; see :func:`waypoints`)."""
    return {
        "version": 1,
        "start": START_DOC,
        "goal": GOAL_DOC,
        "steps": [
            {
                "kind": "transition",
                "modules": ["M_C", "M_P", "M_R"],
                "connectors": [
                    {"module": "M_C", "connector": "C"},
                    {"module": "M_R", "connector": "B"},
                ],
                "control": "global",
                "waypoints": waypoints(*via, final=final),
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
