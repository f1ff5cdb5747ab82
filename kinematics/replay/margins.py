"""How far a replayed step stays from failing: the margins behind its verdict.

A step that is ``ok`` may pass by a hair. Over every sample of a step (or the start
state) :func:`step_margins` finds:

* ``bodies``: the smallest gap between the bodies of two modules (mm, which modules
  and elements), and ``base``: the lowest body above the base plane (mm), both with
  the collision test's body model and exemptions (:mod:`kinematics.clearance`);
* per module constraint the smallest distance to its limit, from the constraint
  margin kernel the planner's inverse kinematics also uses
  (:mod:`kinematics.constraint_margins`, one formula per constraint): ``edge_range``
  (rad, to ``delta_min`` or ``delta_max``), ``clearance`` (rad, the arm gap above
  ``gap_min`` or, centre inside, the largest gap below 180 deg), ``handedness``
  (``det[B - A, C - A, D - A]``, dimensionless: no angle measures it);
* ``slg_rate``: the fastest SLG between two samples (rad/s) against the motion
  model's rate.

Margins are measured to the nominal limits; the verdicts allow the tolerances of
:class:`~kinematics.constraints.ConstraintLimits` and the body model, so a margin
may be slightly negative in a valid step. ``crossing`` has no margin of its own: with
the centre inside (the default) arcs about to cross open a 180 deg gap first, which
``clearance`` measures.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass
from typing import Any

import numpy as np

from kinematics._types import FloatArray
from kinematics.assembly import forward_kinematics
from kinematics.clearance import smallest_gaps
from kinematics.collision_body import BodyModel
from kinematics.constants import CONNECTORS, SLG_NAMES
from kinematics.constraint_margins import (
    ARM_CONNECTOR,
    ARM_GAPS,
    CENTRE_INSIDE,
    EDGE_RANGE,
    EDGES,
    HANDEDNESS,
    pose_margins,
)
from kinematics.constraints import ConstraintLimits
from kinematics.module import role_permutation
from kinematics.motion import MotionModel
from topology.configuration import Configuration, Topology
from topology.units import rad_to_deg

__all__ = ["Margin", "StepMargins", "step_margins"]


@dataclass(frozen=True, kw_only=True)
class Margin:
    """The smallest margin of one kind over a step (or the largest rate) and where."""

    value: float
    """mm, rad, rad/s or dimensionless (``unit``)."""
    unit: str
    t_s: float
    module: str
    where: str | None = None
    """The element, connector or SLG of ``module``."""
    other: str | None = None
    other_where: str | None = None
    bound: str | None = None
    """Which limit: ``delta_min``, ``delta_max``, ``gap_min``, ``centre_inside``."""
    limit: float | None = None

    def to_json(self, key: str, limit_key: str = "limit") -> dict[str, Any]:
        """``{key: value, "t_s", "module", "where"?, ..., limit_key?}``, degrees."""
        angular = self.unit in ("rad", "rad/s")

        def number(x: float) -> float:
            return round(rad_to_deg(x) if angular else x, 4) + 0.0  # no "-0.0"

        out: dict[str, Any] = {key: number(self.value), "t_s": round(self.t_s, 6)}
        out["module"] = self.module
        for name in ("where", "other", "other_where", "bound"):
            value = getattr(self, name)
            if value is not None:
                out[name] = value
        if self.limit is not None:
            out[limit_key] = number(self.limit)
        return out


@dataclass(frozen=True)
class StepMargins:
    """The margins of one step; None where there is nothing to measure."""

    bodies: Margin | None = None
    base: Margin | None = None
    constraints: tuple[tuple[str, Margin], ...] = ()
    slg_rate: Margin | None = None

    def constraint(self, name: str) -> Margin | None:
        return dict(self.constraints).get(name)

    def summary(self) -> str:
        """One line for people: the nearest bodies, each constraint, the fastest SLG."""
        parts = []
        if self.bodies is not None:
            b = self.bodies
            parts.append(
                f"bodies {b.value:.1f} mm ({b.module} {b.where} / {b.other} {b.other_where})"
            )
        if self.base is not None:
            parts.append(f"base {self.base.value:.1f} mm ({self.base.module})")
        for name, m in self.constraints:
            value = f"{rad_to_deg(m.value):.2f} deg" if m.unit == "rad" else f"{m.value:.3f}"
            where = ".".join(x for x in (m.module, m.where) if x)
            parts.append(f"{name} {value} ({where})")
        r = self.slg_rate
        if r is not None and r.limit is not None:
            parts.append(
                f"SLG rate {rad_to_deg(r.value):.1f}/{rad_to_deg(r.limit):.0f} deg/s "
                f"({r.module}.{r.where})"
            )
        return "; ".join(parts)

    def to_json(self) -> dict[str, Any]:
        """Degrees, mm, deg/s: ``{"bodies": {"gap_mm", ...}, "base": {"gap_mm", ...},
        "constraints": {"edge_range": {"margin_deg", ...}, ..., "handedness":
        {"margin", ...}}, "slg_rate": {"peak_deg_s", "limit_deg_s", ...}}``."""
        constraints = {
            name: m.to_json("margin_deg" if m.unit == "rad" else "margin")
            for name, m in self.constraints
        }
        return {
            "bodies": None if self.bodies is None else self.bodies.to_json("gap_mm"),
            "base": None if self.base is None else self.base.to_json("gap_mm"),
            "constraints": constraints,
            "slg_rate": None
            if self.slg_rate is None
            else self.slg_rate.to_json("peak_deg_s", "limit_deg_s"),
        }


def step_margins(
    topology: Topology,
    times_s: FloatArray,
    poses: FloatArray,
    slg_rad: FloatArray,
    *,
    limits: ConstraintLimits,
    motion: MotionModel,
    body: BodyModel,
    collision_topology: Topology | None = None,
) -> StepMargins:
    """Margins over S samples: ``poses`` (S, N, 5), ``slg_rad`` (S, N, 6).

    ``collision_topology``: the topology whose mated faces are exempt from each other
    (the step's, with the faces about to be mated); default ``topology``.
    """
    ids = topology.module_ids
    reached = np.all(np.isfinite(poses), axis=-1)  # (S, N)
    bodies = base = None
    if not topology.unlinked_modules and len(times_s):
        bodies, base = _body_margins(collision_topology or topology, times_s, poses, body)
    constraints = _constraint_margins(topology, times_s, poses, reached, limits)
    rate = None
    if len(times_s) >= 2:
        change = np.abs(np.diff(slg_rad, axis=0))
        dt = np.diff(times_s)[:, None, None]
        with np.errstate(divide="ignore", invalid="ignore"):
            speed = np.where(change > 1e-12, change / dt, 0.0)
        speed = np.nan_to_num(speed, nan=0.0, posinf=np.inf)
        s, i, k = np.unravel_index(int(np.argmax(speed)), speed.shape)
        rate = Margin(
            value=float(speed[s, i, k]),
            unit="rad/s",
            t_s=float(times_s[s + 1]),
            module=ids[i],
            where=SLG_NAMES[k],
            limit=motion.slg_rate_rad_s,
        )
    return StepMargins(bodies, base, constraints, rate)


def _body_margins(
    topology: Topology, times_s: FloatArray, poses: FloatArray, body: BodyModel
) -> tuple[Margin | None, Margin]:
    cfg = Configuration(topology, np.zeros((len(topology.module_ids), 6)))
    gaps = smallest_gaps(forward_kinematics(cfg, poses_rad=poses), body=body)
    ids, names = topology.module_ids, body.element_names
    k = int(np.argmin(gaps.base_mm))
    base = Margin(
        value=float(gaps.base_mm[k]),
        unit="mm",
        t_s=float(times_s[k]),
        module=ids[int(gaps.base_module[k])],
        where=names[int(gaps.base_element[k])],
        other="base",
    )
    s = int(np.argmin(gaps.pair_mm))
    if not math.isfinite(float(gaps.pair_mm[s])):
        return None, base
    bodies = Margin(
        value=float(gaps.pair_mm[s]),
        unit="mm",
        t_s=float(times_s[s]),
        module=ids[int(gaps.module_a[s])],
        where=names[int(gaps.element_a[s])],
        other=ids[int(gaps.module_b[s])],
        other_where=names[int(gaps.element_b[s])],
    )
    return bodies, base


def _constraint_margins(
    topology: Topology,
    times_s: FloatArray,
    poses: FloatArray,
    reached: np.ndarray,
    limits: ConstraintLimits,
) -> tuple[tuple[str, Margin], ...]:
    if not reached.any():
        return ()
    ids = topology.module_ids
    m = pose_margins(np.where(reached[..., None], poses, 0.0), limits)  # (S, N, 37)
    m = np.where(reached[..., None], m, np.inf)
    ring = np.arcsin(np.clip(m[..., CENTRE_INSIDE], -1.0, 1.0))
    if not limits.require_centre_inside:
        ring = np.full_like(ring, np.inf)
    clearance = np.concatenate([m[..., ARM_GAPS], ring], axis=-1)
    groups: Sequence[tuple[str, FloatArray, str]] = (
        ("edge_range", m[..., EDGE_RANGE], "rad"),
        ("clearance", clearance, "rad"),
        ("handedness", m[..., HANDEDNESS], ""),
    )
    out: list[tuple[str, Margin]] = []
    for name, values, unit in groups:
        s, i, k = np.unravel_index(int(np.argmin(values)), values.shape)
        physical = _physical_of_role(topology.input_connector(ids[i]) or "D")
        where: str | None
        if name == "edge_range":
            a, b = sorted(physical[r] for r in EDGES[k % 6])
            where, bound = a + b, ("delta_min", "delta_max")[k // 6]
        elif name == "clearance":
            where = physical[ARM_CONNECTOR[k % 12]]
            bound = ("gap_min", "centre_inside")[k // 12]
        else:
            where, bound = None, None
        margin = Margin(
            value=float(values[s, i, k]),
            unit=unit,
            t_s=float(times_s[s]),
            module=ids[i],
            where=where,
            bound=bound,
        )
        out.append((name, margin))
    return tuple(out)


def _physical_of_role(input_connector: str) -> tuple[str, ...]:
    """The physical connector name of each role connector (A, B, C, D order)."""
    perm = role_permutation(input_connector)  # physical[k] = roles[perm[k]]
    out = [""] * 4
    for k, r in enumerate(perm):
        out[int(r)] = CONNECTORS[k]
    return tuple(out)
