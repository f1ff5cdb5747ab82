"""Measured values behind a failed module constraint, for the replay report.

A second computation of the constraints on purpose: the judge is
:func:`kinematics.constraints.violation_mask`; these are the numbers a person reads.

:func:`kinematics.constraints.check_poses` says which constraint fails; this module
says by how much and where (which SLG, connector or pair of arcs), for one module at
one sample. All functions take the physical connector vectors (4, 3) of one module.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from kinematics._types import FloatArray
from kinematics.constants import CONNECTORS, SLG_NAMES
from kinematics.constraints import ConstraintLimits
from kinematics.module import vectors_to_slg

__all__ = ["PRIORITY", "ConstraintMeasure", "measure_constraint"]

#: Order in which a module's failing constraints are reported: the most specific
#: first (crossing arcs also open a gap of 180 deg, so clearance fails with them).
PRIORITY = ("edge_range", "crossing", "handedness", "clearance")

_OPPOSITE = (("AB", "CD"), ("AC", "BD"), ("AD", "BC"))


@dataclass(frozen=True)
class ConstraintMeasure:
    """What failed: the measured value against its limit, and where."""

    measured: float
    limit: float
    unit: str
    """``"rad"`` or ``""`` (a dimensionless determinant)."""
    connector: str | None = None
    slg: str | None = None
    detail: str = ""


def measure_constraint(name: str, v: FloatArray, limits: ConstraintLimits) -> ConstraintMeasure:
    """The measure of constraint ``name`` for physical connector vectors ``v`` (4, 3)."""
    if name == "edge_range":
        return _edge_range(v, limits)
    if name == "clearance":
        return _clearance(v, limits)
    if name == "crossing":
        return _crossing(v)
    if name == "handedness":
        det = float(np.linalg.det(np.stack([v[1] - v[0], v[2] - v[0], v[3] - v[0]])))
        return ConstraintMeasure(det, 0.0, "", detail="det[B-A, C-A, D-A] must be > 0 (eq. 5)")
    raise ValueError(f"unknown constraint {name!r}")


def _edge_range(v: FloatArray, limits: ConstraintLimits) -> ConstraintMeasure:
    delta = vectors_to_slg(v)
    below = limits.delta_min_rad - delta
    above = delta - limits.delta_max_rad
    k = int(np.argmax(np.maximum(below, above)))
    limit = limits.delta_min_rad if below[k] > above[k] else limits.delta_max_rad
    return ConstraintMeasure(float(delta[k]), limit, "rad", slg=SLG_NAMES[k])


def _arm_angles(v: FloatArray, p: int) -> tuple[list[int], FloatArray]:
    """Azimuths of the three SLG arms about connector ``p``, sorted, with their owners."""
    others = [q for q in range(4) if q != p]
    axis = v[p]
    t = v[others] - (v[others] @ axis)[:, None] * axis
    t /= np.maximum(np.linalg.norm(t, axis=-1, keepdims=True), 1e-300)
    u = t[0]
    w = np.cross(axis, u)
    ang = np.mod(np.arctan2(t @ w, t @ u), 2 * math.pi)
    order = np.argsort(ang)
    return [others[k] for k in order], ang[order]


def _clearance(v: FloatArray, limits: ConstraintLimits) -> ConstraintMeasure:
    worst: ConstraintMeasure | None = None
    worst_excess = -math.inf
    for p in range(4):
        _, ang = _arm_angles(v, p)
        gaps = np.diff(np.append(ang, ang[0] + 2 * math.pi))
        excess = limits.gap_min_rad - float(gaps.min())
        if excess > worst_excess:
            worst_excess = excess
            worst = ConstraintMeasure(
                float(gaps.min()),
                limits.gap_min_rad,
                "rad",
                connector=CONNECTORS[p],
                detail="smallest gap between the SLG arms at the connector",
            )
        if limits.require_centre_inside:
            excess = float(gaps.max()) - math.pi
            if excess >= worst_excess:
                worst_excess = excess
                worst = ConstraintMeasure(
                    float(gaps.max()),
                    math.pi,
                    "rad",
                    connector=CONNECTORS[p],
                    detail="largest gap between the SLG arms must stay below 180 deg "
                    "(centre inside the tetrahedron)",
                )
    assert worst is not None
    return worst


def _crossing(v: FloatArray) -> ConstraintMeasure:
    index = {c: i for i, c in enumerate(CONNECTORS)}
    best = ConstraintMeasure(0.0, 0.0, "rad", detail="no crossing arcs")
    for first, second in _OPPOSITE:
        a, b = v[index[first[0]]], v[index[first[1]]]
        c, d = v[index[second[0]]], v[index[second[1]]]
        n1, n2 = np.cross(a, b), np.cross(c, d)
        n1 /= max(float(np.linalg.norm(n1)), 1e-300)
        n2 /= max(float(np.linalg.norm(n2)), 1e-300)
        sides = np.array([n1 @ c, n1 @ d, n2 @ a, n2 @ b])
        if sides[0] * sides[1] < 0 and sides[2] * sides[3] < 0:
            # depth: how far the nearest endpoint lies beyond the other great circle
            depth = float(np.min(np.arcsin(np.clip(np.abs(sides), 0.0, 1.0))))
            if depth > best.measured:
                best = ConstraintMeasure(
                    depth,
                    0.0,
                    "rad",
                    slg=f"{first}/{second}",
                    detail="opposite arcs intersect; measured: how far the nearest end "
                    "lies across the other arc's great circle",
                )
    return best
