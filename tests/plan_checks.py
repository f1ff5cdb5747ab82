"""An internal consistency check of plan documents, for the planner's own tests.

It re-derives the geometry with the reference kinematics (kinematics.assembly, not
the planner's compiled kernel) and checks every
waypoint: shapes, constraints, loops closed, no collision (the simulator's body
model), SLG steps and rates; at every connection the faces aligned and the claimed
deflection; at the end the goal's topology. This is not the simulator replay
(kinematics.replay, which the tests also run); it is the planner checking itself.
"""

from __future__ import annotations

import math

import numpy as np

from kinematics.alignment import measure_alignment
from kinematics.assembly import AssemblyPose, forward_kinematics
from kinematics.collision import find_collisions
from kinematics.constraints import valid_poses
from kinematics.motion import DEFAULT_MOTION, MotionModel
from topology import Configuration, Connection, Port, Topology, same_topology
from topology.convert import configuration_from_document
from topology.document import document_from_data
from topology.plan import PlanDocument

#: Released faces farther apart than this have parted (the simulator's closure tolerance).
PART_MM = 3.0


def world(configuration: Configuration) -> tuple[np.ndarray, np.ndarray, AssemblyPose]:
    """Poses (N, 5), centres (N, 3) and the world geometry by the reference kinematics."""
    fk = forward_kinematics(configuration)
    worst = int(np.argmax(fk.pose_residual_rad))
    residual = float(fk.pose_residual_rad[worst])
    assert residual < 1e-6, f"{configuration.module_ids[worst]}: SLG angles fit no shape"
    return fk.poses_rad, fk.centers_mm, fk


def face_errors(
    fk: AssemblyPose, a: Port, b: Port, deflection_rad: float
) -> tuple[float, float, float]:
    """Position (mm), axis (rad) and deflection (rad) errors of two faces."""
    m = measure_alignment(
        fk.port_frame(a), fk.port_frame(b), expected_quarters=round(deflection_rad / (math.pi / 2))
    )
    return float(m.position_error_mm), float(m.axis_error_rad), float(m.deflection_error_rad)


def _check_state(
    configuration: Configuration, touching: set[tuple[Port, Port]], where: str
) -> AssemblyPose:
    topo = configuration.topology
    poses, _, fk = world(configuration)
    assert np.all(valid_poses(poses)), f"{where}: a module breaks a constraint"
    for conn in topo.connections:
        if conn.locked and not conn.a.is_dock and not conn.b.is_dock:
            pos, axis, twist = face_errors(fk, conn.a, conn.b, conn.deflection_rad)
            assert pos < 1e-3 and max(axis, twist) < 1e-5, f"{where}: {conn} opened ({pos} mm)"
    used = {p for c in topo.connections for p in c.ports}
    extra = tuple(
        Connection(a, b, 0, locked=False) for a, b in touching if a not in used and b not in used
    )
    exempt = configuration.with_topology(
        Topology(topo.module_ids, topo.docks, (*topo.connections, *extra))
    )
    contacts = find_collisions(forward_kinematics(exempt))
    assert not contacts, f"{where}: {contacts[0]}"
    return fk


def _pair(a: Port, b: Port) -> tuple[Port, Port]:
    """Two faces in one order, so that a pair is found however it is written."""
    return (a, b) if a <= b else (b, a)


def check_plan(
    document: PlanDocument,
    goal: Configuration,
    *,
    motion: MotionModel = DEFAULT_MOTION,
    align_mm: float = 0.5,
    align_rad: float = math.radians(0.2),
) -> Configuration:
    """Check every waypoint and connection of ``document``; returns the final configuration."""
    current = configuration_from_document(document_from_data(document.start))
    touching = {_pair(c.a, c.b) for c in current.connections if not c.locked}
    current = current.with_topology(current.topology.locked_only())
    for k, step in enumerate(document.steps):
        previous = None
        pending: set[tuple[Port, Port]] = set()
        if step.connect is not None:
            a = Port(step.connect.modules[0], step.connect.connectors[0])
            b = Port(step.connect.modules[1], step.connect.connectors[1])
            pending.add(_pair(a, b))
        # touching pairs a new connection takes a face of (not the pair locked again)
        parting = {t for t in touching - pending if any(set(t) & set(q) for q in pending)}
        for w, waypoint in enumerate(step.waypoints):
            assert set(waypoint.slg_deg) == set(step.modules), f"step {k} waypoint {w}: modules"
            current = current.with_joint_states(
                {m: np.radians(v) for m, v in waypoint.slg_deg.items()}
            )
            # a face about to be mated may still touch the one it was released from when
            # the motion starts: the two stay exempt from each other while the new faces
            # are apart, and the new pair is exempt only in the approach, where the old
            # pair is checked like any other (the planner's rule, planner.transition)
            near = {t for t in touching if not any(set(t) & set(q) for q in pending)}
            _, _, fk_now = world(current)
            apart = any(face_errors(fk_now, *q, 0.0)[0] > PART_MM for q in pending)
            exempt = near | (parting if parting and apart else pending)
            frames = _check_state(current, exempt, f"step {k} waypoint {w}")
            slg = np.radians([waypoint.slg_deg[m] for m in step.modules])
            if previous is not None:
                change = float(np.max(np.abs(slg - previous[1])))
                assert change <= motion.max_step_rad + 1e-9, f"step {k} waypoint {w}: step"
                dt = waypoint.t_s - previous[0]
                assert dt + 1e-6 >= change / motion.slg_rate_rad_s, f"step {k} waypoint {w}: rate"
            previous = (waypoint.t_s, slg)
        if step.kind == "transition":
            assert step.connect is not None and step.release is not None
            for t in parting:  # the old pair has parted where the new one is mated
                assert face_errors(frames, *t, 0.0)[0] > PART_MM, f"step {k}: {t} still touch"
            ((a, b),) = pending
            deflection = math.radians(step.connect.deflection_deg)
            pos, axis, twist = face_errors(frames, a, b, deflection)
            assert pos <= align_mm and max(axis, twist) <= align_rad, f"step {k}: misaligned"
            old_a = Port(step.release.modules[0], step.release.connectors[0])
            old = current.topology.connection_at(old_a)
            assert old is not None and old.locked, f"step {k}: releases a connection not held"
            topo = current.topology.connect(
                a, b, deflection_quarters=step.connect.deflection_deg // 90
            )
            topo = topo.disconnect(old_a)
            current = current.with_topology(topo)
            touching.add(_pair(old.a, old.b))
            touching.discard(_pair(a, b))  # touching faces locked again
        # released faces that the step's motion parted are free again (as the simulator
        # and the planner forget them)
        _, _, fk_end = world(current)
        touching = {t for t in touching if face_errors(fk_end, *t, 0.0)[0] <= PART_MM}
    assert same_topology(current.topology, goal.topology.locked_only()), (
        "the plan does not end at the goal"
    )
    return current
