"""The simulated module's mechanics: SLG drives, compliance, gravity sag, hooks.

docs/simulated-device.md is the specification; the numbers below are its defaults.
Computation only (numpy and the kinematics core), no clock; the defaults are read once
from ``model_params.json``, the table the firmware harness is generated from too.
"""

from __future__ import annotations

import json
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np
import numpy.typing as npt

from kinematics.constants import SLG_PAIRS, TABLE_I
from kinematics.module import pose_to_slg, slg_to_pose
from topology.units import deg_to_rad

__all__ = ["MODEL_PARAMS_PATH", "REGULAR_SLG_RAD", "MechanicsParams", "ModuleMechanics"]

FloatArray = npt.NDArray[np.float64]
REGULAR_SLG_RAD = float(np.arccos(-1.0 / 3.0))
_SLG_MIN_RAD = TABLE_I.delta_min_rad
_SLG_MAX_RAD = TABLE_I.delta_max_rad
_JAC_STEP_RAD = 1e-6
_SETTLE_PERIOD_S = 0.020


_I = np.array([i for i, _ in SLG_PAIRS])
_J = np.array([j for _, j in SLG_PAIRS])


def fast_vectors(poses: FloatArray) -> FloatArray:
    """``pose_to_vectors`` for a small (n, 5) batch, without its input checks.

    The equilibrium solve calls it every tick; a test checks it against the core.
    """
    phi_a, phi_b, theta_b, phi_c, theta_c = poses.T
    out = np.zeros((poses.shape[0], 4, 3))
    out[:, 0, 0] = np.cos(phi_a)
    out[:, 0, 2] = np.sin(phi_a)
    for k, phi, theta in ((1, phi_b, theta_b), (2, phi_c, theta_c)):
        out[:, k, 0] = np.cos(phi) * np.cos(theta)
        out[:, k, 1] = np.cos(phi) * np.sin(theta)
        out[:, k, 2] = np.sin(phi)
    out[:, 3, 2] = -1.0
    return out


MODEL_PARAMS_PATH = Path(__file__).with_name("model_params.json")
"""The one table of the simulated module's defaults: this model reads it, and the
firmware harness is compiled from it (``firmware/tools/gen_model_params.py``)."""
_TABLE: dict[str, Any] = json.loads(MODEL_PARAMS_PATH.read_text(encoding="utf-8"))


def _default_mounting_error() -> FloatArray:
    return deg_to_rad(np.array(_TABLE["mounting_error_deg"], dtype=float))


@dataclass(frozen=True)
class MechanicsParams:
    """Parameters of the model (docs/simulated-device.md, "Defaults in one table");
    the defaults are :data:`MODEL_PARAMS_PATH`'s."""

    slg_rate_rad_s: float = deg_to_rad(float(_TABLE["slg_rate_deg_s"]))
    stall_conflict_rad: float = deg_to_rad(float(_TABLE["stall_conflict_deg"]))
    gravity_weight: float = float(_TABLE["gravity_weight"])
    gravity_dir: tuple[float, float, float] = tuple(_TABLE["gravity_dir"])
    mounting_error_rad: FloatArray = field(default_factory=_default_mounting_error)
    hook_lock_s: float = float(_TABLE["hook_lock_s"])
    hook_release_s: float = float(_TABLE["hook_release_s"])
    noise_lsb: float = float(_TABLE["noise_lsb"])
    """Standard deviation of the sensor noise (AS5600 counts)."""
    sensor_offset_rad: float = deg_to_rad(float(_TABLE["sensor_offset_deg"]))
    """The sensors' nominal offset (2 alpha of Table I)."""

    @property
    def offsets_rad(self) -> FloatArray:
        """True sensor offsets o[i] = 2 alpha + u[i] (rad)."""
        return self.sensor_offset_rad + np.asarray(self.mounting_error_rad, dtype=float)


