"""Workspace tables and the paper's two conditions as fast necessary tests.

:func:`workspace_table` samples valid poses (seeded, in memory, cached per set of
limits) and marks, for each role A, B, C, the cells of a (phi, theta) grid over the
sphere that the role's connector reaches in {O} (D the input at -z). The grid is
``cell_rad`` square in (phi, theta); a marked cell is dilated by one cell, so a
direction is rejected only when it lies clearly outside: the tests stay necessary.

* :func:`condition_1` (rotation): every connector that carries a subtree and changes
  direction keeps a target direction inside its role's workspace.
* :func:`condition_2` (transition, generalised as in docs/model.md): with the centres
  of M_P and M_R held, M_C's centre must lie on the circle 2L from both; the angle at
  M_C between its input and the new connector must be one its role reaches, and
  some point of the circle must be reached by M_P's output connector and by M_R's
  target connector within their workspaces.

Directions are unit vectors (..., 3) in the module frame {O}.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from functools import cache

import numpy as np
import numpy.typing as npt

from kinematics._types import BoolArray, FloatArray
from kinematics.constants import TABLE_I
from kinematics.constraints import DEFAULT_LIMITS, ConstraintLimits, valid_poses
from kinematics.module import pose_to_vectors
from kinematics.workspace import pose_box

__all__ = ["WorkspaceTable", "condition_1", "condition_2", "workspace_table"]

_ROLES = ("A", "B", "C")


@dataclass(frozen=True, eq=False)
class WorkspaceTable:
    """Reachable directions per role on a (phi, theta) grid.

    Attributes:
        cell_rad: grid step in phi and theta.
        reach: role -> (n_phi, n_theta) booleans (dilated by one cell).
        raw: role -> the same before dilation (for workspace fractions).
        phi_range: role -> (lowest, highest) elevation seen, in rad.
    """

    cell_rad: float
    reach: dict[str, BoolArray]
    raw: dict[str, BoolArray]
    phi_range: dict[str, tuple[float, float]]

    def _cells(self, directions: FloatArray) -> tuple[npt.NDArray[np.intp], npt.NDArray[np.intp]]:
        d = np.asarray(directions, dtype=np.float64)
        phi = np.arcsin(np.clip(d[..., 2], -1.0, 1.0))
        theta = np.mod(np.arctan2(d[..., 1], d[..., 0]), 2 * math.pi)
        n_phi, n_theta = round(math.pi / self.cell_rad), round(2 * math.pi / self.cell_rad)
        i = np.clip(((phi + math.pi / 2) / self.cell_rad).astype(np.intp), 0, n_phi - 1)
        j = np.clip((theta / self.cell_rad).astype(np.intp), 0, n_theta - 1)
        return i, j

    def contains(self, role: str, directions: npt.ArrayLike) -> BoolArray:
        """Whether role ``role``'s connector can point along ``directions`` (..., 3)."""
        i, j = self._cells(np.asarray(directions, dtype=np.float64))
        return self.reach[role][i, j]

    def elevation_ok(self, role: str, phi_rad: float, *, tol_rad: float | None = None) -> bool:
        """Whether some valid pose puts role ``role`` at elevation ``phi_rad``."""
        lo, hi = self.phi_range[role]
        tol = self.cell_rad if tol_rad is None else tol_rad
        return lo - tol <= phi_rad <= hi + tol

    def fraction(self, role: str) -> float:
        """Area fraction of the sphere the role reaches (undilated cells)."""
        n_phi, _ = self.raw[role].shape
        centres = -math.pi / 2 + (np.arange(n_phi) + 0.5) * self.cell_rad
        weight = np.cos(centres)[:, None] * np.ones_like(self.raw[role], dtype=float)
        return float(np.sum(weight * self.raw[role]) / np.sum(weight))


