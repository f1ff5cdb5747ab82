"""Collisions between modules and with the base plane, batch-first.

The body model is the robot's hull near radius L, not a sphere (two connected
modules' spheres touch by construction):

* each connector is a cylinder of radius R = 16.7 mm from its face (at L) inwards by
  ``connector_depth_mm``, modelled as two stacked pucks (discs swept by a ball), which
  are exact on the face and the side and round the rim edge by under 2.1 mm;
* each SLG is a band along the great-circle arc between its two connectors, from the
  edge of one connector cylinder to the other, just inside the faces' sphere: a chain
  of ``band_segments`` capsules (ball radius ``band_half_thickness_mm``) whose ends
  sit on the arc's outside so the chain strays from the true band by +-1.2 mm.

The faces of mated connectors (locked or released connections) are exempt from each
other, and docked connectors from the base plane; everything else of the model is
tested: spheres of radius ``bound_mm`` around the centres as a broad phase, element
bounding spheres as a middle phase, exact core distances last. Intra-module
interference is the module constraints' business (:mod:`kinematics.constraints`).
"""

from __future__ import annotations

import functools
from collections.abc import Callable
from dataclasses import dataclass
from typing import Final

import numpy as np
import numpy.typing as npt

from kinematics._collision_kernel import body_parameters, collision_free_kernel
from kinematics._types import BoolArray, FloatArray, Frames
from kinematics.assembly import AssemblyPose
from kinematics.collision_body import DEFAULT_BODY, BodyElements, BodyModel, body_elements
from kinematics.collision_geometry import (
    disc_disc_distance,
    segment_disc_distance,
    segment_segment_distance,
)
from kinematics.constants import CONNECTOR_INDEX
from topology.configuration import Topology

__all__ = [
    "DEFAULT_BODY",
    "BodyModel",
    "Contact",
    "collision_free",
    "collision_free_frames",
    "collision_free_reference",
    "find_collisions",
    "mated_codes",
]


_N_PUCKS: Final = 8
BASE_PLANE: Final = "base plane"


@dataclass(frozen=True, slots=True)
class Contact:
    """The deepest overlap of one pair of modules, or of a module and the base plane.

    ``batch_index``: index into the batch shape of the pose (``()`` unbatched);
    ``module_b`` None and ``element_b`` "base plane" for the plane; ``depth_mm`` how
    far the bodies interpenetrate.
    """

    batch_index: tuple[int, ...]
    module_a: str
    element_a: str
    module_b: str | None
    element_b: str
    depth_mm: float

    def __str__(self) -> str:
        if self.module_b is None:
            return (
                f"module {self.module_a!r} is below the base plane ({self.element_a} "
                f"by {self.depth_mm:.1f} mm)"
            )
        return (
            f"modules {self.module_a!r} and {self.module_b!r} overlap ({self.element_a} "
            f"and {self.element_b} by {self.depth_mm:.1f} mm)"
        )


@dataclass(frozen=True)
class _Hits:
    """Flat arrays of colliding element pairs; ``module_b`` -1 for the plane."""

    batch: np.ndarray
    module_a: np.ndarray
    element_a: np.ndarray
    module_b: np.ndarray
    element_b: np.ndarray
    depth: np.ndarray


def collision_free(pose: AssemblyPose, *, body: BodyModel = DEFAULT_BODY) -> BoolArray:
    """True where no two modules overlap and no module is below the base plane; (...).

    Compiled (:mod:`kinematics._collision_kernel`), state by state, each stopping at
    its first collision; the same model and numbers as
    :func:`collision_free_reference`.
    """
    mated, docked = mated_codes(pose.configuration.topology)
    return collision_free_frames(pose.module_frames, pose.connector_frames, mated, docked, body)


