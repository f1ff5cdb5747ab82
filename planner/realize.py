"""Realisation: joint states that make a topology a valid configuration.

A person writes a goal as a topology (which connector meets which, at what
deflection); the robot needs six SLG angles per module. :func:`realize` finds them:
every loop closed (released connections too: their faces still touch), no two modules
overlapping, nothing below the base plane, every module inside its workspace (the four
constraints), with margins from the constraints preferred so that the robot can leave
the shape again. The same topology and seed give the same joint states.

Two stages, on pose parameters relative to each module's input connector:

1. *Growing the tree.* Modules are placed parents first (the spanning tree's order).
   For each, a batch of candidate shapes (around the regular tetrahedron, drawn from
   the seed, only shapes with the preferred margins) is tried at once: the modules
   placed so far must stay collision-free with the planning clearance
   (:data:`planner.collide.PLANNING_BODY`), and the faces the module hands on to its
   children must leave room for them (their centres clear of the base plane and of
   the modules placed). The candidate with the best margins and room wins.
2. *Closing the loops* (only when the topology has any): bounded least squares on all
   free modules' poses (:func:`planner.ik.solve_ik`), the residual being the off-tree
   faces' misalignment, penalties on constraint margins short of their target, on
   module centres nearer than ``1.6 L`` that are not joined and on centres near the
   base plane, and a weak pull towards the grown tree.

Every result is judged by the exact predicates (:func:`kinematics.assembly_validation.
assembly_valid` with the planning clearance). When nothing is found,
:class:`~topology.errors.GeometryError` names the loop that cannot close or the
constraint that stays broken (a quick check first: docks further apart than the
modules between them can reach, a dock that holds its module below the base plane).
"""

from __future__ import annotations

import math
import time
from collections.abc import Mapping
from dataclasses import dataclass

import numpy as np
import numpy.typing as npt

from kinematics._types import FloatArray
from kinematics.assembly import (
    AssemblyPose,
    forward_kinematics,
    joint_states_from_poses,
)
from kinematics.assembly_validation import assembly_valid, geometry_problems
from kinematics.constants import CONNECTOR_INDEX, TABLE_I
from kinematics.module import slg_to_pose
from planner.collide import PLANNING_BODY, PLANNING_CLEARANCE_MM, Collider
from planner.ik import IkOptions, solve_ik
from planner.margins import N_MARGINS, pose_margins
from planner.realize_checks import impossible_reasons
from topology.configuration import Configuration, Topology
from topology.convert import topology_from_document
from topology.document import ConfigurationDocument
from topology.errors import GeometryError, InputError

__all__ = ["RealizeOptions", "realize", "realize_document"]

L = TABLE_I.L_mm
#: The regular tetrahedron's pose relative to input D (deg): A, B, C at 19.47 deg
#: elevation, 120 deg apart. The shape with the largest margins.
TETRAHEDRON_DEG = (19.47, 19.47, 240.0, 19.47, 120.0)
_POOL = 512  # candidate shapes drawn per run
_NEAR_MM = 1.6 * L  # unjoined module centres nearer than this are pushed apart
_FLOOR_MM = 0.95 * L  # centres of modules not on a dock are kept above this
_STEPS_PER_MODULE = 8  # placements tried per module (backtracking included)
_RISE_WEIGHT = 2.0  # per mm the children rise: trees grow up, away from the base
# Two bodies further apart than this between their centres cannot touch.
_NEIGHBOUR_MM = 2 * PLANNING_BODY.bound_mm + PLANNING_CLEARANCE_MM + 1.0
_KEEP = 6  # candidates a module keeps for when its children get stuck
_ROOM_MM = 2.0 * L  # a child's centre is kept this far from every centre fixed so far
_MARGIN_WEIGHT = 400.0  # mm per rad of a constraint margin short of its target
_PULL_WEIGHT = 0.02 * L  # mm per rad away from the grown tree


@dataclass(frozen=True, kw_only=True)
class RealizeOptions:
    """How hard to look.

    Attributes:
        seed: every random choice derives from it.
        attempts: times the tree is grown (and its loops closed) afresh.
        candidates: shapes tried per module while growing the tree.
        margin_deg: the margin from the clearance constraints a shape should keep
            (degrees; the edge limits get none: a triangle of three mutually joined
            modules needs 60 deg exactly).
        spread_deg: standard deviation of the candidate shapes around the tetrahedron.
        time_limit_s: wall-clock limit of the whole search.
    """

    seed: int = 0
    attempts: int = 6
    candidates: int = 48
    margin_deg: float = 5.0
    spread_deg: float = 35.0
    time_limit_s: float = 10.0

    def __post_init__(self) -> None:
        for name in ("attempts", "candidates"):
            value = getattr(self, name)
            if not isinstance(value, int) or value < 1:
                raise InputError(f"{name} must be an integer >= 1, got {value!r}")
        if not isinstance(self.seed, int) or self.seed < 0:
            raise InputError(f"seed must be an integer >= 0, got {self.seed!r}")
        if not (math.isfinite(self.time_limit_s) and self.time_limit_s > 0):
            raise InputError(f"time_limit_s must be > 0, got {self.time_limit_s!r}")