@cache
def workspace_table(
    limits: ConstraintLimits = DEFAULT_LIMITS,
    *,
    cell_rad: float = math.radians(3.0),
    samples: int = 300_000,
    seed: int = 0,
) -> WorkspaceTable:
    """The workspace table for ``limits`` (computed once per argument set, ~0.2 s)."""
    rng = np.random.default_rng(seed)
    lo, hi = pose_box()  # Table I's box, whatever ``limits`` tighten
    poses = rng.uniform(lo, hi, (samples, 5))
    poses = poses[valid_poses(poses, limits)]
    vectors = pose_to_vectors(poses)
    n_phi, n_theta = round(math.pi / cell_rad), round(2 * math.pi / cell_rad)
    empty = np.zeros((n_phi, n_theta), dtype=bool)
    table = WorkspaceTable(cell_rad, {}, {}, {})
    for k, role in enumerate(_ROLES):
        i, j = table._cells(vectors[:, k])
        raw = empty.copy()
        raw[i, j] = True
        table.raw[role] = raw
        table.reach[role] = _dilate(raw)
        phi = np.arcsin(np.clip(vectors[:, k, 2], -1.0, 1.0))
        table.phi_range[role] = (float(phi.min()), float(phi.max()))
    return table


def _dilate(cells: BoolArray) -> BoolArray:
    out = cells.copy()
    out[1:] |= cells[:-1]
    out[:-1] |= cells[1:]
    grown = out.copy()
    out |= np.roll(grown, 1, axis=1) | np.roll(grown, -1, axis=1)
    return out


def condition_1(
    table: WorkspaceTable, roles: list[str], directions_to: npt.ArrayLike
) -> list[bool]:
    """Condition 1 per connector: its target direction (in {O}) lies in its workspace."""
    d = np.asarray(directions_to, dtype=np.float64).reshape(-1, 3)
    return [bool(table.contains(r, d[k])) for k, r in enumerate(roles)]


def _circle(p: FloatArray, r: FloatArray, radius_mm: float, count: int) -> FloatArray | None:
    """Points (count, 3) at ``radius_mm`` from both ``p`` and ``r``, or None."""
    axis = r - p
    d = float(np.linalg.norm(axis))
    if d < 1e-9 or d > 2 * radius_mm:
        return None
    axis /= d
    helper = np.array([1.0, 0.0, 0.0]) if abs(axis[0]) < 0.9 else np.array([0.0, 1.0, 0.0])
    u = np.cross(axis, helper)
    u /= np.linalg.norm(u)
    v = np.cross(axis, u)
    rho = math.sqrt(max(radius_mm**2 - (d / 2) ** 2, 0.0))
    ang = np.linspace(0.0, 2 * math.pi, count, endpoint=False)
    return p + (d / 2) * axis + rho * (np.cos(ang)[:, None] * u + np.sin(ang)[:, None] * v)


def condition_2(
    table: WorkspaceTable,
    *,
    mover_role: str,
    parent_T: FloatArray,
    parent_role: str,
    target_T: FloatArray,
    target_role: str,
    centre_mm: float = 2 * TABLE_I.L_mm,
    samples: int = 72,
) -> bool:
    """The generalised condition 2, with M_P's and M_R's centre frames held.

    Args:
        mover_role: role of M_C's new connector relative to its input.
        parent_T, target_T: (4, 4) world centre frames {O} of M_P and M_R.
        parent_role: role (relative to M_P's input) of the connector carrying M_C.
        target_role: role of M_R's connector to be mated.
        centre_mm: the distance between connected centres (2 L).
        samples: points tried on the circle of possible centres of M_C.

    Returns:
        False when the transition is impossible with these centres held.
    """
    p, r = parent_T[:3, 3], target_T[:3, 3]
    circle = _circle(p, r, centre_mm, samples)
    if circle is None:
        return False
    d = float(np.linalg.norm(r - p))
    # angle at M_C between its input (towards M_P) and the new connector (towards M_R)
    delta_c = 2.0 * math.asin(min(1.0, d / (2 * centre_mm)))
    if not table.elevation_ok(mover_role, delta_c - math.pi / 2):
        return False
    dir_p = (circle - p) / centre_mm @ parent_T[:3, :3]  # in M_P's frame
    dir_r = (circle - r) / centre_mm @ target_T[:3, :3]
    ok = table.contains(parent_role, dir_p) & table.contains(target_role, dir_r)
    return bool(np.any(ok))
