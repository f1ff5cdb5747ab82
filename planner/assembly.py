"""The planner's fast kinematic model of one topology: world frames from pose parameters.

:class:`AssemblyModel` freezes what a topology fixes (spanning tree, inputs, docks,
deflections) into arrays, so that forward kinematics of many joint states, batch
first, is one compiled loop over the tree. It is the compiled variant of
:func:`kinematics.assembly.forward_kinematics` (the reference, which the tests hold it
to on random poses), built from the same ``dock_frame`` and ``mating_transform``;
the frame {O} of a module is the one of its input connector (role D).

Poses are the planner's state: (..., N, 5) pose parameters, module ``i`` relative to
its input connector ``model.input_connector[i]``.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass

import numba
import numpy as np
import numpy.typing as npt

from kinematics._types import FloatArray, Frames, Poses
from kinematics.assembly import dock_frame, mating_transform
from kinematics.constants import CONNECTOR_INDEX, CONNECTORS, OUTER_PARTNER, TABLE_I
from kinematics.constraints import pose_vectors_into
from kinematics.module import pose_to_slg, role_permutation, slg_to_pose
from topology.configuration import Configuration, Topology
from topology.errors import StructureError
from topology.parts import Port

__all__ = ["AssemblyModel", "OffTree"]

_PARTNER = np.array([CONNECTOR_INDEX[OUTER_PARTNER[c]] for c in CONNECTORS], dtype=np.int64)


@dataclass(frozen=True, slots=True)
class OffTree:
    """A locked connection not on the spanning tree (it closes a loop).

    ``module_b`` is -1 when the other end is a dock (``dock_T`` its frame).
    """

    module_a: int
    connector_a: int
    module_b: int
    connector_b: int
    deflection_quarters: int
    dock_T: Frames | None = None


@dataclass(frozen=True, eq=False)
class AssemblyModel:
    """Arrays of one topology for :meth:`frames`. Build with :meth:`of`.

    Attributes:
        topology: the topology described.
        order: (N,) module indices, parents first.
        parent: (N,) parent module index, -1 on a dock.
        parent_connector: (N,) the parent's physical connector index, -1 on a dock.
        root_T: (N, 4, 4) dock frame of modules on a dock (identity otherwise).
        mate_T: (N, 4, 4) ``Rz(deflection) Tz(L)`` of the connection to the parent.
        input_connector: per module, its physical input connector.
        perm: (N, 4) role index of each physical connector (see ``role_permutation``).
        off_tree: the locked loop-closing connections.
    """

    topology: Topology
    order: npt.NDArray[np.int64]
    parent: npt.NDArray[np.int64]
    parent_connector: npt.NDArray[np.int64]
    root_T: Frames
    mate_T: Frames
    input_connector: tuple[str, ...]
    perm: npt.NDArray[np.int64]
    off_tree: tuple[OffTree, ...]
    L_mm: float = TABLE_I.L_mm

    @classmethod
    def of(cls, topology: Topology, *, L_mm: float = TABLE_I.L_mm) -> AssemblyModel:
        """The model of ``topology``.

        Raises:
            StructureError: a module is not linked to a dock by locked connections.
        """
        tree = topology.tree
        if tree.unreached:
            ids = [topology.module_ids[i] for i in tree.unreached]
            raise StructureError(f"modules not linked to a dock: {ids}")
        n = len(topology.module_ids)
        parent = np.full(n, -1, dtype=np.int64)
        parent_connector = np.full(n, -1, dtype=np.int64)
        root_T = np.tile(np.eye(4), (n, 1, 1))
        mate_T = np.tile(np.eye(4), (n, 1, 1))
        inputs: list[str] = []
        perm = np.zeros((n, 4), dtype=np.int64)
        for i in range(n):
            conn = topology.connections[tree.parent_connection[i]]
            port = tree.parent_port[i]
            assert port is not None
            if port.is_dock:
                root_T[i] = dock_frame(topology.dock(port.node))
            else:
                parent[i] = tree.parent_module[i]
                parent_connector[i] = CONNECTOR_INDEX[str(port.connector)]
            mate_T[i] = mating_transform(conn.deflection_quarters, L_mm)
            inputs.append(str(tree.input_connector[i]))
            perm[i] = role_permutation(inputs[-1])
        return cls(
            topology=topology,
            order=np.array(tree.order, dtype=np.int64),
            parent=parent,
            parent_connector=parent_connector,
            root_T=root_T,
            mate_T=mate_T,
            input_connector=tuple(inputs),
            perm=perm,
            off_tree=_off_tree(topology),
            L_mm=L_mm,
        )

    @property
    def n_modules(self) -> int:
        return len(self.input_connector)

    def poses_of(self, configuration: Configuration) -> tuple[Poses, FloatArray]:
        """Pose parameters (N, 5) of a configuration's joint states, and the residuals (N,)."""
        slg = configuration.slg_rad
        poses = np.empty((self.n_modules, 5))
        residual = np.empty(self.n_modules)
        for c in CONNECTORS:
            rows = [i for i, inp in enumerate(self.input_connector) if inp == c]
            if rows:
                poses[rows], residual[rows] = slg_to_pose(slg[rows], c)
        return poses, residual

    def slg_of(self, poses: npt.ArrayLike, modules: Sequence[int] | None = None) -> FloatArray:
        """Physical SLG angles (..., M, 6) of pose parameters (..., M, 5).

        ``modules`` names the module index of each of the M rows (default: all N).
        """
        p = np.asarray(poses, dtype=np.float64)
        index = list(range(self.n_modules)) if modules is None else list(modules)
        out = np.empty((*p.shape[:-1], 6))
        for c in CONNECTORS:
            rows = [k for k, i in enumerate(index) if self.input_connector[i] == c]
            if rows:
                out[..., rows, :] = pose_to_slg(p[..., rows, :], c)
        return out

    def frames(self, poses: npt.ArrayLike) -> tuple[FloatArray, Frames]:
        """World centres (..., N, 3) and connector frames (..., N, 4, 4, 4) (A, B, C, D).

        Args:
            poses: (..., N, 5) pose parameters in rad.
        """
        centre_T, conn_T = self.frames_full(poses)
        return np.ascontiguousarray(centre_T[..., :3, 3]), conn_T

    def frames_full(self, poses: npt.ArrayLike) -> tuple[Frames, Frames]:
        """World centre frames {O} (..., N, 4, 4) and connector frames (..., N, 4, 4, 4)."""
        p = np.asarray(poses, dtype=np.float64)
        batch = p.shape[:-2]
        flat = np.ascontiguousarray(p.reshape(-1, self.n_modules, 5))
        centre_T = np.empty((flat.shape[0], self.n_modules, 4, 4))
        conn_T = np.empty((flat.shape[0], self.n_modules, 4, 4, 4))
        _fk(
            flat,
            self.order,
            self.parent,
            self.parent_connector,
            self.root_T,
            self.mate_T,
            self.perm,
            _PARTNER,
            self.L_mm,
            centre_T,
            conn_T,
        )
        return (
            centre_T.reshape(*batch, self.n_modules, 4, 4),
            conn_T.reshape(*batch, self.n_modules, 4, 4, 4),
        )

    def port_frame(self, conn_T: Frames, port: Port) -> Frames:
        """The (..., 4, 4) world frame of a module port from :meth:`frames` output."""
        if port.connector is None:
            return dock_frame(self.topology.dock(port.node))
        i = self.topology.index_of(port.node)
        return conn_T[..., i, CONNECTOR_INDEX[port.connector], :, :]


