"""Forward kinematics of assemblies: world frames of every module and connector.

From the docks along the configuration's deterministic spanning tree
(:mod:`topology.tree`) with docs/model.md's mating rule: a child's centre frame is
``T_child = T_parent F_P Rz(phi) Tz(L)``, and on a dock ``T = F_dock Rz(phi) Tz(L)``,
where ``F_P`` is the parent connector's outward frame and ``phi`` the deflection. Each
module's frame {O} is relative to its input connector; its connector frames are keyed
by physical connector. Every connection, on the tree or off it, gets its closure
error (:mod:`kinematics.alignment`): zero by construction on the tree, the loop's
mismatch off it.

Batch-first: joint states of shape (..., N, 6) give frames of shape (..., N, 4, 4).

>>> fk = forward_kinematics(cfg)                       # doctest: +SKIP
>>> fk.centers_mm.shape, fk.connector_frames.shape     # doctest: +SKIP
((3, 3), (3, 4, 4, 4))
"""

from __future__ import annotations

from dataclasses import dataclass
from functools import cache
from typing import Any, Literal

import numpy as np
import numpy.typing as npt

from kinematics._types import FloatArray, Frames, Poses
from kinematics.alignment import Alignment, measure_alignment
from kinematics.constants import CONNECTOR_INDEX, TABLE_I, ModuleGeometry
from kinematics.module import (
    connector_frames,
    pose_to_slg,
    role_permutation,
    slg_permutation,
    slg_to_pose,
)
from topology.configuration import Configuration, Topology
from topology.errors import StructureError
from topology.parts import Dock, Port

__all__ = [
    "AssemblyPose",
    "dock_frame",
    "forward_kinematics",
    "joint_states_from_poses",
    "mating_transform",
]


def dock_frame(dock: Dock) -> Frames:
    """The (4, 4) world frame of a dock: columns x, y = z x x, z, origin (mm)."""
    frame = np.eye(4)
    z, x = np.array(dock.z_axis), np.array(dock.x_axis)
    frame[:3, 0], frame[:3, 1], frame[:3, 2] = x, np.cross(z, x), z
    frame[:3, 3] = dock.position_mm
    return frame


@cache
def mating_transform(quarters: int, L_mm: float = TABLE_I.L_mm) -> Frames:
    """``Rz(quarters * 90 deg) Tz(L)``: from a parent's connector frame to the child's
    centre frame. Read-only (4, 4)."""
    c, s = [(1, 0), (0, 1), (-1, 0), (0, -1)][quarters % 4]
    out = np.array([[c, -s, 0, 0], [s, c, 0, 0], [0, 0, 1, L_mm], [0, 0, 0, 1]], dtype=float)
    out.setflags(write=False)
    return out


@dataclass(frozen=True)
class AssemblyPose:
    """World geometry of a configuration (batch shape ``...`` from the joint states).

    Attributes:
        configuration: the configuration (its topology and tree index everything).
        module_frames: (..., N, 4, 4) world frame {O} of each module (relative to its
            input connector): rotation columns are the module frame's axes.
        connector_frames: (..., N, 4, 4, 4) world frames F_P of the physical
            connectors A, B, C, D of each module.
        poses_rad: (..., N, 5) pose parameters relative to each module's input.
        pose_residual_rad: (..., N) RMS residual of the least-squares fit of the six
            SLG angles (0 when poses were given).
        closure: alignment of the two ends of every connection, in
            ``configuration.connections`` order, shape (..., K); see
            :class:`~kinematics.alignment.Alignment`.
    """

    configuration: Configuration
    module_frames: Frames
    connector_frames: Frames
    poses_rad: Poses
    pose_residual_rad: FloatArray
    closure: Alignment

    @property
    def centers_mm(self) -> FloatArray:
        """(..., N, 3) module centres in the world (mm)."""
        return self.module_frames[..., :3, 3]

    @property
    def rotations(self) -> FloatArray:
        """(..., N, 3, 3) module rotations (columns: the module frame's axes)."""
        return self.module_frames[..., :3, :3]

    def port_frame(self, port: Port) -> Frames:
        """(..., 4, 4) world frame of a module's connector or of a dock."""
        topo = self.configuration.topology
        if port.connector is None:
            return np.broadcast_to(
                dock_frame(topo.dock(port.node)), (*self.module_frames.shape[:-3], 4, 4)
            )
        i = topo.index_of(port.node)
        return self.connector_frames[..., i, CONNECTOR_INDEX[port.connector], :, :]

    def alignment(self, a: Port, b: Port) -> Alignment:
        """How far faces ``a`` and ``b`` (module connectors or docks) are from mating,
        with the nearest deflection; batch shape (...)."""
        return measure_alignment(self.port_frame(a), self.port_frame(b))


