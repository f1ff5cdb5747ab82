"""Why a connector cannot reach a target: the limit that binds at the nearest state.

At the nearest state inverse kinematics found, every limit of the motion has a slack
(rad, or mm divided by L for lengths): the constraint margins of every moving module
(:mod:`planner.margins`, against the motion's limits), the pose-parameter bounds,
the distances between module bodies without face contact (2 L) and of the faces
above the base plane, and the chain's length. The smallest slack names the limit;
when none is near zero, the solver found no better state (a local minimum), and the
message says so.
"""

from __future__ import annotations

import math
from typing import Final

import numpy as np

from kinematics._types import FloatArray
from kinematics.constants import CONNECTORS, TABLE_I
from planner.faces import _apart_pairs
from planner.margins import pose_margins
from planner.reach_target import ReachTarget
from planner.space import MotionSpace

__all__ = ["ACTIVE_SLACK_RAD", "binding_limit", "reach_bound_mm", "top_module"]

#: A limit whose slack is below this (rad, or mm / L) is active at a state.
ACTIVE_SLACK_RAD: Final = math.radians(1.5)
_PARAMS: Final = ("phi_A", "phi_B", "theta_B", "phi_C", "theta_C")
_EDGES: Final = ((0, 1), (0, 2), (0, 3), (1, 2), (1, 3), (2, 3))


def top_module(space: MotionSpace) -> int:
    """The moving module nearest the dock: its centre holds still during the motion."""
    moving = set(space.moving)
    for m in space.moving:
        p = int(space.model.parent[m])
        while p >= 0 and p not in moving:
            p = int(space.model.parent[p])
        if p < 0:
            return m
    raise AssertionError("a motion without moving modules")  # pragma: no cover


def reach_bound_mm(
    space: MotionSpace, end: tuple[int, int], target: ReachTarget
) -> tuple[float, float]:
    """(distance of the target from the top module's centre, the most the connector
    can be from it): k modules from the top to the connector's, 2 L between centres
    and L to the face."""
    model = space.model
    top = top_module(space)
    k, m = 1, end[0]
    while m != top and m >= 0:
        m = int(model.parent[m])
        k += 1
    centres, _ = model.frames(space.base_poses)
    distance = float(np.linalg.norm(target.position_mm - centres[top]))
    return distance, model.L_mm * (2 * k - 1)


def _physical(space: MotionSpace, module: int, role: int) -> str:
    return CONNECTORS[int(np.flatnonzero(space.model.perm[module] == role)[0])]


def _margin_name(space: MotionSpace, module: int, e: int) -> str:
    mid = space.model.topology.module_ids[module]
    limits = space.limits
    if e < 12:
        i, j = _EDGES[e % 6]
        slg = "".join(sorted(_physical(space, module, i) + _physical(space, module, j)))
        bound = limits.delta_min_rad if e < 6 else limits.delta_max_rad
        return (
            f"edge_range of module {mid!r} (SLG {slg} at its "
            f"{'lower' if e < 6 else 'upper'} limit {math.degrees(bound):.0f} deg)"
        )
    if e < 36:
        connector = _physical(space, module, ((e - 12) % 12) // 3)
        part = "arm gap" if e < 24 else "centre inside the tetrahedron"
        return f"clearance of module {mid!r} ({part} at connector {connector})"
    return f"handedness of module {mid!r}"


def binding_limit(
    space: MotionSpace, end: tuple[int, int], target: ReachTarget, q: FloatArray
) -> str:
    """The limit with the least slack at state ``q`` (d,), in words."""
    model = space.model
    L = model.L_mm
    ids = model.topology.module_ids
    poses = space.poses(q)
    candidates: list[tuple[float, str]] = []
    margins = pose_margins(poses[space.moving], space.limits)
    for k, m in enumerate(space.moving):
        e = int(np.argmin(margins[k]))
        candidates.append((float(margins[k, e]), _margin_name(space, m, e)))
    for k, (m, p) in enumerate(space.variables):
        lo, hi = float(space.lower[k]), float(space.upper[k])
        if p in (2, 4):
            continue  # azimuths wrap; their box is the whole turn
        slack, at = (q[k] - lo, lo) if q[k] - lo < hi - q[k] else (hi - q[k], hi)
        candidates.append(
            (
                float(slack),
                f"pose parameter {_PARAMS[p]} of module {ids[m]!r} at its bound "
                f"{math.degrees(at):.0f} deg",
            )
        )
    centre_T, conn_T = model.frames_full(poses)
    for i, j in _apart_pairs(space):
        d = float(np.linalg.norm(centre_T[i, :3, 3] - centre_T[j, :3, 3]))
        candidates.append(
            ((d - 2 * L) / L, f"the bodies of {ids[i]!r} and {ids[j]!r} ({d:.0f} mm apart)")
        )
    faces = conn_T[space.affected]
    height = faces[..., 2, 3] - TABLE_I.connector_radius_mm * np.sqrt(
        np.maximum(0.0, 1.0 - faces[..., 2, 2] ** 2)
    )
    for conn in model.topology.connections:  # a face on a dock sits on the plane
        for a, b in ((conn.a, conn.b), (conn.b, conn.a)):
            if b.is_dock and not a.is_dock and model.topology.index_of(a.node) in space.affected:
                k = space.affected.index(model.topology.index_of(a.node))
                height[k, CONNECTORS.index(str(a.connector))] = np.inf
    low = np.unravel_index(int(np.argmin(height)), height.shape)
    candidates.append(
        (
            float(height[low]) / L,
            f"the base plane (connector {ids[space.affected[low[0]]]}.{CONNECTORS[low[1]]})",
        )
    )
    distance, bound = reach_bound_mm(space, end, target)
    candidates.append(((bound - distance) / L, f"the chain's length ({bound:.0f} mm)"))
    slack, name = min(candidates)
    problem = space.first_problem(q)
    if slack > ACTIVE_SLACK_RAD:
        if problem is not None and "collide" in problem:
            return "a collision between module bodies (the collision body model)"
        return (
            "no limit (every slack above "
            f"{math.degrees(ACTIVE_SLACK_RAD):g} deg at the nearest state: inverse "
            "kinematics found no better state)"
        )
    return name