@dataclass
class _Problem:
    topology: Topology
    probe: Configuration  # the topology with placeholder joint states, for FK
    fixed: dict[int, FloatArray]  # module index -> its given pose
    margin_rad: float
    off_tree: tuple[int, ...]


def realize(
    topology: Topology,
    *,
    options: RealizeOptions | None = None,
    fixed_slg_rad: Mapping[str, npt.ArrayLike] | None = None,
    name: str | None = None,
) -> Configuration:
    """Joint states for ``topology`` that make it a valid configuration.

    Args:
        topology: the structure (every module linked to a dock).
        options: see :class:`RealizeOptions`.
        fixed_slg_rad: modules whose joint states are given (six SLG angles, rad,
            physical order); they are kept.
        name: the configuration's name.

    Raises:
        StructureError: a module is not linked to a dock.
        GeometryError: no realisation found; ``problems`` names the loop that does
            not close or the constraint broken in the best attempt (or why none can
            exist: a loop between docks out of reach, a module held below the plane).
    """
    options = options or RealizeOptions()
    n = len(topology.module_ids)
    probe = Configuration(topology, np.full((n, 6), 2.0))
    forward_kinematics(probe, poses_rad=np.zeros((n, 5)))  # StructureError if unlinked
    fixed = {
        topology.index_of(m): slg_to_pose(np.asarray(v, dtype=np.float64), _input(topology, m))[0]
        for m, v in (fixed_slg_rad or {}).items()
    }
    impossible = impossible_reasons(topology)
    if impossible:
        raise GeometryError("the topology cannot be realised", impossible)
    problem = _Problem(
        topology, probe, fixed, math.radians(options.margin_deg), topology.tree.off_tree
    )
    deadline = time.perf_counter() + options.time_limit_s
    best: tuple[float, FloatArray] | None = None
    for attempt in range(options.attempts):
        rng = np.random.default_rng([options.seed, attempt])
        poses = _grow(problem, rng, options, deadline)
        if poses is None:
            if time.perf_counter() > deadline:
                break
            continue
        if problem.off_tree:
            poses, score = _close_loops(problem, poses, rng, deadline)
            if score > 0.0:
                if best is None or score < best[0]:
                    best = (score, poses)
                if time.perf_counter() > deadline:
                    break
                continue
        slg = joint_states_from_poses(probe, poses)
        return Configuration(topology, slg, name=name)
    timed_out = time.perf_counter() > deadline
    raise GeometryError("no realisation found", _failure(problem, best, options, timed_out))


def realize_document(
    document: ConfigurationDocument, *, options: RealizeOptions | None = None
) -> Configuration:
    """:func:`realize` for a configuration document: its topology, keeping the joint
    states it gives, named as it is.

    Raises:
        StructureError: the document's structural problems, all with their JSON paths.
        GeometryError: see :func:`realize`.
    """
    given = {
        m.id: np.radians(np.asarray(m.slg_deg, dtype=np.float64))
        for m in document.modules
        if m.slg_deg is not None
    }
    topology = topology_from_document(document)
    return realize(topology, options=options, fixed_slg_rad=given, name=document.name)


def _input(topology: Topology, module_id: str) -> str:
    return topology.input_connector(module_id) or "D"


# --------------------------------------------------------------------- growing
def _pool(rng: np.random.Generator, options: RealizeOptions, margin_rad: float) -> FloatArray:
    """Candidate shapes near the tetrahedron with the preferred margins, best first."""
    centre = np.radians(TETRAHEDRON_DEG)
    draws = centre + rng.normal(0.0, math.radians(options.spread_deg), (_POOL, 5))
    draws[0] = centre
    score = _margin_score(draws)
    keep = draws[score >= margin_rad]
    return keep if len(keep) else draws[:1]


def _margin_score(poses: FloatArray) -> FloatArray:
    """Smallest clearance margin of each pose (rad); edge limits count when broken."""
    m = pose_margins(poses)
    edge = np.min(m[..., :12], axis=-1)
    clear = np.min(m[..., 12 : N_MARGINS - 1], axis=-1)
    return np.where(edge < 0, edge, clear)


