"""World frames of an assembly along its spanning tree, batch over samples, and the
measures of two connector faces (position, axis and deflection errors).

The simulator keeps these to itself so that it shares no code with the planner's
search: a plan is checked by an independent computation of the same geometry.

Mating rule (docs/model.md): a child's centre frame is ``T_parent F_P Rz(phi) Tz(L)``;
on a dock ``T = F_dock Rz(phi) Tz(L)``. The child's frame {O} is the one of its input
connector (role D), so its pose parameters come from :func:`slg_to_pose` for that
input.

>>> import numpy as np
>>> from topology import Configuration, Connection, Dock, Port, Topology
>>> topo = Topology(("m",), (Dock.create("base", (0, 0, 0)),),
...                 (Connection(Port("base"), Port("m", "D")),))
>>> w = world_frames(topo, np.full((1, 1, 6), np.arccos(-1 / 3)))
>>> np.round(w.module_T[0, 0, :3, 3], 2).tolist()
[0.0, 0.0, 98.26]
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
import numpy.typing as npt

from kinematics._types import FloatArray, Frames, Poses
from kinematics.constants import CONNECTOR_INDEX, TABLE_I, ModuleGeometry
from kinematics.module import connector_frames, slg_to_pose
from topology.configuration import Topology
from topology.parts import Dock, Port

__all__ = [
    "FaceError",
    "WorldFrames",
    "dock_frame",
    "face_error",
    "port_frames",
    "world_frames",
    "world_frames_from_poses",
]


def _rz(angle_rad: float) -> Frames:
    c, s = math.cos(angle_rad), math.sin(angle_rad)
    t = np.eye(4)
    t[:2, :2] = [[c, -s], [s, c]]
    return t


def _tz(d_mm: float) -> Frames:
    t = np.eye(4)
    t[2, 3] = d_mm
    return t


def dock_frame(dock: Dock) -> Frames:
    """The (4, 4) world frame of a dock's face: origin on the face, z outward."""
    z = np.asarray(dock.z_axis, dtype=np.float64)
    x = np.asarray(dock.x_axis, dtype=np.float64)
    t = np.eye(4)
    t[:3, 0], t[:3, 1], t[:3, 2] = x, np.cross(z, x), z
    t[:3, 3] = dock.position_mm
    return t


@dataclass(frozen=True)
class WorldFrames:
    """World geometry of S samples of an assembly of N modules.

    Modules not linked to a dock have NaN frames (the caller reports them).
    """

    module_T: Frames
    """(S, N, 4, 4) centre frames {O} in the world."""
    connector_T: Frames
    """(S, N, 4, 4, 4) world frames of the physical connectors A, B, C, D."""
    poses: Poses
    """(S, N, 5) pose parameters relative to each module's input connector."""
    residual_rad: FloatArray
    """(S, N) least-squares misfit of the six SLG angles (0 for a consistent shape)."""


def world_frames(
    topology: Topology, slg_rad: npt.ArrayLike, *, geometry: ModuleGeometry = TABLE_I
) -> WorldFrames:
    """Forward kinematics of S joint-state samples along the topology's spanning tree.

    Args:
        topology: modules, docks and connections (locked ones span the tree).
        slg_rad: (S, N, 6) SLG angles per sample and module (``topology.module_ids``
            order), rad.

    Returns:
        The :class:`WorldFrames` of every sample.
    """
    slg = np.asarray(slg_rad, dtype=np.float64)
    tree = topology.tree
    poses = np.full((*slg.shape[:2], 5), np.nan)
    residual = np.full(slg.shape[:2], np.nan)
    for i in tree.order:
        inp = tree.input_connector[i]
        assert inp is not None  # reached modules have an input
        poses[:, i], residual[:, i] = slg_to_pose(slg[:, i], inp)
    return world_frames_from_poses(topology, poses, residual, geometry=geometry)


