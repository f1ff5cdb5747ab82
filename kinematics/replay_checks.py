"""The checks the simulator runs on every sample of a motion, batch over samples.

Each check returns the earliest failing sample and its :class:`Violation`, or None.
Shapes: S samples, N modules (``topology.module_ids`` order).
"""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np

from kinematics._types import FloatArray
from kinematics.constants import CONNECTOR_INDEX, CONNECTORS, SLG_NAMES
from kinematics.constraints import CONSTRAINT_NAMES, ConstraintLimits, violation_mask
from kinematics.module import physical_vectors
from kinematics.motion import MotionModel
from kinematics.replay_bodies import BodyModel, body_points, first_base_contact, first_contact
from kinematics.replay_geometry import WorldFrames, face_error, port_frames
from kinematics.replay_measures import PRIORITY, measure_constraint
from kinematics.replay_report import ReplayTolerances, Violation
from topology.configuration import Topology
from topology.parts import Port

__all__ = [
    "Found",
    "check_closure",
    "check_collisions",
    "check_constraints",
    "check_rates",
    "earliest",
    "mated_pairs",
]

Found = tuple[int, Violation]
"""(sample index, violation)."""


def earliest(found: Sequence[Found | None]) -> Found | None:
    """The earliest finding; on a tie, the one listed first."""
    best: Found | None = None
    for f in found:
        if f is not None and (best is None or f[0] < best[0]):
            best = f
    return best


def check_constraints(
    topology: Topology, times_s: FloatArray, poses: FloatArray, limits: ConstraintLimits
) -> Found | None:
    """Every module constraint at every sample (unlinked modules are skipped)."""
    reached = np.all(np.isfinite(poses), axis=-1)
    safe = np.where(reached[..., None], poses, 0.0)
    mask = np.where(reached, violation_mask(safe, limits), 0)
    bad = np.flatnonzero(mask.any(axis=1))
    if bad.size == 0:
        return None
    s = int(bad[0])
    i = int(np.flatnonzero(mask[s])[0])
    failing = [n for k, n in enumerate(CONSTRAINT_NAMES) if mask[s, i] & (1 << k)]
    name = min(failing, key=PRIORITY.index)
    inp = topology.input_connector(topology.module_ids[i]) or "D"
    m = measure_constraint(name, physical_vectors(poses[s, i], inp), limits)
    also = [n for n in failing if n != name]
    detail = m.detail + (f" (also failing: {', '.join(also)})" if also else "")
    return s, Violation(
        t_s=float(times_s[s]),
        constraint=name,
        module=topology.module_ids[i],
        connector=m.connector,
        slg=m.slg,
        measured=m.measured,
        limit=m.limit,
        unit=m.unit,
        detail=detail.strip(),
    )


def check_rates(
    topology: Topology,
    times_s: FloatArray,
    slg_rad: FloatArray,
    motion: MotionModel,
    tolerances: ReplayTolerances,
) -> Found | None:
    """SLG speeds between consecutive samples within the motion model's rate."""
    if len(times_s) < 2:
        return None
    change = np.abs(np.diff(slg_rad, axis=0))  # (S-1, N, 6)
    dt = np.diff(times_s)[:, None, None]
    with np.errstate(divide="ignore", invalid="ignore"):
        rate = np.where(change > 1e-12, change / dt, 0.0)
    limit = motion.slg_rate_rad_s * (1.0 + tolerances.rate_slack)
    bad = np.argwhere(np.nan_to_num(rate, nan=0.0) > limit)
    if bad.size == 0:
        return None
    s, i, k = (int(x) for x in bad[0])
    return s + 1, Violation(
        t_s=float(times_s[s + 1]),
        constraint="slg_rate",
        module=topology.module_ids[i],
        slg=SLG_NAMES[k],
        measured=float(rate[s, i, k]),
        limit=motion.slg_rate_rad_s,
        unit="rad/s",
        detail=f"SLG faster than the motion model allows (slack {tolerances.rate_slack:.0%})",
    )