@dataclass(frozen=True)
class _Plan:
    """Index arrays for the forward kinematics of one topology (cached on it)."""

    unreached: npt.NDArray[np.intp]  # modules linked to no dock (no geometry)
    slg_perm: npt.NDArray[np.intp]  # (N, 6) physical -> role SLG order per module
    role_perm: npt.NDArray[np.intp]  # (N, 4) role -> physical connector order
    roots: npt.NDArray[np.intp]  # modules on docks
    root_frames: Frames  # (R, 4, 4) F_dock Rz(phi) Tz(L)
    # per tree level below the docks: (modules, their parents, indices into inner), as
    # ints for a level of one module (plain indexing is cheaper than fancy indexing)
    levels: tuple[tuple[Any, Any, Any], ...]
    inner_parent: npt.NDArray[np.intp]  # (M,) parent module of each non-root module
    inner_connector: npt.NDArray[np.intp]  # (M,) parent connector index
    inner_step: Frames  # (M, 4, 4) Rz(phi) Tz(L)
    end_module: npt.NDArray[np.intp]  # (2, K) module index of each end (0 on a dock)
    end_connector: npt.NDArray[np.intp]  # (2, K)
    end_dock: npt.NDArray[np.bool_]  # (2, K)
    end_dock_frame: Frames  # (2, K, 4, 4)
    expected_quarters: npt.NDArray[np.intp]  # (K,)


def _plan(configuration: Configuration, L_mm: float) -> _Plan:
    topo = configuration.topology
    return topo.derived(f"kinematics.assembly.plan:{L_mm!r}", lambda t: _build_plan(t, L_mm))


def _build_plan(topo: Topology, L_mm: float) -> _Plan:
    tree = topo.tree
    inputs = [c or "D" for c in tree.input_connector]
    step = {
        m: mating_transform(topo.connections[tree.parent_connection[m]].deflection_quarters, L_mm)
        for m in tree.order
    }
    roots = [m for m in tree.order if tree.parent_module[m] < 0]
    inner = [m for m in tree.order if tree.parent_module[m] >= 0]
    root_frames = [dock_frame(topo.dock(_port(tree.parent_port[m]).node)) @ step[m] for m in roots]
    conns = topo.connections
    ends = [[c.a for c in conns], [c.b for c in conns]]
    return _Plan(
        unreached=np.array(tree.unreached, dtype=np.intp),
        slg_perm=np.array([slg_permutation(c) for c in inputs], dtype=np.intp).reshape(-1, 6),
        role_perm=np.array([role_permutation(c) for c in inputs], dtype=np.intp).reshape(-1, 4),
        roots=np.array(roots, dtype=np.intp),
        root_frames=np.array(root_frames).reshape(-1, 4, 4),
        levels=_levels(tree.depth, inner, tree.parent_module),
        inner_parent=np.array([tree.parent_module[m] for m in inner], dtype=np.intp),
        inner_connector=np.array(
            [CONNECTOR_INDEX[_port(tree.parent_port[m]).connector or "D"] for m in inner],
            dtype=np.intp,
        ),
        inner_step=np.array([step[m] for m in inner]).reshape(-1, 4, 4),
        end_module=np.array(
            [[0 if p.is_dock else topo.index_of(p.node) for p in e] for e in ends], dtype=np.intp
        ).reshape(2, -1),
        end_connector=np.array(
            [[CONNECTOR_INDEX[p.connector or "D"] for p in e] for e in ends], dtype=np.intp
        ).reshape(2, -1),
        end_dock=np.array([[p.is_dock for p in e] for e in ends], dtype=bool).reshape(2, -1),
        end_dock_frame=np.array(
            [[dock_frame(topo.dock(p.node)) if p.is_dock else np.eye(4) for p in e] for e in ends]
        ).reshape(2, -1, 4, 4),
        expected_quarters=np.array([c.deflection_quarters for c in conns], dtype=np.intp),
    )


def _levels(
    depth: tuple[int, ...], inner: list[int], parent: tuple[int, ...]
) -> tuple[tuple[Any, Any, Any], ...]:
    by_depth: dict[int, list[tuple[int, int, int]]] = {}
    for k, m in enumerate(inner):
        by_depth.setdefault(depth[m], []).append((m, parent[m], k))
    levels: list[tuple[Any, Any, Any]] = []
    for d in sorted(by_depth):
        rows = by_depth[d]
        if len(rows) == 1:
            levels.append(rows[0])
        else:
            modules, parents, ks = (np.array(col, dtype=np.intp) for col in zip(*rows, strict=True))
            levels.append((modules, parents, ks))
    return tuple(levels)


def _port(port: Port | None) -> Port:
    assert port is not None  # reached modules always have a parent port
    return port


