"""Foxglove's well-known messages for the robot's geometry: frames and the 3-D scene.

From an :class:`~kinematics.assembly.AssemblyPose` (the assembly kinematics of
:mod:`kinematics.assembly`): a :class:`FrameTransforms` with ``world`` -> each dock,
``world`` -> each module's centre frame ``{id}``, and ``{id}`` -> its connector frames
``{id}/A`` .. ``{id}/D``; and a :class:`SceneUpdate` with one entity per module (a
translucent sphere, the six SLG bands as great-circle arcs, the four connector discs
coloured by their lock state) and one per dock. Foxglove works in metres: lengths are
converted from mm here.
"""

from __future__ import annotations

from collections.abc import Mapping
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


def _parts(frame: np.ndarray) -> tuple[Vector3, Quaternion]:
    """A (4, 4) frame in mm as a translation in metres and a quaternion."""
    x, y, z, w = Rotation.from_matrix(frame[:3, :3]).as_quat()
    p = frame[:3, 3] * _M_PER_MM
    return (
        Vector3(x=float(p[0]), y=float(p[1]), z=float(p[2])),
        Quaternion(x=float(x), y=float(y), z=float(z), w=float(w)),
    )


def _pose(frame: np.ndarray) -> Pose:
    position, orientation = _parts(frame)
    return Pose(position=position, orientation=orientation)


def _transform(ts: Timestamp, parent: str, child: str, frame: np.ndarray) -> FrameTransform:
    translation, rotation = _parts(frame)
    return FrameTransform(
        timestamp=ts,
        parent_frame_id=parent,
        child_frame_id=child,
        translation=translation,
        rotation=rotation,
    )


def _reached(world: AssemblyPose) -> list[int]:
    """Modules with geometry (a module hanging from no dock has NaN frames)."""
    ok = np.asarray(np.isfinite(world.module_frames).all(axis=(-2, -1)))
    return [int(i) for i in np.flatnonzero(ok)]


def transforms(t_ns: int, world: AssemblyPose) -> FrameTransforms:
    """Every dock, module and connector frame of ``world`` (a single pose, not a batch)."""
    ts = timestamp(t_ns)
    topo = world.configuration.topology
    out = [_transform(ts, WORLD_FRAME, d.id, dock_frame(d)) for d in topo.docks]
    for i in _reached(world):
        mid = topo.module_ids[i]
        module = world.module_frames[i]
        out.append(_transform(ts, WORLD_FRAME, mid, module))
        inverse = np.linalg.inv(module)
        for c, name in enumerate(CONNECTOR_ORDER):
            local = inverse @ world.connector_frames[i, c]
            out.append(_transform(ts, mid, f"{mid}/{name}", local))
    return FrameTransforms(transforms=out)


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


def _arc(centre: np.ndarray, a: np.ndarray, b: np.ndarray, radius_mm: float) -> list[Point3]:
    """Points of the great-circle arc from direction ``a`` to ``b`` (trimmed at the
    connector discs), in metres."""
    angle = float(np.arccos(np.clip(a @ b, -1.0, 1.0)))
    trim = min(DEFAULT_BODY.band_trim_rad, angle / 3)
    points = []
    for s in np.linspace(trim, angle - trim, _ARC_POINTS):
        d = a if angle < 1e-9 else (np.sin(angle - s) * a + np.sin(s) * b) / np.sin(angle)
        p = (centre + radius_mm * d) * _M_PER_MM
        points.append(Point3(x=float(p[0]), y=float(p[1]), z=float(p[2])))
    return points


def _module_entity(
    ts: Timestamp, world: AssemblyPose, i: int, locks: Mapping[Port, LockState]
) -> SceneEntity:
    topo = world.configuration.topology
    mid = topo.module_ids[i]
    centre = world.module_frames[i, :3, 3]
    faces = world.connector_frames[i, :, :3, 3]
    directions = (faces - centre) / np.linalg.norm(faces - centre, axis=1, keepdims=True)
    size_m = 2 * DEFAULT_BODY.band_outer_radius_mm * _M_PER_MM
    sphere = SpherePrimitive(
        pose=_pose(world.module_frames[i]),
        size=Vector3(x=size_m, y=size_m, z=size_m),
        color=_colour(_BODY_COLOUR),
    )
    bands = [
        LinePrimitive(
            type=LinePrimitiveLineType.LineStrip,
            thickness=2 * DEFAULT_BODY.band_half_thickness_mm * _M_PER_MM,
            points=_arc(centre, directions[a], directions[b], DEFAULT_BODY.band_centre_mm),
            color=_colour(_BAND_COLOUR),
        )
        for a, b in SLG_PAIRS
    ]
    disc_m = 2 * TABLE_I.connector_radius_mm * _M_PER_MM
    discs = []
    for c, name in enumerate(CONNECTOR_ORDER):
        frame = world.connector_frames[i, c].copy()
        frame[:3, 3] -= frame[:3, 2] * (_DISC_MM / 2)  # the disc lies inside the face
        state = locks.get(Port(mid, name), "free")
        discs.append(
            CylinderPrimitive(
                pose=_pose(frame),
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


def scene_update(t_ns: int, world: AssemblyPose, locks: Mapping[Port, LockState]) -> SceneUpdate:
    """The modules' bodies and the docks, in the world frame."""
    ts = timestamp(t_ns)
    entities = [_module_entity(ts, world, i, locks) for i in _reached(world)]
    disc_m = 2 * TABLE_I.connector_radius_mm * _M_PER_MM
    for dock in world.configuration.topology.docks:
        frame = dock_frame(dock).copy()
        frame[:3, 3] -= frame[:3, 2] * _DISC_MM  # below the face
        entities.append(
            SceneEntity(
                timestamp=ts,
                frame_id=WORLD_FRAME,
                id=dock.id,
                cylinders=[
                    CylinderPrimitive(
                        pose=_pose(frame),
                        size=Vector3(x=1.6 * disc_m, y=1.6 * disc_m, z=2 * _DISC_MM * _M_PER_MM),
                        bottom_scale=1.0,
                        top_scale=1.0,
                        color=_colour(_DOCK_COLOUR),
                    )
                ],
            )
        )
    return SceneUpdate(entities=entities)