def collision_free_frames(
    module_frames: Frames,
    connector_frames: Frames,
    mated: npt.NDArray[np.int64],
    docked: BoolArray,
    body: BodyModel = DEFAULT_BODY,
) -> BoolArray:
    """:func:`collision_free` on frames (..., N, 4, 4) and (..., N, 4, 4, 4) with the
    mated codes and docked connectors of :func:`mated_codes` (computed once by a caller
    that tests many states of one topology)."""
    batch_shape = module_frames.shape[:-3]
    n = module_frames.shape[-3]
    if n == 0:  # no module: nothing can collide
        return np.ones(batch_shape, dtype=bool)
    centres = np.ascontiguousarray(module_frames[..., :3, 3].reshape(-1, n, 3))
    axes = np.ascontiguousarray(connector_frames[..., :3, 2].reshape(-1, n, 4, 3))
    free = collision_free_kernel(centres, axes, mated, docked, _parameters(body))
    out: BoolArray = free.reshape(batch_shape)
    return out


@functools.lru_cache(maxsize=16)
def _parameters(body: BodyModel) -> FloatArray:
    return body_parameters(body)


def collision_free_reference(pose: AssemblyPose, *, body: BodyModel = DEFAULT_BODY) -> BoolArray:
    """:func:`collision_free` in batch-first numpy (the compiled kernel's test oracle).

    Stops testing a batch state at its first collision (cheap tests first), so
    colliding states cost less than free ones.
    """
    batch_shape = pose.module_frames.shape[:-3]
    hits = _hits(pose, body, first_only=True)
    free = np.ones(int(np.prod(batch_shape, dtype=np.intp)), dtype=bool)
    free[hits.batch] = False
    out: BoolArray = free.reshape(batch_shape)
    return out


def find_collisions(pose: AssemblyPose, *, body: BodyModel = DEFAULT_BODY) -> list[Contact]:
    """Every colliding pair of modules (and module with the plane), its deepest contact.

    Sorted by batch index, then modules in ``module_ids`` order (the plane last).
    """
    batch_shape = pose.module_frames.shape[:-3]
    h = _hits(pose, body, first_only=False)
    ids, names = pose.configuration.module_ids, body.element_names
    partner = np.where(h.module_b < 0, len(ids), h.module_b)
    order = np.lexsort((-h.depth, partner, h.module_a, h.batch))
    keys = np.stack([h.batch, h.module_a, partner])[:, order]
    first = np.ones(len(order), dtype=bool)
    first[1:] = np.any(keys[:, 1:] != keys[:, :-1], axis=0)
    contacts = []
    for k in order[first]:
        b, ma, mb = int(h.batch[k]), int(h.module_a[k]), int(h.module_b[k])
        index = tuple(int(i) for i in np.unravel_index(b, batch_shape)) if batch_shape else ()
        contacts.append(
            Contact(
                index,
                ids[ma],
                names[int(h.element_a[k])],
                None if mb < 0 else ids[mb],
                BASE_PLANE if mb < 0 else names[int(h.element_b[k])],
                float(h.depth[k]),
            )
        )
    return contacts


def mated_codes(topo: Topology) -> tuple[np.ndarray, np.ndarray]:
    """Per module and connector: the mated module*4+connector (-1 free), and docked."""
    n = len(topo.module_ids)
    mated = np.full((n, 4), -1, dtype=np.int64)
    docked = np.zeros((n, 4), dtype=bool)
    for conn in topo.connections:
        a, b = conn.a, conn.b
        if a.connector is not None and b.connector is not None:
            ia, ib = topo.index_of(a.node), topo.index_of(b.node)
            ka, kb = CONNECTOR_INDEX[a.connector], CONNECTOR_INDEX[b.connector]
            mated[ia, ka], mated[ib, kb] = 4 * ib + kb, 4 * ia + ka
        else:
            port = a if a.connector is not None else b
            if port.connector is not None:
                docked[topo.index_of(port.node), CONNECTOR_INDEX[port.connector]] = True
    return mated, docked


def _hits(pose: AssemblyPose, body: BodyModel, *, first_only: bool) -> _Hits:
    el = body_elements(pose, body)
    mated, docked = mated_codes(pose.configuration.topology)
    plane = _plane_hits(el, body, docked)
    hit_states = np.zeros(el.module_centres.shape[0], dtype=bool)
    hit_states[plane[0]] = True
    pair = _pair_hits(el, body, mated, hit_states if first_only else None)
    return _Hits(*(np.concatenate([p, q]) for p, q in zip(pair, plane, strict=True)))


