"""The state space of one joint motion: which pose parameters move, and what is valid.

A motion moves some modules' pose parameters (the *variables*; five per module at
most) and carries their subtrees. Closed loops stay closed exactly by holding fixed
the parameters that place the loop's connectors (:func:`frozen_parameters`): where a
loop passes through a module's connectors X and Y, their relative frame must not
change. A connector's frame in {O} depends on role A's elevation alone for role A,
and on all four B and C parameters for roles B and C (each one's x axis points at the
other, its Outer partner); role D, the input, is fixed in {O}.

A state is valid when every moving module passes the four constraints (with the
planning margin below 180 deg), nothing collides (:mod:`planner.collide`), and every
loop through a moved module still closes.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass, field
from functools import cached_property
from typing import Final

import numpy as np
import numpy.typing as npt

from kinematics._types import BoolArray, FloatArray, Poses
from kinematics.alignment import measure_alignment
from kinematics.collision import BodyModel
from kinematics.constraints import DEFAULT_LIMITS, ConstraintLimits, valid_poses
from kinematics.workspace import pose_box
from planner.assembly import AssemblyModel
from planner.collide import PLANNING_BODY, Collider
from topology.parts import Connection

__all__ = [
    "PLANNING_LIMITS",
    "POSE_LOWER",
    "POSE_UPPER",
    "MotionSpace",
    "closure_errors",
    "frozen_parameters",
    "subtree_of",
]

#: The planning margin below 180 deg (docs/model.md: x_P is undefined at 180).
PLANNING_LIMITS: Final = ConstraintLimits(delta_max_rad=math.radians(175.0))
#: Bounds of the pose parameters (phi_A, phi_B, theta_B, phi_C, theta_C):
#: :func:`kinematics.workspace.pose_box` of Table I, the lower elevations 0.1 deg wider
#: (working poses sit exactly at 60 deg).
POSE_LOWER: Final = pose_box()[0] - np.radians([0.1, 0.1, 0.0, 0.1, 0.0])
POSE_UPPER: Final = pose_box()[1]
_ROLE_PARAMS: Final = {0: (0,), 1: (1, 2, 3, 4), 2: (1, 2, 3, 4), 3: ()}


def subtree_of(model: AssemblyModel, module: int) -> list[int]:
    """``module`` and its descendants in the spanning tree, parents first."""
    inside = {module}
    out = [module]
    for m in model.order:
        if int(model.parent[m]) in inside and int(m) not in inside:
            inside.add(int(m))
            out.append(int(m))
    return out


def _input_index(model: AssemblyModel, module: int) -> int:
    return int(np.flatnonzero(model.perm[module] == 3)[0])


def _chain_up(model: AssemblyModel, module: int, connector: int) -> list[tuple[int, int]]:
    """(module, connector the chain enters it by) from ``module`` up to its dock."""
    out: list[tuple[int, int]] = []
    m, c = module, connector
    while m >= 0:
        out.append((m, c))
        m, c = int(model.parent[m]), int(model.parent_connector[m])
    return out


def frozen_parameters(model: AssemblyModel) -> BoolArray:
    """(N, 5) True where a pose parameter must hold still to keep every loop closed.

    A loop runs from one end of its closing connection up the tree to the lowest
    common ancestor (or to the docks) and down to the other end; on each module it
    passes two connectors, whose relative frame is held.
    """
    frozen = np.zeros((model.n_modules, 5), dtype=bool)
    for loop in model.off_tree:
        side_a = _chain_up(model, loop.module_a, loop.connector_a)
        side_b = _chain_up(model, loop.module_b, loop.connector_b) if loop.module_b >= 0 else []
        where_b = {m: k for k, (m, _) in enumerate(side_b)}
        used: dict[int, set[int]] = {}
        for m, c in side_a:
            if m in where_b:  # the lowest common ancestor: two of its connectors
                used[m] = {c, side_b[where_b[m]][1]}
                side_b = side_b[: where_b[m]]
                break
            used[m] = {c, _input_index(model, m)}
        for m, c in side_b:
            used[m] = {c, _input_index(model, m)}
        for m, connectors in used.items():
            for c in connectors:
                frozen[m, list(_ROLE_PARAMS[int(model.perm[m][c])])] = True
    return frozen


def closure_errors(model: AssemblyModel, conn_T: FloatArray) -> FloatArray:
    """Per loop-closing connection, (position mm, axis rad, twist rad) errors; (K, 3).

    The measure is :func:`kinematics.alignment.measure_alignment` against the loop's
    deflection.
    """
    if not model.off_tree:
        return np.zeros((0, 3))
    a = np.stack([conn_T[loop.module_a, loop.connector_a] for loop in model.off_tree])
    b = np.stack(
        [
            loop.dock_T if loop.dock_T is not None else conn_T[loop.module_b, loop.connector_b]
            for loop in model.off_tree
        ]
    )
    m = measure_alignment(
        a, b, expected_quarters=[loop.deflection_quarters for loop in model.off_tree]
    )
    return np.stack([m.position_error_mm, m.axis_error_rad, m.deflection_error_rad], axis=-1)


@dataclass(eq=False)
class MotionSpace:
    """The variables of one motion and its validity test.

    Args:
        model: the topology's kinematic model.
        base_poses: (N, 5) the joint state the motion starts from.
        modules: the modules allowed to move (their non-frozen parameters move).
        extra: mated faces beyond the topology's connections, exempt from collision
            tests: released faces still touching, the connection about to be made.
        limits: module constraints of moving modules.
        body: the collision body model.
        min_centre_mm: module pairs whose centres must stay at least this far apart.

    Raises:
        StructureError: the extra faces cannot all be mated at once.
    """

    model: AssemblyModel
    base_poses: Poses
    modules: Sequence[int]
    extra: Sequence[Connection] = ()
    limits: ConstraintLimits = PLANNING_LIMITS
    body: BodyModel = PLANNING_BODY
    min_centre_mm: dict[tuple[int, int], float] = field(default_factory=dict)
    variables: npt.NDArray[np.int64] = field(init=False)
    moving: list[int] = field(init=False)
    affected: list[int] = field(init=False)
    linked: set[frozenset[int]] = field(init=False)
    collider: Collider = field(init=False)

    def __post_init__(self) -> None:
        self.base_poses = np.array(self.base_poses, dtype=np.float64)
        frozen = frozen_parameters(self.model)
        pairs = [(m, p) for m in sorted(set(self.modules)) for p in range(5) if not frozen[m, p]]
        self.variables = np.array(pairs, dtype=np.int64).reshape(-1, 2)
        self.moving = sorted({int(m) for m, _ in pairs})
        affected: set[int] = set()
        for m in self.moving:
            affected.update(subtree_of(self.model, m))
        self.affected = sorted(affected)
        topo = self.model.topology
        self.collider = Collider(topo, self.extra, self.body)
        self.linked = {
            frozenset((topo.index_of(c.a.node), topo.index_of(c.b.node)))
            for c in (*topo.connections, *self.extra)
            if not c.a.is_dock and not c.b.is_dock
        }
        if self.limits != DEFAULT_LIMITS and not np.all(
            valid_poses(self.base_poses[self.moving], self.limits)
        ):
            self.limits = DEFAULT_LIMITS  # the start sits in the margin: plan without it

    @property
    def dim(self) -> int:
        return len(self.variables)

    @property
    def lower(self) -> FloatArray:
        lo = POSE_LOWER[self.variables[:, 1]]
        return np.minimum(lo, self.q0)

    @property
    def upper(self) -> FloatArray:
        hi = POSE_UPPER[self.variables[:, 1]]
        return np.maximum(hi, self.q0)

    @property
    def q0(self) -> FloatArray:
        return self.base_poses[self.variables[:, 0], self.variables[:, 1]]

    def poses(self, q: npt.ArrayLike) -> Poses:
        """Full joint states (..., N, 5) for variable vectors (..., d)."""
        qa = np.asarray(q, dtype=np.float64)
        out = np.broadcast_to(self.base_poses, (*qa.shape[:-1], *self.base_poses.shape)).copy()
        out[..., self.variables[:, 0], self.variables[:, 1]] = qa
        return out

    def valid_batch(self, q: npt.ArrayLike) -> BoolArray:
        """Constraints, centre distances and collisions of states (B, d); (B,) booleans.

        Loops are not tested: they hold by construction (see :func:`first_problem`).
        """
        qa = np.atleast_2d(np.asarray(q, dtype=np.float64))
        poses = self.poses(qa)
        ok = np.all(valid_poses(poses[:, self.moving], self.limits), axis=-1)
        if not ok.any():
            return ok
        idx = np.flatnonzero(ok)
        centre_T, conn_T = self.model.frames_full(poses[idx])
        good = np.ones(len(idx), dtype=bool)
        for (i, j), d_min in self.min_centre_mm.items():
            good &= np.linalg.norm(centre_T[:, i, :3, 3] - centre_T[:, j, :3, 3], axis=-1) >= d_min
        if good.any():
            keep = np.flatnonzero(good)
            good[keep] = self.collider.free(centre_T[keep], conn_T[keep])
        ok[idx] = good
        return ok

    def is_valid(self, q: npt.ArrayLike) -> bool:
        """The test OMPL calls for one state (d,)."""
        return bool(self.valid_batch(np.asarray(q)[None])[0])

    def first_problem(self, q: npt.ArrayLike) -> str | None:
        """None when the state (d,) is valid, loops included; else what is wrong."""
        poses = self.poses(q)
        ids = self.model.topology.module_ids
        ok = valid_poses(poses[self.moving], self.limits)
        if not np.all(ok):
            return f"module {ids[self.moving[int(np.argmin(ok))]]!r} breaks a constraint"
        if not self.is_valid(q):
            return "bodies collide or come too near"
        if self.opens_loop(poses):
            return "a loop opens"
        return None

    def opens_loop(self, poses: Poses) -> bool:
        """Whether a loop's closure error at the joint state (N, 5) exceeds the start's.

        Against the start's own error: a measured state closes its loops only within the
        sensors' accuracy, and a motion must not open them further (1e-3 mm, 1e-5 rad).
        """
        if not self.model.off_tree:
            return False
        _, conn_T = self.model.frames(poses)
        err = closure_errors(self.model, conn_T) - self._closure_start
        return bool(np.any(err[:, 0] > 1e-3) or np.any(err[:, 1:] > 1e-5))

    @cached_property
    def _closure_start(self) -> FloatArray:
        """The loops' closure errors in the start state (K, 3)."""
        _, conn_T = self.model.frames(self.base_poses)
        return closure_errors(self.model, conn_T)