def _grow(
    problem: _Problem, rng: np.random.Generator, options: RealizeOptions, deadline: float
) -> FloatArray | None:
    """Poses of every module, the tree grown parents first; None when stuck.

    Each module keeps its collision-free candidates, best first; a module with none
    left sends the search back to its parent, which takes its next candidate (the
    modules after the parent are placed again).
    """
    topo = problem.topology
    tree = topo.tree
    order = tree.order
    where = {m: k for k, m in enumerate(order)}
    pool = _pool(rng, options, problem.margin_rad)
    poses = np.tile(pool[0], (len(topo.module_ids), 1))
    for m, pose in problem.fixed.items():
        poses[m] = pose
    ranked: dict[int, list[FloatArray]] = {}
    k, steps = 0, 0
    while k < len(order):
        steps += 1
        if steps > _STEPS_PER_MODULE * len(order) or time.perf_counter() > deadline:
            return None
        m = order[k]
        if m not in ranked:
            ranked[m] = _ranked(problem, pool, poses, list(order[: k + 1]), rng, options)
        if ranked[m]:
            poses[m] = ranked[m][0]
            k += 1
            continue
        parent = tree.parent_module[m]
        if parent < 0:
            return None
        k = where[parent]
        for later in order[k + 1 :]:
            ranked.pop(later, None)
        ranked[parent].pop(0)
    return poses


def _ranked(
    problem: _Problem,
    pool: FloatArray,
    poses: FloatArray,
    placed: list[int],
    rng: np.random.Generator,
    options: RealizeOptions,
) -> list[FloatArray]:
    """The last placed module's collision-free candidate shapes, best first."""
    topo = problem.topology
    tree = topo.tree
    m = placed[-1]
    if m in problem.fixed:
        choices = problem.fixed[m][None]
    else:
        picks = rng.choice(len(pool), size=min(options.candidates, len(pool)), replace=False)
        choices = pool[np.unique(np.concatenate([[0], picks]))]
    batch = np.repeat(poses[None], len(choices), axis=0)
    batch[:, m] = choices
    fk = forward_kinematics(problem.probe, poses_rad=batch)
    free = _prefix_free(topo, placed, fk)
    known = [r for r in tree.order if tree.parent_module[r] < 0]
    for p in placed:
        known += tree.children(p)
    children = tree.children(m)
    room, rise = _room(topo, children, known, m, fk)
    score = _margin_score(choices) * L + 10.0 * np.minimum(room, 0.0) + 0.05 * np.minimum(room, L)
    score += _RISE_WEIGHT * rise
    best = np.argsort(-score, kind="stable")
    return [choices[i] for i in best if free[i]][:_KEEP]


def _prefix_free(topo: Topology, placed: list[int], fk: AssemblyPose) -> npt.NDArray[np.bool_]:
    """(B,) True where the last placed module collides with nothing placed.

    Only the modules placed near it are tested (the others were tested before and do
    not move; beyond ``_NEIGHBOUR_MM`` between centres two bodies cannot touch)."""
    m = placed[-1]
    centres = fk.centers_mm[0]
    near = [p for p in placed if np.linalg.norm(centres[p] - centres[m]) < _NEIGHBOUR_MM]
    ids = [topo.module_ids[i] for i in near]
    inside = set(ids) | set(topo.dock_ids)
    conns = tuple(c for c in topo.connections if c.a.node in inside and c.b.node in inside)
    sub = Topology(tuple(ids), topo.docks, conns)
    collider = Collider(sub, body=PLANNING_BODY)
    idx = np.array(near)
    free: npt.NDArray[np.bool_] = collider.free(
        fk.module_frames[:, idx], fk.connector_frames[:, idx]
    )
    return free


def _room(
    topo: Topology, children: tuple[int, ...], known: list[int], m: int, fk: AssemblyPose
) -> tuple[FloatArray, FloatArray]:
    """(B,) mm of room the children of ``m`` have: the least of their centres' heights
    above the floor and their distances beyond ``_ROOM_MM`` from every module whose
    centre is already fixed (placed, or a child of a placed module); and (B,) how far
    their centres rise above ``m``'s on average (mm: growing up keeps room below)."""
    batch = fk.module_frames.shape[0]
    if not children:
        return np.full(batch, L), np.zeros(batch)
    tree = topo.tree
    centres = []
    for c in children:
        port = tree.parent_port[c]
        assert port is not None and port.connector is not None
        face = fk.connector_frames[:, m, CONNECTOR_INDEX[port.connector]]
        centres.append(face[:, :3, 3] + L * face[:, :3, 2])
    mine = np.stack(centres, axis=1)  # (B, C, 3)
    room = np.min(mine[..., 2], axis=1) - _FLOOR_MM
    rise = np.mean(mine[..., 2], axis=1) - fk.centers_mm[:, m, 2]
    others = [k for k in known if k != m and k not in children]
    if others:
        d = np.linalg.norm(fk.centers_mm[:, others][:, None] - mine[:, :, None], axis=-1)
        room = np.minimum(room, d.min(axis=(1, 2)) - _ROOM_MM)
    return room, rise