def forward_kinematics(
    configuration: Configuration | Topology,
    *,
    slg_rad: npt.ArrayLike | None = None,
    poses_rad: npt.ArrayLike | None = None,
    geometry: ModuleGeometry = TABLE_I,
    unlinked: Literal["raise", "nan"] = "raise",
) -> AssemblyPose:
    """World frames of every module and connector, and the closure of every connection.

    This is the reference assembly kinematics: the planner's compiled
    :class:`planner.assembly.AssemblyModel` is tested against it, and the simulator,
    the collision model and ``modur fk`` use it.

    Args:
        configuration: topology and (by default) joint states; a bare topology needs
            ``slg_rad`` or ``poses_rad``.
        slg_rad: optional (..., N, 6) joint states replacing the configuration's (a
            batch, e.g. the samples of a motion), module order of ``module_ids``.
        poses_rad: optional (..., N, 5) pose parameters relative to each module's
            input connector instead of SLG angles (skips the least-squares fit).
        geometry: module dimensions (L).
        unlinked: what a module linked to no dock gets: an error (``"raise"``) or NaN
            frames, poses and residuals (``"nan"``, for the simulator, which reports
            such modules itself).

    Raises:
        StructureError: a module is not linked to a dock through locked connections
            (with ``unlinked="raise"``), or joint states of the wrong shape.
        PoseInputError: joint states that are not finite.
    """
    if isinstance(configuration, Topology):
        if slg_rad is None and poses_rad is None:
            raise StructureError("forward_kinematics of a topology needs slg_rad or poses_rad")
        n_modules = len(configuration.module_ids)
        configuration = Configuration(configuration, np.zeros((n_modules, 6)))
    plan = _plan(configuration, geometry.L_mm)
    if plan.unreached.size and unlinked == "raise":
        names = ", ".join(repr(configuration.module_ids[i]) for i in plan.unreached)
        raise StructureError(f"not linked to any dock by locked connections: {names}")
    n = len(configuration.module_ids)
    rows = np.arange(n)[:, None]
    if poses_rad is None:
        slg = np.asarray(configuration.slg_rad if slg_rad is None else slg_rad, dtype=np.float64)
        if slg.shape[-2:] != (n, 6):
            raise StructureError(f"joint states must have shape (..., {n}, 6), got {slg.shape}")
        # One least-squares call for all modules: permute each to its roles first.
        poses, residual = slg_to_pose(slg[..., rows, plan.slg_perm], "D")
    else:
        poses = np.asarray(poses_rad, dtype=np.float64)
        if poses.shape[-2:] != (n, 5):
            raise StructureError(f"poses must have shape (..., {n}, 5), got {poses.shape}")
        residual = np.zeros(poses.shape[:-1])
    if plan.unreached.size:
        poses, residual = poses.copy(), residual.copy()
        poses[..., plan.unreached, :] = np.nan
        residual[..., plan.unreached] = np.nan
    local = connector_frames(poses, "D", L_mm=geometry.L_mm)[..., rows, plan.role_perm, :, :]
    frames = _chain(plan, local)
    world = frames[..., :, None, :, :] @ local
    return AssemblyPose(configuration, frames, world, poses, residual, _closures(plan, world))


def _chain(plan: _Plan, local: Frames) -> Frames:
    """Module frames (..., N, 4, 4), parents before children."""
    if plan.unreached.size:
        frames = np.full((*local.shape[:-3], 4, 4), np.nan)
    else:
        frames = np.empty((*local.shape[:-3], 4, 4))
    frames[..., plan.roots, :, :] = plan.root_frames
    # the parent's connector frame times Rz(phi) Tz(L), for all children at once
    inner = local[..., plan.inner_parent, plan.inner_connector, :, :] @ plan.inner_step
    for modules, parents, ks in plan.levels:
        frames[..., modules, :, :] = frames[..., parents, :, :] @ inner[..., ks, :, :]
    return frames


def _closures(plan: _Plan, world: Frames) -> Alignment:
    ends = world[..., plan.end_module, plan.end_connector, :, :]  # (..., 2, K, 4, 4)
    ends = np.where(plan.end_dock[..., None, None], plan.end_dock_frame, ends)
    return measure_alignment(
        ends[..., 0, :, :, :], ends[..., 1, :, :, :], expected_quarters=plan.expected_quarters
    )


def joint_states_from_poses(
    configuration: Configuration, poses_rad: npt.ArrayLike, *, geometry: ModuleGeometry = TABLE_I
) -> FloatArray:
    """The (..., N, 6) physical SLG angles of pose parameters (..., N, 5) given, as in
    :attr:`AssemblyPose.poses_rad`, relative to each module's input connector on the
    configuration's spanning tree. The inverse of the fit in :func:`forward_kinematics`.
    """
    plan = _plan(configuration, geometry.L_mm)
    if plan.unreached.size:
        names = ", ".join(repr(configuration.module_ids[i]) for i in plan.unreached)
        raise StructureError(f"not linked to any dock by locked connections: {names}")
    poses = np.asarray(poses_rad, dtype=np.float64)
    n = len(configuration.module_ids)
    if poses.shape[-2:] != (n, 5):
        raise StructureError(f"poses must have shape (..., {n}, 5), got {poses.shape}")
    role_slg = pose_to_slg(poses, "D")
    physical = np.empty_like(role_slg)
    physical[..., np.arange(n)[:, None], plan.slg_perm] = role_slg
    return physical