class ModuleMechanics:
    """One module's drive angles ``s`` (6,), actual pose ``pose`` (5,) and hooks (4,).

    Args:
        start_slg_rad: initial drive angles (rad, SLG order AB..CD).
        params: model parameters.
        locked: connectors (0..3) whose hook starts locked.
    """

    def __init__(
        self,
        start_slg_rad: npt.ArrayLike | None = None,
        params: MechanicsParams | None = None,
        locked: frozenset[int] = frozenset(),
    ) -> None:
        self.params = params or MechanicsParams()
        start = np.full(6, REGULAR_SLG_RAD) if start_slg_rad is None else start_slg_rad
        self.s = np.clip(np.asarray(start, dtype=float).copy(), _SLG_MIN_RAD, _SLG_MAX_RAD)
        self.removed: frozenset[int] = frozenset()
        self.hooks = np.array([1.0 if j in locked else 0.0 for j in range(4)])
        self.pose, _ = slg_to_pose(self.s)
        self.pose = np.asarray(self.pose, dtype=float)
        self._gravity = np.asarray(self.params.gravity_dir, dtype=float)
        self._dirty = False
        self._since_settle_s = 0.0
        self._actual_slg = np.asarray(pose_to_slg(self.pose), dtype=float)
        self.settle()

    # ------------------------------------------------------------ interface
    def set_removed(self, removed: frozenset[int]) -> None:
        self.removed = frozenset(removed)
        self.settle()

    def step(self, dt_s: float, directions: list[int]) -> None:
        """Advance ``dt_s`` with motor i energised in ``directions[i]`` (-1, 0, +1)."""
        moved = False
        conflict = self.s - self._actual_slg  # the last equilibrium's, <= 20 ms old
        for i in range(6):
            d = directions[i]
            if not d or i in self.removed or d * conflict[i] >= self.params.stall_conflict_rad:
                continue
            new = min(
                max(self.s[i] + d * self.params.slg_rate_rad_s * dt_s, _SLG_MIN_RAD), _SLG_MAX_RAD
            )
            moved |= new != self.s[i]
            self.s[i] = new
        for j in range(4):
            d = directions[6 + j]
            if d > 0:
                self.hooks[j] = min(1.0, self.hooks[j] + dt_s / self.params.hook_lock_s)
            elif d < 0:
                self.hooks[j] = max(0.0, self.hooks[j] - dt_s / self.params.hook_release_s)
        if moved:
            self._dirty = True
            self._since_settle_s += dt_s
            if self._since_settle_s >= _SETTLE_PERIOD_S - 1e-9:
                self.settle()

    def sensed_rad(self) -> FloatArray:
        """delta_s per SLG before noise: drive angle (or actual, if free) minus offset."""
        angle = self.s.copy()
        actual = self.slg()
        for i in self.removed:
            angle[i] = actual[i]
        return np.asarray(angle - self.params.offsets_rad, dtype=float)

    def slg(self) -> FloatArray:
        """The actual six SLG angles of the equilibrium pose (rad)."""
        if self._dirty:
            self.settle()
        return self._actual_slg.copy()

    def unfold_error_rad(self) -> FloatArray:
        """delta_i(p) - s[i] per SLG (0 for a free SLG)."""
        error = self.slg() - self.s
        for i in self.removed:
            error[i] = 0.0
        return np.asarray(error, dtype=float)

    # ---------------------------------------------------------- equilibrium
    def _weights(self) -> FloatArray:
        return np.array([0.0 if i in self.removed else 1.0 for i in range(6)])

    def _energy_terms(self, poses: FloatArray) -> tuple[FloatArray, FloatArray]:
        """Residuals delta(p) - s (n, 6) and gravity heights G(p) (n,) for a batch."""
        vectors = fast_vectors(poses)  # (n, 4, 3): A, B, C, D
        cosines = np.einsum("nkc,nkc->nk", vectors[:, _I], vectors[:, _J])
        slg = np.arccos(np.clip(cosines, -1.0, 1.0))
        heights = -(vectors[:, :3, :] @ self._gravity).sum(axis=1)
        return slg - self.s, heights

    def settle(self, *, max_iter: int = 8) -> None:
        """Move ``pose`` to the minimum of E (docs/simulated-device.md, "Compliance")."""
        self._dirty = False
        self._since_settle_s = 0.0
        w = self._weights()
        c_g = self.params.gravity_weight
        eye = np.eye(5)
        for _ in range(max_iter):
            batch = np.vstack([self.pose, self.pose + _JAC_STEP_RAD * eye])
            r_all, g_all = self._energy_terms(batch)
            r = r_all[0]
            jac = (r_all[1:] - r).T / _JAC_STEP_RAD  # (6, 5)
            dg = (g_all[1:] - g_all[0]) / _JAC_STEP_RAD  # (5,)
            grad = 2.0 * jac.T @ (w * r) + c_g * dg
            hess = 2.0 * jac.T @ (w[:, None] * jac) + 1e-6 * eye
            step = np.linalg.solve(hess, grad)
            self.pose = self.pose - step
            if float(np.max(np.abs(step))) < 1e-6:
                break
        self._actual_slg = np.asarray(pose_to_slg(self.pose), dtype=float)
