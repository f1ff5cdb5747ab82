"""Random valid states of a chain, the targets they reach, and the reachable workspace
of the chain's end connector (the multi-module version of the paper's Fig. 4).

A valid state of the motion's variables is drawn module by module: each moving
module's free pose parameters uniformly in the pose box until that module passes
the four constraints (the planning limits; a module alone passes about one time in
five), then the assembled states are kept when nothing collides
(:meth:`planner.space.MotionSpace.valid_batch`). Frozen parameters (loops) hold.

The workspace is measured on the reached face centres: the volume of the occupied
cubic cells of side ``cell_mm`` (a cell counts once a sample lands in it), doubling
the valid samples until one doubling adds less than ``tolerance`` of the volume.
Like the single module's WS it depends on the cell size: it is stated with it.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass, field

import numpy as np

from kinematics._types import FloatArray
from kinematics.constraints import valid_poses
from planner.reach_target import ReachTarget
from planner.space import MotionSpace

__all__ = ["ChainWorkspace", "chain_workspace", "random_valid_states", "reachable_targets"]

_DRAW = 4096


def random_valid_states(
    space: MotionSpace, n: int, rng: np.random.Generator, *, max_draws: int = 200
) -> FloatArray:
    """Up to ``n`` valid states (k, d) of the space; fewer when ``max_draws`` batches of
    candidates do not give that many."""
    out: list[FloatArray] = []
    found = 0
    lo, hi = space.lower, space.upper
    rows = {m: np.flatnonzero(space.variables[:, 0] == m) for m in space.moving}
    for _ in range(max_draws):
        if found >= n:
            break
        q = np.empty((_DRAW, space.dim))
        for m, cols in rows.items():
            q[:, cols] = _module_draws(space, m, cols, rng, lo, hi)
        ok = space.valid_batch(q)
        out.append(q[ok])
        found += int(ok.sum())
    states = np.vstack(out) if out else np.zeros((0, space.dim))
    return states[:n]


def _module_draws(
    space: MotionSpace,
    module: int,
    cols: np.ndarray,
    rng: np.random.Generator,
    lo: FloatArray,
    hi: FloatArray,
) -> FloatArray:
    """``_DRAW`` values of one module's variables, each passing its four constraints."""
    params = space.variables[cols, 1]
    picked: list[FloatArray] = []
    have = 0
    for _ in range(100):
        pose = np.tile(space.base_poses[module], (_DRAW, 1))
        pose[:, params] = rng.uniform(lo[cols], hi[cols], (_DRAW, len(cols)))
        ok = valid_poses(pose, space.limits)
        picked.append(pose[ok][:, params])
        have += int(ok.sum())
        if have >= _DRAW:
            break
    values = np.vstack(picked)
    if len(values) == 0:  # only the start passes (its parameters nearly all held)
        return np.tile(space.q0[cols], (_DRAW, 1))
    return values[rng.integers(0, len(values), _DRAW)]


def _end_frames(space: MotionSpace, end: tuple[int, int], states: FloatArray) -> FloatArray:
    _, conn_T = space.model.frames(space.poses(states))
    return np.asarray(conn_T[:, end[0], end[1]])


def reachable_targets(
    space: MotionSpace,
    end: tuple[int, int],
    n: int,
    rng: np.random.Generator,
    *,
    with_x_axis: bool = False,
) -> list[ReachTarget]:
    """``n`` targets the connector reaches: its face at random valid states (FK)."""
    states = random_valid_states(space, n, rng)
    return [
        ReachTarget(f[:3, 3].copy(), f[:3, 2].copy(), f[:3, 0].copy() if with_x_axis else None)
        for f in _end_frames(space, end, states)
    ]


@dataclass(frozen=True)
class ChainWorkspace:
    """The measured workspace of a chain's end connector.

    Attributes:
        volume_mm3: occupied cells times their volume.
        cell_mm: the cell side.
        samples: valid states drawn; ``cells``: cells occupied.
        points_mm: (samples, 3) the reached face centres.
        axes: (samples, 3) the face axes there.
        converged: the last doubling added less than ``tolerance``.
        history: (samples, volume_mm3) after every doubling.
    """

    volume_mm3: float
    cell_mm: float
    samples: int
    cells: int
    points_mm: FloatArray
    axes: FloatArray
    converged: bool
    tolerance: float
    seed: int
    history: list[tuple[int, float]] = field(default_factory=list)


def chain_workspace(
    space: MotionSpace,
    end: tuple[int, int],
    *,
    cell_mm: float = 20.0,
    tolerance: float = 0.01,
    first_samples: int = 4096,
    max_samples: int = 262_144,
    seed: int = 0,
    should_stop: Callable[[], bool] | None = None,
) -> ChainWorkspace:
    """Sample the reachable face centres until the cell volume converges.

    Args:
        space: the chain's motion (its variables move).
        end: (module, connector) indices of the end connector.
        cell_mm: side of the cubic cells.
        tolerance: relative volume gain of one doubling below which it stops.
        first_samples, max_samples: valid states of the first round, and at most.
        seed: the random stream.
        should_stop: polled between rounds; True stops with what is measured.
    """
    rng = np.random.default_rng(seed)
    points: list[FloatArray] = []
    axes: list[FloatArray] = []
    history: list[tuple[int, float]] = []
    total, want, converged = 0, first_samples, False
    occupied: set[tuple[int, int, int]] = set()
    while total < max_samples:
        states = random_valid_states(space, want - total, rng)
        if len(states) == 0:
            break
        frames = _end_frames(space, end, states)
        points.append(frames[:, :3, 3])
        axes.append(frames[:, :3, 2])
        total += len(states)
        before = len(occupied)
        occupied.update(map(tuple, np.floor(frames[:, :3, 3] / cell_mm).astype(np.int64).tolist()))
        history.append((total, len(occupied) * cell_mm**3))
        if before and (len(occupied) - before) < tolerance * before:
            converged = True
            break
        if should_stop is not None and should_stop():
            break
        want = 2 * total
    return ChainWorkspace(
        volume_mm3=len(occupied) * cell_mm**3,
        cell_mm=cell_mm,
        samples=total,
        cells=len(occupied),
        points_mm=np.vstack(points) if points else np.zeros((0, 3)),
        axes=np.vstack(axes) if axes else np.zeros((0, 3)),
        converged=converged,
        tolerance=tolerance,
        seed=seed,
        history=history,
    )
