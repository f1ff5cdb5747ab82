"""Foxglove's well-known messages for the robot's geometry: frames and the 3-D scene.

From one assembly pose (:class:`Geometry`: a topology and the world frames of its
modules and connectors from :mod:`kinematics.assembly`): a :class:`FrameTransforms`
with ``world`` -> each dock,
``world`` -> each module's centre frame ``{id}``, and ``{id}`` -> its connector frames
``{id}/A`` .. ``{id}/D``; and a :class:`SceneUpdate` with one entity per module (a
translucent sphere, the six SLG bands as great-circle arcs, the four connector discs
coloured by their lock state) and one per dock. Foxglove works in metres: lengths are
converted from mm here.
"""

from __future__ import annotations

from collections.abc import Mapping
from dataclasses import dataclass
from typing import Literal

import numpy as np
from foxglove.messages import (
    Color,
    CylinderPrimitive,
    FrameTransform,
    FrameTransforms,
    LinePrimitive,
    LinePrimitiveLineType,
    Point3,
    Pose,
    Quaternion,
    SceneEntity,
    SceneUpdate,
    SpherePrimitive,
    Timestamp,
    Vector3,
)
from scipy.spatial.transform import Rotation

from kinematics.assembly import AssemblyPose, dock_frame
from kinematics.collision_body import DEFAULT_BODY
from kinematics.constants import SLG_PAIRS, TABLE_I
from topology.configuration import Topology
from topology.parts import CONNECTOR_ORDER, Port

__all__ = [
    "LOCK_COLOURS",
    "WORLD_FRAME",
    "Geometry",
    "LockState",
    "lock_states",
    "scene_update",
    "timestamp",
    "transforms",
]

WORLD_FRAME = "world"
LockState = Literal["locked", "released", "free", "moving", "fault"]
#: Connector disc colours (r, g, b, a): locked green, released amber, free grey,
#: a hook moving blue, an aborted sequence red.
LOCK_COLOURS: dict[str, tuple[float, float, float, float]] = {
    "locked": (0.15, 0.65, 0.25, 1.0),
    "released": (0.95, 0.6, 0.1, 1.0),
    "free": (0.6, 0.6, 0.6, 1.0),
    "moving": (0.2, 0.45, 0.95, 1.0),
    "fault": (0.85, 0.1, 0.1, 1.0),
}
_M_PER_MM = 1e-3
_BODY_COLOUR = (0.55, 0.7, 0.9, 0.35)
_BAND_COLOUR = (0.2, 0.25, 0.35, 1.0)
_DOCK_COLOUR = (0.3, 0.3, 0.3, 1.0)
_DISC_MM = 4.0
_ARC_POINTS = 12


