"""The paper's tracking experiment (Sec. V-A) on a simulated module.

Connector C follows a helix on the sphere: 50 evenly spaced goals on a spherical
spiral of two turns about the centre (phi, theta) = (30, 120) deg that ends at
(40, 160) deg (the paper gives the centre and one point; the spiral's turns are this
project's reading). A and B hold (phi_A = 25 deg, B at (10, 250) deg: every goal is a
valid pose, which a test checks). HAPID with global control drives the module to
each goal; the RMSE of C's position against the design is measured on the simulated
mechanism's actual pose (the paper's IMU) and on the pose derived from the six
sensors. Run with all six SLG motors and with SLG_BC's motor removed.
"""

from __future__ import annotations

import math
from collections.abc import Callable
from dataclasses import dataclass

import numpy as np
import numpy.typing as npt

from kinematics.module import pose_to_slg, pose_to_vectors, slg_to_pose

from .control import run_loop
from .hapid import DEFAULT_HAPID, HapidRun, HapidSettings
from .sim.fleet import SimModuleSpec, virtual_clients
from .sim.mechanics import ModuleMechanics
from .transport import VirtualClock

__all__ = ["HelixResult", "helix_goals", "run_helix"]

FloatArray = npt.NDArray[np.float64]
CENTRE_DEG = (30.0, 120.0)
THROUGH_DEG = (40.0, 160.0)
FIXED_DEG = (25.0, 10.0, 250.0)  # phi_A, phi_B, theta_B
GOALS = 50
TURNS = 2
BC = 3


def _unit(phi: FloatArray, theta: FloatArray) -> FloatArray:
    return np.stack([np.cos(phi) * np.cos(theta), np.cos(phi) * np.sin(theta), np.sin(phi)], -1)


def helix_goals(n: int = GOALS, turns: int = TURNS) -> FloatArray:
    """The n goal poses (n, 5) in rad: C on the spiral, A and B fixed."""
    c = _unit(*np.radians(CENTRE_DEG))
    p = _unit(*np.radians(THROUGH_DEG))
    rho_end = math.acos(float(np.clip(c @ p, -1.0, 1.0)))
    e1 = p - (c @ p) * c
    e1 /= np.linalg.norm(e1)
    e2 = np.cross(c, e1)
    t = np.arange(1, n + 1) / n
    psi = 2.0 * np.pi * turns * (t - 1.0)
    direction = np.cos(psi)[:, None] * e1 + np.sin(psi)[:, None] * e2
    points = np.cos(rho_end * t)[:, None] * c + np.sin(rho_end * t)[:, None] * direction
    phi_c = np.arcsin(np.clip(points[:, 2], -1.0, 1.0))
    theta_c = np.mod(np.arctan2(points[:, 1], points[:, 0]), 2.0 * np.pi)
    fixed = np.radians(FIXED_DEG)
    return np.column_stack([np.tile(fixed, (n, 1)), phi_c, theta_c])


@dataclass(frozen=True)
class HelixResult:
    redundant: bool
    goals_rad: FloatArray  # (n, 5)
    actual_c: FloatArray  # (n, 3) unit vectors of C, the mechanism's truth
    sensed_c: FloatArray  # (n, 3) from the sensors' least-squares pose
    rmse_actual_deg: float
    rmse_sensed_deg: float
    duration_s: float

    def to_json(self) -> dict[str, object]:
        return {
            "redundant": self.redundant,
            "goals": len(self.goals_rad),
            "rmse_deg": round(self.rmse_actual_deg, 4),
            "rmse_sensor_deg": round(self.rmse_sensed_deg, 4),
            "duration_s": round(self.duration_s, 2),
        }


def _angles_deg(a: FloatArray, b: FloatArray) -> FloatArray:
    return np.degrees(np.arccos(np.clip(np.sum(a * b, axis=-1), -1.0, 1.0)))


def run_helix(
    *,
    redundant: bool = True,
    seed: int = 0,
    settings: HapidSettings = DEFAULT_HAPID,
    on_goal: Callable[[int], None] | None = None,
) -> HelixResult:
    """Track the helix on an in-process simulated module (virtual time)."""
    goals = helix_goals()
    start_pose = goals[0].copy()
    start_pose[3:] = np.radians(CENTRE_DEG)
    start_slg = np.asarray(pose_to_slg(start_pose), dtype=float)
    clock = VirtualClock()
    spec = SimModuleSpec("helix", start_slg, removed=frozenset() if redundant else frozenset({BC}))
    clients, engines = virtual_clients([spec], clock, seed=seed, reference={"helix": start_slg})
    client, mechanics = clients["helix"], engines["helix"].mechanics
    assert isinstance(mechanics, ModuleMechanics)
    actual, sensed = [], []
    t0 = clock.now()
    for k, goal in enumerate(goals):
        reading = client.read()
        run = HapidRun(
            "helix",
            reading.slg_rad,
            np.asarray(pose_to_slg(goal), dtype=float),
            fitted=client.fitted[:6],
            settings=settings,
        )
        final = run_loop(clients, {"helix": run}, clock=clock, tick_s=settings.tick_s)
        actual.append(pose_to_vectors(mechanics.pose)[2])
        pose, _ = slg_to_pose(final["helix"])
        sensed.append(pose_to_vectors(pose)[2])
        if on_goal is not None:
            on_goal(k)
    design = pose_to_vectors(goals)[:, 2]
    actual_c, sensed_c = np.asarray(actual), np.asarray(sensed)
    rmse_a = float(np.sqrt(np.mean(_angles_deg(actual_c, design) ** 2)))
    rmse_s = float(np.sqrt(np.mean(_angles_deg(sensed_c, design) ** 2)))
    return HelixResult(redundant, goals, actual_c, sensed_c, rmse_a, rmse_s, clock.now() - t0)
