"""An internal consistency check of plan documents, for the planner's own tests.

It re-derives the geometry with plain numpy (kinematics.module's frames along the
topology's spanning tree, not the planner's compiled kernel) and checks every
waypoint: shapes, constraints, loops closed, no collision (the simulator's body
model), SLG steps and rates; at every connection the faces aligned and the claimed
deflection; at the end the goal's topology. This is not the simulator replay
(kinematics.replay, which the tests also run); it is the planner checking itself.
"""

from __future__ import annotations

import math

import numpy as np

from kinematics.assembly import forward_kinematics
from kinematics.collision import find_collisions
from kinematics.constants import CONNECTOR_INDEX, TABLE_I
from kinematics.constraints import valid_poses
from kinematics.module import connector_frames, slg_to_pose
from kinematics.motion import DEFAULT_MOTION, MotionModel
from topology import Configuration, Connection, Port, Topology, same_topology
from topology.convert import configuration_from_document
from topology.document import document_from_data
from topology.plan import PlanDocument


def _rz_tz(phi: float, dz: float) -> np.ndarray:
    t = np.eye(4)
    c, s = math.cos(phi), math.sin(phi)
    t[:2, :2] = [[c, -s], [s, c]]
    t[2, 3] = dz
    return t


def _dock_T(topology: Topology, dock_id: str) -> np.ndarray:
    d = topology.dock(dock_id)
    z, x = np.array(d.z_axis), np.array(d.x_axis)
    t = np.eye(4)
    t[:3, 0], t[:3, 1], t[:3, 2], t[:3, 3] = x, np.cross(z, x), z, d.position_mm
    return t


def world(configuration: Configuration) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Poses (N, 5), centres (N, 3) and connector frames (N, 4, 4, 4) by plain numpy."""
    topo = configuration.topology
    tree = topo.tree
    n = len(topo.module_ids)
    poses = np.zeros((n, 5))
    frames = np.zeros((n, 4, 4, 4))
    centres = np.zeros((n, 3))
    for i in tree.order:
        inp = tree.input_connector[i]
        assert inp is not None
        pose, residual = slg_to_pose(configuration.slg_rad[i], inp)
        assert residual < 1e-6, f"{topo.module_ids[i]}: SLG angles fit no shape ({residual})"
        conn = topo.connections[tree.parent_connection[i]]
        parent = tree.parent_port[i]
        assert parent is not None
        if parent.is_dock:
            attach = _dock_T(topo, parent.node)
        else:
            attach = frames[topo.index_of(parent.node), CONNECTOR_INDEX[str(parent.connector)]]
        centre_T = attach @ _rz_tz(conn.deflection_rad, TABLE_I.L_mm)
        poses[i] = pose
        frames[i] = centre_T @ connector_frames(pose, inp)
        centres[i] = centre_T[:3, 3]
    return poses, centres, frames


def _face(topology: Topology, frames: np.ndarray, port: Port) -> np.ndarray:
    if port.is_dock:
        return _dock_T(topology, port.node)
    return frames[topology.index_of(port.node), CONNECTOR_INDEX[str(port.connector)]]


def face_errors(
    topology: Topology, frames: np.ndarray, a: Port, b: Port, deflection_rad: float
) -> tuple[float, float, float]:
    """Position (mm), axis (rad) and deflection (rad) errors of two faces."""
    fa, fb = _face(topology, frames, a), _face(topology, frames, b)
    pos = float(np.linalg.norm(fa[:3, 3] - fb[:3, 3]))
    axis = float(np.arccos(np.clip(-fa[:3, 2] @ fb[:3, 2], -1, 1)))
    x_expected = math.cos(deflection_rad) * fb[:3, 0] + math.sin(deflection_rad) * fb[:3, 1]
    twist = float(np.arccos(np.clip(fa[:3, 0] @ x_expected, -1, 1)))
    return pos, axis, twist


def _indices(topology: Topology, a: Port, b: Port) -> tuple[int, int, int, int]:
    return (
        topology.index_of(a.node),
        CONNECTOR_INDEX[str(a.connector)],
        topology.index_of(b.node),
        CONNECTOR_INDEX[str(b.connector)],
    )


def _check_state(
    configuration: Configuration, touching: set[tuple[Port, Port]], where: str
) -> np.ndarray:
    topo = configuration.topology
    poses, _, frames = world(configuration)
    assert np.all(valid_poses(poses)), f"{where}: a module breaks a constraint"
    for conn in topo.connections:
        if conn.locked and not conn.a.is_dock and not conn.b.is_dock:
            pos, axis, twist = face_errors(topo, frames, conn.a, conn.b, conn.deflection_rad)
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
    return frames


def _pair(a: Port, b: Port) -> tuple[Port, Port]:
    """Two faces in one order, so that a pair is found however it is written."""
    return (a, b) if a <= b else (b, a)


def _locked(topology: Topology) -> Topology:
    kept = tuple(c for c in topology.connections if c.locked)
    return Topology(topology.module_ids, topology.docks, kept)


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
    current = current.with_topology(
        Topology(
            current.module_ids, current.docks, tuple(c for c in current.connections if c.locked)
        )
    )
    for k, step in enumerate(document.steps):
        previous = None
        pending: set[tuple[Port, Port]] = set()
        if step.connect is not None:
            a = Port(step.connect.modules[0], step.connect.connectors[0])
            b = Port(step.connect.modules[1], step.connect.connectors[1])
            pending.add(_pair(a, b))
        for w, waypoint in enumerate(step.waypoints):
            assert set(waypoint.slg_deg) == set(step.modules), f"step {k} waypoint {w}: modules"
            current = current.with_joint_states(
                {m: np.radians(v) for m, v in waypoint.slg_deg.items()}
            )
            frames = _check_state(current, touching | pending, f"step {k} waypoint {w}")
            slg = np.radians([waypoint.slg_deg[m] for m in step.modules])
            if previous is not None:
                change = float(np.max(np.abs(slg - previous[1])))
                assert change <= motion.max_step_rad + 1e-9, f"step {k} waypoint {w}: step"
                dt = waypoint.t_s - previous[0]
                assert dt + 1e-6 >= change / motion.slg_rate_rad_s, f"step {k} waypoint {w}: rate"
            previous = (waypoint.t_s, slg)
        if step.kind == "transition":
            assert step.connect is not None and step.release is not None
            ((a, b),) = pending
            deflection = math.radians(step.connect.deflection_deg)
            pos, axis, twist = face_errors(current.topology, frames, a, b, deflection)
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
    goal_locked = Topology(
        goal.module_ids, goal.docks, tuple(c for c in goal.connections if c.locked)
    )
    assert same_topology(current.topology, goal_locked), "the plan does not end at the goal"
    return current