def world_frames_from_poses(
    topology: Topology,
    poses: Poses,
    residual_rad: FloatArray | None = None,
    *,
    geometry: ModuleGeometry = TABLE_I,
) -> WorldFrames:
    """:func:`world_frames` from pose parameters (S, N, 5), each relative to the
    module's input connector on the topology's spanning tree."""
    s, n = poses.shape[0], poses.shape[1]
    tree = topology.tree
    module_T = np.full((s, n, 4, 4), np.nan)
    connector_T = np.full((s, n, 4, 4, 4), np.nan)
    residual = np.zeros((s, n)) if residual_rad is None else residual_rad
    length = geometry.L_mm
    for i in tree.order:
        inp = tree.input_connector[i]
        parent = tree.parent_port[i]
        assert inp is not None and parent is not None  # reached modules have both
        conn = topology.connections[tree.parent_connection[i]]
        mate = _rz(conn.deflection_rad) @ _tz(length)
        if parent.connector is None:
            base = np.broadcast_to(dock_frame(topology.dock(parent.node)), (s, 4, 4))
        else:
            j = topology.index_of(parent.node)
            base = connector_T[:, j, CONNECTOR_INDEX[parent.connector]]
        module_T[:, i] = base @ mate
        local = connector_frames(poses[:, i], inp, L_mm=length)
        connector_T[:, i] = module_T[:, i, None] @ local
    return WorldFrames(module_T, connector_T, poses, residual)


def port_frames(topology: Topology, world: WorldFrames, port: Port) -> Frames:
    """(S, 4, 4) world frames of a port: a module's connector or a dock's face."""
    if port.connector is None:
        return np.broadcast_to(
            dock_frame(topology.dock(port.node)), (world.module_T.shape[0], 4, 4)
        )
    i = topology.index_of(port.node)
    return world.connector_T[:, i, CONNECTOR_INDEX[port.connector]]


@dataclass(frozen=True)
class FaceError:
    """How far two connector faces are from being mated; arrays of shape (S,)."""

    position_mm: FloatArray
    """Distance between the two face centres."""
    axis_rad: FloatArray
    """Angle between ``z_Q`` and ``-z_P`` (0 when the faces are parallel and opposed)."""
    deflection_rad: FloatArray
    """Rotation of ``x_Q`` from ``x_P`` about ``z_P``, in [0, 2 pi)."""

    def deflection_error_rad(self, claimed_rad: float) -> FloatArray:
        """|measured - claimed| deflection, wrapped to [0, pi]."""
        d = np.mod(self.deflection_rad - claimed_rad + math.pi, 2 * math.pi) - math.pi
        return np.abs(d)

    @property
    def nearest_quarters(self) -> npt.NDArray[np.int64]:
        """The nearest multiple of 90 deg, as quarter turns 0..3."""
        return np.mod(np.rint(self.deflection_rad / (math.pi / 2)), 4).astype(np.int64)


def face_error(frame_p: Frames, frame_q: Frames) -> FaceError:
    """Errors between two connector frames (..., 4, 4) against the mating rule.

    Mated faces coincide, ``z_Q = -z_P`` and ``x_Q = Rz(phi) x_P`` (symmetric in P, Q).
    """
    op, oq = frame_p[..., :3, 3], frame_q[..., :3, 3]
    xp, yp, zp = frame_p[..., :3, 0], frame_p[..., :3, 1], frame_p[..., :3, 2]
    xq, zq = frame_q[..., :3, 0], frame_q[..., :3, 2]
    position = np.linalg.norm(oq - op, axis=-1)
    cross = np.linalg.norm(np.cross(zq, -zp), axis=-1)
    axis = np.arctan2(cross, np.sum(-zp * zq, axis=-1))
    deflection = np.mod(np.arctan2(np.sum(xq * yp, axis=-1), np.sum(xq * xp, axis=-1)), 2 * math.pi)
    return FaceError(position, axis, deflection)
