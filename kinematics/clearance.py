"""How far apart the modules' bodies are: the margin behind the collision test.

:func:`smallest_gaps` measures, per batch state, the smallest gap between the bodies
of two modules and the lowest point above the base plane, with the body model and the
exact element distances of :mod:`kinematics.collision` (the same formulas, the same
exemptions: mated faces from each other, docked connectors from the plane). A gap
below zero is an overlap; the collision test allows ``body.tolerance_mm`` of it.

Only the element pairs that can hold the smallest gap are measured exactly: a pair
whose bounding spheres are further apart than some pair's core points (an upper bound
of that pair's gap) cannot be the nearest.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from kinematics._types import FloatArray
from kinematics.assembly import AssemblyPose
from kinematics.collision import _N_PUCKS, _element_gaps, mated_codes
from kinematics.collision_body import DEFAULT_BODY, BodyElements, BodyModel, body_elements

__all__ = ["BodyGaps", "smallest_gaps"]


@dataclass(frozen=True)
class BodyGaps:
    """Per state (B,): the nearest pair of modules and the lowest body above the plane.

    ``pair_mm`` is +inf (and the indices -1) where there are fewer than two modules;
    elements are indices into ``BodyModel.element_names``.
    """

    pair_mm: FloatArray
    module_a: np.ndarray
    element_a: np.ndarray
    module_b: np.ndarray
    element_b: np.ndarray
    base_mm: FloatArray
    base_module: np.ndarray
    base_element: np.ndarray


def smallest_gaps(pose: AssemblyPose, *, body: BodyModel = DEFAULT_BODY) -> BodyGaps:
    """The smallest module-module gap and base-plane height of every batch state (mm)."""
    el = body_elements(pose, body)
    mated, docked = mated_codes(pose.configuration.topology)
    states, n, elements = el.radii.shape
    height = el.lowest_z - body.plane_z_mm
    height[:, :, :_N_PUCKS] = np.where(
        np.repeat(docked, 2, axis=1)[None], np.inf, height[:, :, :_N_PUCKS]
    )
    flat = height.reshape(states, -1).argmin(axis=1)
    base_module, base_element = np.divmod(flat, elements)
    base = height.reshape(states, -1)[np.arange(states), flat]

    pair = np.full(states, np.inf)
    index = np.full((4, states), -1, dtype=np.intp)
    if n >= 2:
        pair, index = _nearest_pairs(el, body, mated)
    return BodyGaps(pair, index[0], index[1], index[2], index[3], base, base_module, base_element)


def _nearest_pairs(
    el: BodyElements, body: BodyModel, mated: np.ndarray
) -> tuple[FloatArray, np.ndarray]:
    """Per state the smallest gap between two modules and (module, element) x 2."""
    states, n, elements = el.radii.shape
    ball = np.full(elements, el.band_ball_mm)
    ball[:_N_PUCKS] = el.puck_ball_mm
    puck = np.arange(elements) < _N_PUCKS
    connector = np.arange(elements) // 2 % 4

    def sphere_distances(rows: np.ndarray, i: np.ndarray, j: np.ndarray) -> FloatArray:
        """(R, E, E) distances of element centres, +inf for exempt (mated) faces."""
        a, b = el.centres[rows, i], el.centres[rows, j]  # (R, E, 3)
        sq_a, sq_b = np.einsum("rek,rek->re", a, a), np.einsum("rek,rek->re", b, b)
        d2 = sq_a[:, :, None] + sq_b[:, None, :] - 2 * (a @ np.swapaxes(b, 1, 2))
        d = np.sqrt(np.maximum(d2, 0.0))  # rounding of mm-scale squares: under 1e-6 mm
        exempt = (puck[None, :, None] & puck[None, None, :]) & (
            mated[i][:, connector][:, :, None] == (4 * j)[:, None, None] + connector[None, None, :]
        )
        return np.where(exempt, np.inf, d)

    # an upper bound per state: core points of the nearest pair of module centres
    centres = el.module_centres
    dist = np.linalg.norm(centres[:, :, None, :] - centres[:, None, :, :], axis=-1)
    i_idx, j_idx = np.triu_indices(n, 1)
    pair_dist = dist[:, i_idx, j_idx]  # (B, P)
    rows = np.arange(states)
    near = pair_dist.argmin(axis=1)
    d = sphere_distances(rows, i_idx[near], j_idx[near])
    upper = (d - ball[None, :, None] - ball[None, None, :]).reshape(states, -1).min(axis=1)
    # exact gaps for every element pair whose bounding spheres may be nearer than that
    found: list[tuple[np.ndarray, ...]] = []
    for k in range(len(i_idx)):
        s = np.flatnonzero(pair_dist[:, k] - 2 * body.bound_mm <= upper)
        if s.size == 0:
            continue
        i, j = np.full(s.size, i_idx[k]), np.full(s.size, j_idx[k])
        lower = sphere_distances(s, i, j) - el.radii[s, i][:, :, None] - el.radii[s, j][:, None, :]
        r, ei, ej = np.nonzero(lower <= upper[s][:, None, None] + 1e-6)
        found.append((s[r], i[r], ei, j[r], ej))
    best = np.full(states, np.inf)
    index = np.full((4, states), -1, dtype=np.intp)
    if not found:  # every pair of faces is mated (two modules, nothing else near)
        return best, index
    b, i, ei, j, ej = (np.concatenate(c) for c in zip(*found, strict=True))
    gaps = _element_gaps(el, (b, i, ei, j, ej), body.tolerance_mm, None, exact=True)
    order = np.lexsort((gaps, b))
    first = np.ones(len(order), dtype=bool)
    first[1:] = b[order][1:] != b[order][:-1]
    pick = order[first]
    best[b[pick]] = gaps[pick]
    index[:, b[pick]] = np.stack([i[pick], ei[pick], j[pick], ej[pick]])
    return best, index