def _off_tree(topology: Topology) -> tuple[OffTree, ...]:
    out: list[OffTree] = []
    for ci in topology.tree.off_tree:
        conn = topology.connections[ci]
        if not conn.locked:
            continue
        a, b = conn.a, conn.b
        if a.is_dock:
            a, b = b, a
        ia, ca = topology.index_of(a.node), CONNECTOR_INDEX[str(a.connector)]
        if b.is_dock:
            dock_T = dock_frame(topology.dock(b.node))
            out.append(OffTree(ia, ca, -1, -1, conn.deflection_quarters, dock_T))
        else:
            ib, cb = topology.index_of(b.node), CONNECTOR_INDEX[str(b.connector)]
            out.append(OffTree(ia, ca, ib, cb, conn.deflection_quarters))
    return tuple(out)


@numba.njit(cache=True, inline="always")
def _matmul4(a: FloatArray, b: FloatArray, out: FloatArray) -> None:
    for r in range(4):
        for c in range(4):
            s = 0.0
            for k in range(4):
                s += a[r, k] * b[k, c]
            out[r, c] = s


@numba.njit(cache=True)
def _local_frames(
    pose: FloatArray, perm: npt.NDArray[np.int64], partner: npt.NDArray[np.int64], L: float
) -> FloatArray:
    """(4, 4, 4) connector frames in {O} of physical connectors A..D."""
    role = np.empty((4, 3))
    pose_vectors_into(pose, role)
    out = np.zeros((4, 4, 4))
    for k in range(4):
        p = role[perm[k]]
        q = role[perm[partner[k]]]
        d = p[0] * q[0] + p[1] * q[1] + p[2] * q[2]
        x0, x1, x2 = q[0] - d * p[0], q[1] - d * p[1], q[2] - d * p[2]
        n = math.sqrt(x0 * x0 + x1 * x1 + x2 * x2)
        n = n if n > 1e-12 else 1e-12
        x0, x1, x2 = x0 / n, x1 / n, x2 / n
        y0 = p[1] * x2 - p[2] * x1
        y1 = p[2] * x0 - p[0] * x2
        y2 = p[0] * x1 - p[1] * x0
        f = out[k]
        f[0, 0], f[1, 0], f[2, 0] = x0, x1, x2
        f[0, 1], f[1, 1], f[2, 1] = y0, y1, y2
        f[0, 2], f[1, 2], f[2, 2] = p[0], p[1], p[2]
        f[0, 3], f[1, 3], f[2, 3] = L * p[0], L * p[1], L * p[2]
        f[3, 3] = 1.0
    return out


# A second assembly kinematics on purpose: it runs inside the compiled IK residual;
# kinematics.assembly.forward_kinematics is the reference it is tested against.
@numba.njit(cache=True)
def _fk(
    poses: FloatArray,
    order: npt.NDArray[np.int64],
    parent: npt.NDArray[np.int64],
    parent_connector: npt.NDArray[np.int64],
    root_T: FloatArray,
    mate_T: FloatArray,
    perm: npt.NDArray[np.int64],
    partner: npt.NDArray[np.int64],
    L: float,
    centre_T: FloatArray,
    conn_T: FloatArray,
) -> None:
    attach = np.empty((4, 4))
    for b in range(poses.shape[0]):
        for i in order:
            if parent[i] < 0:
                attach[:, :] = root_T[i]
            else:
                attach[:, :] = conn_T[b, parent[i], parent_connector[i]]
            _matmul4(attach, mate_T[i], centre_T[b, i])
            local = _local_frames(poses[b, i], perm[i], partner, L)
            for k in range(4):
                _matmul4(centre_T[b, i], local[k], conn_T[b, i, k])