def timestamp(t_ns: int) -> Timestamp:
    return Timestamp(sec=t_ns // 1_000_000_000, nsec=t_ns % 1_000_000_000)


def _colour(rgba: tuple[float, float, float, float]) -> Color:
    return Color(r=rgba[0], g=rgba[1], b=rgba[2], a=rgba[3])


def _parts(frames: np.ndarray) -> list[tuple[Vector3, Quaternion]]:
    """(K, 4, 4) frames in mm as translations in metres and quaternions (one batch:
    a rotation conversion costs as much for one frame as for fifty)."""
    if len(frames) == 0:
        return []
    quats = Rotation.from_matrix(frames[:, :3, :3]).as_quat()
    points = frames[:, :3, 3] * _M_PER_MM
    return [
        (
            Vector3(x=float(p[0]), y=float(p[1]), z=float(p[2])),
            Quaternion(x=float(q[0]), y=float(q[1]), z=float(q[2]), w=float(q[3])),
        )
        for p, q in zip(points.tolist(), quats.tolist(), strict=True)
    ]


def _poses(frames: np.ndarray) -> list[Pose]:
    return [Pose(position=p, orientation=q) for p, q in _parts(frames)]


@dataclass(frozen=True)
class Geometry:
    """One pose of an assembly: (N, 4, 4) module and (N, 4, 4, 4) connector frames (mm)."""

    topology: Topology
    module_frames: np.ndarray
    connector_frames: np.ndarray

    @classmethod
    def of(cls, world: AssemblyPose, index: int | tuple[int, ...] = ()) -> Geometry:
        """Sample ``index`` of a batch (``()``: a single pose)."""
        return cls(
            world.configuration.topology,
            world.module_frames[index],
            world.connector_frames[index],
        )


def _reached(world: Geometry) -> list[int]:
    """Modules with geometry (a module hanging from no dock has NaN frames)."""
    ok = np.asarray(np.isfinite(world.module_frames).all(axis=(-2, -1)))
    return [int(i) for i in np.flatnonzero(ok)]


def transforms(t_ns: int, world: Geometry) -> FrameTransforms:
    """Every dock, module and connector frame of ``world``."""
    ts = timestamp(t_ns)
    topo = world.topology
    names: list[tuple[str, str]] = [(WORLD_FRAME, d.id) for d in topo.docks]
    frames = [dock_frame(d) for d in topo.docks]
    for i in _reached(world):
        mid = topo.module_ids[i]
        module = world.module_frames[i]
        names.append((WORLD_FRAME, mid))
        frames.append(module)
        local = np.linalg.inv(module) @ world.connector_frames[i]
        names += [(mid, f"{mid}/{name}") for name in CONNECTOR_ORDER]
        frames += list(local)
    parts = _parts(np.array(frames).reshape(-1, 4, 4))
    return FrameTransforms(
        transforms=[
            FrameTransform(
                timestamp=ts, parent_frame_id=a, child_frame_id=b, translation=p, rotation=q
            )
            for (a, b), (p, q) in zip(names, parts, strict=True)
        ]
    )


def lock_states(
    topology: Topology, moving: Mapping[Port, LockState] | None = None
) -> dict[Port, LockState]:
    """Every connector's state from the topology (locked, released or free), with the
    hooks seen moving or aborted in ``moving`` put over it."""
    out: dict[Port, LockState] = {}
    for mid in topology.module_ids:
        for name in CONNECTOR_ORDER:
            port = Port(mid, name)
            conn = topology.connection_at(port)
            out[port] = "free" if conn is None else "locked" if conn.locked else "released"
    out.update(moving or {})
    return out


_ARC_U = np.linspace(0.0, 1.0, _ARC_POINTS)[None, :, None]
_PAIRS = np.array(SLG_PAIRS)


def _arcs(centre: np.ndarray, directions: np.ndarray, radius_mm: float) -> list[list[Point3]]:
    """Points (metres) of the six SLG bands: great-circle arcs between the connector
    directions of each SLG, trimmed at the connector discs."""
    a, b = directions[_PAIRS[:, 0]], directions[_PAIRS[:, 1]]  # (6, 3)
    angle = np.arccos(np.clip(np.sum(a * b, axis=1), -1.0, 1.0))[:, None, None]
    trim = np.minimum(DEFAULT_BODY.band_trim_rad, angle / 3)
    s = trim + _ARC_U * (angle - 2 * trim)  # (6, P, 1)
    sin = np.maximum(np.sin(angle), 1e-9)
    d = (np.sin(angle - s) * a[:, None, :] + np.sin(s) * b[:, None, :]) / sin
    points = (centre + radius_mm * d) * _M_PER_MM
    return [[Point3(x=x, y=y, z=z) for x, y, z in arc] for arc in points.tolist()]


def _module_entity(
    ts: Timestamp, world: Geometry, i: int, locks: Mapping[Port, LockState]
) -> SceneEntity:
    topo = world.topology
    mid = topo.module_ids[i]
    centre = world.module_frames[i, :3, 3]
    faces = world.connector_frames[i, :, :3, 3]
    directions = (faces - centre) / np.linalg.norm(faces - centre, axis=1, keepdims=True)
    size_m = 2 * DEFAULT_BODY.band_outer_radius_mm * _M_PER_MM
    discs_at = world.connector_frames[i].copy()
    discs_at[:, :3, 3] -= discs_at[:, :3, 2] * (_DISC_MM / 2)  # the discs lie inside the faces
    poses = _poses(np.concatenate([world.module_frames[i][None], discs_at]))
    sphere = SpherePrimitive(
        pose=poses[0],
        size=Vector3(x=size_m, y=size_m, z=size_m),
        color=_colour(_BODY_COLOUR),
    )
    bands = [
        LinePrimitive(
            type=LinePrimitiveLineType.LineStrip,
            thickness=2 * DEFAULT_BODY.band_half_thickness_mm * _M_PER_MM,
            points=arc,
            color=_colour(_BAND_COLOUR),
        )
        for arc in _arcs(centre, directions, DEFAULT_BODY.band_centre_mm)
    ]
    disc_m = 2 * TABLE_I.connector_radius_mm * _M_PER_MM
    discs = []
    for c, name in enumerate(CONNECTOR_ORDER):
        state = locks.get(Port(mid, name), "free")
        discs.append(
            CylinderPrimitive(
                pose=poses[1 + c],
                size=Vector3(x=disc_m, y=disc_m, z=_DISC_MM * _M_PER_MM),
                bottom_scale=1.0,
                top_scale=1.0,
                color=_colour(LOCK_COLOURS[state]),
            )
        )
    return SceneEntity(
        timestamp=ts,
        frame_id=WORLD_FRAME,
        id=mid,
        spheres=[sphere],
        lines=bands,
        cylinders=discs,
    )


def scene_update(t_ns: int, world: Geometry, locks: Mapping[Port, LockState]) -> SceneUpdate:
    """The modules' bodies and the docks, in the world frame."""
    ts = timestamp(t_ns)
    entities = [_module_entity(ts, world, i, locks) for i in _reached(world)]
    disc_m = 2 * TABLE_I.connector_radius_mm * _M_PER_MM
    for dock in world.topology.docks:
        frame = dock_frame(dock).copy()
        frame[:3, 3] -= frame[:3, 2] * _DISC_MM  # below the face
        entities.append(
            SceneEntity(
                timestamp=ts,
                frame_id=WORLD_FRAME,
                id=dock.id,
                cylinders=[
                    CylinderPrimitive(
                        pose=_poses(frame[None])[0],
                        size=Vector3(x=1.6 * disc_m, y=1.6 * disc_m, z=2 * _DISC_MM * _M_PER_MM),
                        bottom_scale=1.0,
                        top_scale=1.0,
                        color=_colour(_DOCK_COLOUR),
                    )
                ],
            )
        )
    return SceneUpdate(entities=entities)