def check_closure(
    topology: Topology, times_s: FloatArray, world: WorldFrames, tolerances: ReplayTolerances
) -> Found | None:
    """Every locked connection off the spanning tree stays closed."""
    found: list[Found | None] = []
    for ci in topology.tree.off_tree:
        conn = topology.connections[ci]
        if not conn.locked:
            continue
        err = face_error(port_frames(topology, world, conn.a), port_frames(topology, world, conn.b))
        twist = err.deflection_error_rad(conn.deflection_rad)
        checks = (
            (err.position_mm, tolerances.closure_mm, "mm", "faces apart"),
            (err.axis_rad, tolerances.closure_rad, "rad", "axes not opposed"),
            (twist, tolerances.closure_rad, "rad", "twisted off its deflection"),
        )
        for values, limit, unit, what in checks:
            bad = np.flatnonzero(np.nan_to_num(values, nan=0.0) > limit)
            if bad.size:
                s = int(bad[0])
                found.append(
                    (
                        s,
                        _port_violation(
                            "closure",
                            conn.a,
                            conn.b,
                            times_s[s],
                            float(values[s]),
                            limit,
                            unit,
                            f"locked loop opens: {what}",
                        ),
                    )
                )
                break
    return earliest(found)


def _port_violation(
    constraint: str,
    a: Port,
    b: Port,
    t_s: float,
    measured: float,
    limit: float,
    unit: str,
    detail: str,
) -> Violation:
    return Violation(
        t_s=float(t_s),
        constraint=constraint,
        module=a.node,
        connector=a.connector,
        other=str(b),
        measured=measured,
        limit=limit,
        unit=unit,
        detail=detail,
    )


def mated_pairs(
    topology: Topology, extra: Sequence[tuple[Port, Port]] = ()
) -> list[tuple[int, int, int, int]]:
    """(module i, connector, module j, connector) of every module-module face pair."""
    out = []
    pairs = [(c.a, c.b) for c in topology.connections] + list(extra)
    for a, b in pairs:
        if a.connector is None or b.connector is None:
            continue
        out.append(
            (
                topology.index_of(a.node),
                CONNECTOR_INDEX[a.connector],
                topology.index_of(b.node),
                CONNECTOR_INDEX[b.connector],
            )
        )
    return out


def check_collisions(
    topology: Topology,
    times_s: FloatArray,
    world: WorldFrames,
    bodies: BodyModel,
    pending: Sequence[tuple[Port, Port]] = (),
) -> Found | None:
    """Module-module collisions and bodies below the base plane."""
    centres = world.module_T[..., :3, 3]
    points, owners = body_points(centres, world.connector_T, bodies)
    found: list[Found | None] = []
    hit = first_contact(points, owners, centres, mated_pairs(topology, pending), bodies)
    if hit is not None:
        found.append(
            (
                hit.sample,
                Violation(
                    t_s=float(times_s[hit.sample]),
                    constraint="collision",
                    module=topology.module_ids[hit.module],
                    connector=CONNECTORS[hit.connector] if hit.connector >= 0 else None,
                    other=topology.module_ids[hit.other],
                    measured=hit.distance_mm,
                    limit=bodies.contact_mm,
                    unit="mm",
                    detail="bodies nearer than the contact distance"
                    + ("" if hit.connector >= 0 else " (an SLG band)"),
                ),
            )
        )
    low = first_base_contact(points, owners, bodies)
    if low is not None:
        found.append(
            (
                low.sample,
                Violation(
                    t_s=float(times_s[low.sample]),
                    constraint="base",
                    module=topology.module_ids[low.module],
                    connector=CONNECTORS[low.connector] if low.connector >= 0 else None,
                    other="base",
                    measured=low.distance_mm,
                    limit=-bodies.base_tol_mm,
                    unit="mm",
                    detail="body below the base plane (z of its lowest point)",
                ),
            )
        )
    return earliest(found)