# --------------------------------------------------------------------- loops
def _close_loops(
    problem: _Problem, start: FloatArray, rng: np.random.Generator, deadline: float
) -> tuple[FloatArray, float]:
    """Poses with every off-tree connection closed (score 0), or the best found."""
    topo = problem.topology
    n = len(topo.module_ids)
    free = np.array([i for i in range(n) if i not in problem.fixed], dtype=np.intp)
    targets = np.concatenate([np.zeros(12), np.full(N_MARGINS - 13, problem.margin_rad), [0.01]])
    joined = np.eye(n, dtype=bool)
    for conn in topo.connections:
        if not conn.a.is_dock and not conn.b.is_dock:
            i, j = topo.index_of(conn.a.node), topo.index_of(conn.b.node)
            joined[i, j] = joined[j, i] = True
    docked = np.zeros(n, dtype=bool)
    docked[[m for m in topo.tree.order if topo.tree.parent_module[m] < 0]] = True
    q0 = start[free].ravel()

    def poses_of(q: FloatArray) -> FloatArray:
        out = np.repeat(start[None], len(q), axis=0)
        out[:, free] = q.reshape(len(q), len(free), 5)
        return out

    def residual(q: FloatArray) -> FloatArray:
        poses = poses_of(q)
        fk = forward_kinematics(problem.probe, poses_rad=poses)
        parts = [_closure_residual(topo, fk, problem.off_tree)]
        short = np.maximum(targets - pose_margins(poses[:, free]), 0.0)
        parts.append(_MARGIN_WEIGHT * short.reshape(len(q), -1))
        c = fk.centers_mm
        d = np.linalg.norm(c[:, :, None] - c[:, None], axis=-1)
        parts.append(np.where(joined, 0.0, np.maximum(_NEAR_MM - d, 0.0)).reshape(len(q), -1))
        parts.append(np.where(docked, 0.0, np.maximum(_FLOOR_MM - c[..., 2], 0.0)))
        parts.append(_PULL_WEIGHT * (q - q0))
        return np.concatenate(parts, axis=1)

    def accept(q: FloatArray) -> bool:
        fk = forward_kinematics(problem.probe, poses_rad=poses_of(q[None])[0])
        return bool(assembly_valid(fk, body=PLANNING_BODY))

    lo = np.tile([-math.pi / 2, -math.pi / 2, -4 * math.pi, -math.pi / 2, -4 * math.pi], len(free))
    outcome = solve_ik(
        residual,
        q0,
        lower=lo,
        upper=-lo,
        accept=accept,
        rng=rng,
        options=IkOptions(starts=4, max_nfev=60, spread_starts=3, give_up_after=4),
    )
    if outcome.q is not None:
        return poses_of(outcome.q[None])[0], 0.0
    return poses_of(outcome.best_q[None])[0], max(outcome.best_score, 1e-9)


def _closure_residual(topo: Topology, fk: AssemblyPose, off_tree: tuple[int, ...]) -> FloatArray:
    """(B, 9 K) mm: face offset, ``L (z_a + z_b)``, ``L (x_a - x_b turned by phi)``."""
    parts = []
    for k in off_tree:
        conn = topo.connections[k]
        fa, fb = fk.port_frame(conn.a), fk.port_frame(conn.b)
        phi = conn.deflection_rad
        x_target = math.cos(phi) * fb[..., :3, 0] + math.sin(phi) * fb[..., :3, 1]
        parts += [
            fa[..., :3, 3] - fb[..., :3, 3],
            L * (fa[..., :3, 2] + fb[..., :3, 2]),
            L * (fa[..., :3, 0] - x_target),
        ]
    return np.concatenate(parts, axis=-1)


def _failure(
    problem: _Problem,
    best: tuple[float, FloatArray] | None,
    options: RealizeOptions,
    timed_out: bool,
) -> list[str]:
    tries = f"{options.attempts} attempt(s) with seed {options.seed}"
    if timed_out:
        tries = f"the time limit of {options.time_limit_s:g} s (seed {options.seed})"
    if best is None:
        return [
            f"no collision-free placement of the modules was found in {tries}: the "
            "topology crowds its modules (constraint overlap or below_base_plane)"
        ]
    slg = joint_states_from_poses(problem.probe, best[1])
    found = geometry_problems(Configuration(problem.topology, slg))
    if not found:
        return [f"the best of {tries} keeps no planning clearance between its modules"]
    return [f"best of {tries}: {p}" for p in found]