def _plane_hits(el: BodyElements, body: BodyModel, docked: np.ndarray) -> tuple[np.ndarray, ...]:
    depth = body.plane_z_mm - el.lowest_z  # (B, N, E)
    hit = depth > body.tolerance_mm
    hit[:, :, :_N_PUCKS] &= ~np.repeat(docked, 2, axis=1)[None]
    b, m, e = np.nonzero(hit)
    return b, m, e, np.full(len(b), -1), np.zeros(len(b), dtype=np.intp), depth[b, m, e]


def _pair_hits(
    el: BodyElements, body: BodyModel, mated: np.ndarray, hit_states: np.ndarray | None
) -> tuple[np.ndarray, ...]:
    """Colliding element pairs between modules. With ``hit_states`` (per batch state,
    True once a collision is known), states are dropped at their first collision."""
    centres = el.module_centres  # (B, N, 3)
    n = centres.shape[1]
    reach = 2 * body.bound_mm + 1.0  # margin for the rounding of the squared distances
    sq = np.einsum("bnk,bnk->bn", centres, centres)
    dist2 = sq[:, :, None] + sq[:, None, :] - 2 * centres @ np.swapaxes(centres, 1, 2)
    b, i, j = np.nonzero((dist2 < reach * reach) & np.triu(np.ones((n, n), dtype=bool), 1)[None])
    empty = np.zeros(0, dtype=np.intp)
    if len(b) == 0:
        return empty, empty, empty, empty, empty, np.zeros(0)
    # middle phase: elements of one module that reach into the other's bounding sphere
    ci, cj = el.centres[b, i], el.centres[b, j]  # (P, E, 3)
    ri, rj = el.radii[b, i], el.radii[b, j]
    near_i = np.linalg.norm(ci - centres[b, j][:, None, :], axis=-1) < body.bound_mm + ri
    near_j = np.linalg.norm(cj - centres[b, i][:, None, :], axis=-1) < body.bound_mm + rj
    p, ei, ej = _cross_join(near_i, near_j)
    gap = np.linalg.norm(ci[p, ei] - cj[p, ej], axis=-1) - ri[p, ei] - rj[p, ej]
    keep = gap < 0
    p, ei, ej = p[keep], ei[keep], ej[keep]
    bb, ii, jj = b[p], i[p], j[p]
    both_pucks = (ei < _N_PUCKS) & (ej < _N_PUCKS)
    exempt = both_pucks & (mated[ii, ei // 2 % 4] == 4 * jj + ej // 2 % 4)
    keep = ~exempt
    bb, ii, jj, ei, ej = bb[keep], ii[keep], jj[keep], ei[keep], ej[keep]
    depth = -_element_gaps(el, (bb, ii, ei, jj, ej), body.tolerance_mm, hit_states)
    hit = depth > body.tolerance_mm
    return bb[hit], ii[hit], ei[hit], jj[hit], ej[hit], depth[hit]


def _cross_join(
    near_i: np.ndarray, near_j: np.ndarray
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """All (p, ei, ej) with ``near_i[p, ei]`` and ``near_j[p, ej]``, without the dense
    (P, E, E) product: few elements of a pair are near each other."""
    pi, ei = np.nonzero(near_i)
    pj, ej = np.nonzero(near_j)
    count_j = np.bincount(pj, minlength=near_i.shape[0])
    start_j = np.cumsum(count_j) - count_j
    repeat = count_j[pi]
    total = int(repeat.sum())
    p = np.repeat(pi, repeat)
    offset = np.arange(total) - np.repeat(np.cumsum(repeat) - repeat, repeat)
    return p, np.repeat(ei, repeat), ej[start_j[p] + offset]


def _element_gaps(
    el: BodyElements,
    pairs: tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray, np.ndarray],
    tolerance_mm: float,
    hit_states: np.ndarray | None,
    *,
    exact: bool = False,
) -> FloatArray:
    """Gaps (negative: overlap) between element ei of module i and ej of j, cheapest
    kinds first; +inf for pairs skipped because their state already collides. Exact
    where they may touch; positive gaps of pucks clear of the other's slab are lower
    bounds (the collision test needs no more) unless ``exact``."""
    b, i, ei, j, ej = pairs
    gaps = np.full(len(b), np.inf)
    cap_i, cap_j = ei >= _N_PUCKS, ej >= _N_PUCKS
    stages: tuple[tuple[np.ndarray, Callable[[np.ndarray], FloatArray]], ...] = (
        (
            cap_i & cap_j,
            lambda k: _capsule_capsule_gaps(el, (b[k], i[k], ei[k]), (b[k], j[k], ej[k])),
        ),
        (
            cap_i & ~cap_j,
            lambda k: _capsule_puck_gaps(el, (b[k], i[k], ei[k]), (b[k], j[k], ej[k]), exact),
        ),
        (
            ~cap_i & cap_j,
            lambda k: _capsule_puck_gaps(el, (b[k], j[k], ej[k]), (b[k], i[k], ei[k]), exact),
        ),
        (
            ~cap_i & ~cap_j,
            lambda k: _puck_puck_gaps(el, (b[k], i[k], ei[k]), (b[k], j[k], ej[k]), exact),
        ),
    )
    for kind, gap_of in stages:
        k = kind if hit_states is None else kind & ~hit_states[b]
        if k.any():
            gaps[k] = gap_of(k)
            if hit_states is not None:
                hit_states[b[k][gaps[k] < -tolerance_mm]] = True
    return gaps


_Element = tuple[np.ndarray, np.ndarray, np.ndarray]  # (state, module, element) indices


def _capsule_capsule_gaps(el: BodyElements, a: _Element, b: _Element) -> FloatArray:
    sa = el.segments[a[0], a[1], a[2] - _N_PUCKS]
    sb = el.segments[b[0], b[1], b[2] - _N_PUCKS]
    core = segment_segment_distance(sa[:, 0], sa[:, 1], sb[:, 0], sb[:, 1])
    return core - 2 * el.band_ball_mm


def _capsule_puck_gaps(
    el: BodyElements, capsule: _Element, puck: _Element, exact: bool = False
) -> FloatArray:
    """Gaps between capsules and pucks; exact where they may touch. Pucks are flat: a
    capsule wholly on one side of a puck's slab is clear of it (the common case beside
    a mated face), which spares the iterative distance."""
    seg = el.segments[capsule[0], capsule[1], capsule[2] - _N_PUCKS]
    centre, normal = el.puck_centres[puck], el.puck_normals[puck]
    reach = el.band_ball_mm + el.puck_ball_mm
    h = np.einsum("mek,mk->me", seg - centre[:, None, :], normal)
    clear = ((h.min(axis=-1) > reach) | (h.max(axis=-1) < -reach)) & (not exact)
    gaps = np.where(clear, np.maximum(np.abs(h).min(axis=-1) - reach, 0.0), 0.0)
    k = ~clear
    if k.any():
        disc = np.full(int(k.sum()), el.puck_disc_mm)
        core = segment_disc_distance(seg[k, 0], seg[k, 1], centre[k], normal[k], disc)
        gaps[k] = core - reach
    return gaps


def _puck_puck_gaps(
    el: BodyElements, first: _Element, second: _Element, exact: bool = False
) -> FloatArray:
    """Gaps between pucks; a slab test first, the rim-sampled distance for the rest."""
    c1, n1 = el.puck_centres[first], el.puck_normals[first]
    c2, n2 = el.puck_centres[second], el.puck_normals[second]
    reach, a = 2 * el.puck_ball_mm, el.puck_disc_mm
    # how far disc 2 reaches out of its centre's offset from plane 1 (and vice versa)
    h12 = np.einsum("mk,mk->m", c2 - c1, n1)
    h21 = np.einsum("mk,mk->m", c1 - c2, n2)
    sin = np.linalg.norm(np.cross(n1, n2), axis=-1)
    lower = np.maximum(np.abs(h12), np.abs(h21)) - a * sin
    gaps = np.maximum(lower - reach, 0.0)
    k = (lower <= reach) | exact
    if k.any():
        disc = np.full(int(k.sum()), a)
        gaps[k] = disc_disc_distance(c1[k], n1[k], disc, c2[k], n2[k], disc) - reach
    return gaps
