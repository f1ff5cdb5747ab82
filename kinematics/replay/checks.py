"""The checks the simulator runs on every sample of a motion, batch over samples.

Each check returns the earliest failing sample and its :class:`Violation`, or None.
Shapes: S samples, N modules (``topology.module_ids`` order).
"""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np

from kinematics._types import FloatArray
from kinematics.alignment import measure_alignment
from kinematics.assembly import AssemblyPose, forward_kinematics
from kinematics.collision import collision_free, find_collisions
from kinematics.collision_body import BodyModel
from kinematics.constants import SLG_NAMES
from kinematics.constraints import CONSTRAINT_NAMES, ConstraintLimits, violation_mask
from kinematics.module import physical_vectors
from kinematics.motion import MotionModel
from kinematics.replay.measures import PRIORITY, measure_constraint
from kinematics.replay.report import ReplayTolerances, Violation
from topology.configuration import Configuration, Topology
from topology.errors import StructureError
from topology.parts import Connection, Port

__all__ = [
    "Found",
    "check_closure",
    "check_collisions",
    "check_constraints",
    "check_rates",
    "earliest",
    "with_pending",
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
    topology: Topology, times_s: FloatArray, world: AssemblyPose, tolerances: ReplayTolerances
) -> Found | None:
    """Every locked connection off the spanning tree stays closed."""
    found: list[Found | None] = []
    for ci in topology.tree.off_tree:
        conn = topology.connections[ci]
        if not conn.locked:
            continue
        err = measure_alignment(
            world.port_frame(conn.a),
            world.port_frame(conn.b),
            expected_quarters=conn.deflection_quarters,
        )
        checks = (
            (err.position_error_mm, tolerances.closure_mm, "mm", "faces apart"),
            (err.axis_error_rad, tolerances.closure_rad, "rad", "axes not opposed"),
            (err.deflection_error_rad, tolerances.closure_rad, "rad", "twisted off its deflection"),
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


def with_pending(topology: Topology, pending: Sequence[tuple[Port, Port]]) -> Topology:
    """The topology with the faces about to be mated added as released connections, so
    that the collision model exempts them from each other while they meet."""
    extra = [
        Connection(a, b, 0, locked=False)
        for a, b in pending
        if topology.connection_at(a) is None and topology.connection_at(b) is None
    ]
    if not extra:
        return topology
    try:
        return Topology(topology.module_ids, topology.docks, (*topology.connections, *extra))
    except StructureError:  # e.g. the two modules are connected already: no exemption
        return topology


def check_collisions(
    topology: Topology,
    times_s: FloatArray,
    poses: FloatArray,
    body: BodyModel,
    pending: Sequence[tuple[Port, Port]] = (),
) -> Found | None:
    """Module-module collisions and bodies below the base plane, with the body model of
    :mod:`kinematics.collision` (connector pucks and SLG band capsules).

    Skipped while a module hangs from no dock (that is reported as ``unlinked``).
    """
    if topology.unlinked_modules:
        return None
    cfg = Configuration(with_pending(topology, pending), np.zeros((len(topology.module_ids), 6)))
    free = collision_free(forward_kinematics(cfg, poses_rad=poses), body=body)
    bad = np.flatnonzero(~free)
    if bad.size == 0:
        return None
    s = int(bad[0])
    contact = find_collisions(forward_kinematics(cfg, poses_rad=poses[s : s + 1]), body=body)[0]
    connector, slg = _element(contact.element_a)
    base = contact.module_b is None
    other = "base" if base else f"{contact.module_b} ({contact.element_b})"
    return s, Violation(
        t_s=float(times_s[s]),
        constraint="base" if base else "collision",
        module=contact.module_a,
        connector=connector,
        slg=slg,
        other=other,
        measured=contact.depth_mm,
        limit=body.tolerance_mm,
        unit="mm",
        detail=str(contact) + "; measured: the depth of the overlap",
    )


def _element(name: str) -> tuple[str | None, str | None]:
    """("connector B" | "SLG_BC") -> (connector, slg)."""
    if name.startswith("connector "):
        return name.split()[-1], None
    if name.startswith("SLG_"):
        return None, name[4:]
    return None, None
