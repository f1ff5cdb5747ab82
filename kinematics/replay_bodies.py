"""The simulator's body model of a module, and its collision tests.

A module is no sphere: it is four connectors joined by six SLG bands. The model here
samples that skeleton with points and calls two modules in collision when points of
different modules come nearer than ``contact_mm`` (the width of a rod, w = 9 mm, by
default: two bands of half that thickness touch):

* each SLG band is the great-circle arc between its two connectors at radius
  ``L - band_inset_mm`` (default w: the bands run just inside the connector faces),
  sampled every ``spacing_mm`` or closer;
* each connector is its face disc (the centre and a ring at the connector radius
  R = 16.7 mm, at distance L) and its hub ring at the band radius.

The faces of mated connectors touch by construction, so both connectors of every
connection (locked, released but touching, or about to be made) are left out of that
pair's test. Spheres of radius L serve only as the broad phase. Below the base plane
(z < 0) means any point lower than ``-base_tol_mm``.

Shapes: S samples, N modules, K points per module.
"""

from __future__ import annotations

import math
from collections.abc import Iterable
from dataclasses import dataclass

import numpy as np

from kinematics._types import FloatArray
from kinematics.constants import CONNECTORS, SLG_PAIRS, TABLE_I, ModuleGeometry

__all__ = ["BodyModel", "Contact", "body_points", "first_base_contact", "first_contact"]


@dataclass(frozen=True, kw_only=True)
class BodyModel:
    """Parameters of the point model (mm)."""

    contact_mm: float = TABLE_I.w_mm
    band_inset_mm: float = TABLE_I.w_mm
    spacing_mm: float = 10.0
    ring_points: int = 8
    base_tol_mm: float = 0.5
    geometry: ModuleGeometry = TABLE_I

    def __post_init__(self) -> None:
        for name in ("contact_mm", "band_inset_mm", "spacing_mm", "base_tol_mm"):
            value = getattr(self, name)
            if not (math.isfinite(value) and value >= 0):
                raise ValueError(f"BodyModel.{name} must be finite and >= 0, got {value}")
        if self.spacing_mm <= 0 or self.ring_points < 3:
            raise ValueError("BodyModel needs spacing_mm > 0 and ring_points >= 3")

    @property
    def band_radius_mm(self) -> float:
        return self.geometry.L_mm - self.band_inset_mm

    @property
    def arc_points(self) -> int:
        """Points per band, ends included: the longest arc (180 deg) at ``spacing_mm``."""
        return max(2, math.ceil(math.pi * self.band_radius_mm / self.spacing_mm) + 1)


def _ring(centre: FloatArray, axis: FloatArray, radius: float, count: int) -> FloatArray:
    """(S, N, count, 3) points of a circle about ``axis`` (S, N, 3) through ``centre``."""
    helper = np.where(np.abs(axis[..., :1]) < 0.9, [1.0, 0.0, 0.0], [0.0, 1.0, 0.0])
    u = np.cross(axis, helper)
    u /= np.linalg.norm(u, axis=-1, keepdims=True)
    v = np.cross(axis, u)
    ang = np.linspace(0.0, 2 * math.pi, count, endpoint=False)
    return (
        centre[..., None, :]
        + radius * np.cos(ang)[:, None] * u[..., None, :]
        + radius * np.sin(ang)[:, None] * v[..., None, :]
    )


def body_points(
    centres_mm: FloatArray, connector_T: FloatArray, model: BodyModel
) -> tuple[FloatArray, np.ndarray]:
    """Sample points of every module's body in the world.

    Args:
        centres_mm: (S, N, 3) module centres.
        connector_T: (S, N, 4, 4, 4) world frames of the physical connectors.

    Returns:
        Points (S, N, K, 3) and, per point, the index (K,) of the connector it belongs
        to (0..3 for A..D) or -1 for a band.
    """
    p = (connector_T[..., :3, 3] - centres_mm[..., None, :]) / model.geometry.L_mm  # (S,N,4,3)
    m = model.arc_points
    s = np.linspace(0.0, 1.0, m)
    parts: list[FloatArray] = []
    owners: list[np.ndarray] = []
    for i, j in SLG_PAIRS:
        a, b = p[..., i, :], p[..., j, :]
        omega = np.arccos(np.clip(np.sum(a * b, axis=-1), -1.0, 1.0))[..., None]  # (S,N,1)
        sin_o = np.maximum(np.sin(omega), 1e-9)
        wa = np.sin((1 - s) * omega) / sin_o
        wb = np.sin(s * omega) / sin_o
        arc = wa[..., None] * a[..., None, :] + wb[..., None] * b[..., None, :]
        arc /= np.linalg.norm(arc, axis=-1, keepdims=True)
        parts.append(centres_mm[..., None, :] + model.band_radius_mm * arc)
        owners.append(np.full(m, -1))
    r = model.geometry.connector_radius_mm
    for k in range(len(CONNECTORS)):
        axis = p[..., k, :]
        face = connector_T[..., k, :3, 3]
        hub = centres_mm + model.band_radius_mm * axis
        parts += [face[..., None, :], _ring(face, axis, r, model.ring_points)]
        parts.append(_ring(hub, axis, r, model.ring_points))
        owners.append(np.full(1 + 2 * model.ring_points, k))
    return np.concatenate(parts, axis=-2), np.concatenate(owners)


@dataclass(frozen=True)
class Contact:
    """The first sample where two bodies (or a body and the base) come too near."""

    sample: int
    module: int
    other: int
    """The other module's index, or -1 for the base plane."""
    connector: int
    """Connector index (0..3) of the point of ``module`` involved, or -1 for a band."""
    distance_mm: float
    """Distance between the two nearest points (for the base: the lowest z)."""


def first_contact(
    points: FloatArray,
    owners: np.ndarray,
    centres_mm: FloatArray,
    mated: Iterable[tuple[int, int, int, int]],
    model: BodyModel,
) -> Contact | None:
    """The earliest sample where two modules collide, or None.

    Args:
        points, owners: from :func:`body_points`.
        centres_mm: (S, N, 3).
        mated: (module i, connector of i, module j, connector of j) of every mated
            pair of faces; those two connectors are exempt between i and j.
    """
    n = points.shape[1]
    exempt: dict[tuple[int, int], tuple[set[int], set[int]]] = {}
    for i, ci, j, cj in mated:
        a, b = (i, j) if i < j else (j, i)
        ca, cb = (ci, cj) if i < j else (cj, ci)
        entry = exempt.setdefault((a, b), (set(), set()))
        entry[0].add(ca)
        entry[1].add(cb)
    reach = model.geometry.L_mm + model.contact_mm
    best: Contact | None = None
    for a in range(n):
        for b in range(a + 1, n):
            gap = np.linalg.norm(centres_mm[:, a] - centres_mm[:, b], axis=-1)
            close = np.flatnonzero(gap < 2 * reach)
            if best is not None:
                close = close[close < best.sample]
            ex_a, ex_b = exempt.get((a, b), (set(), set()))
            keep_a = ~np.isin(owners, list(ex_a))
            keep_b = ~np.isin(owners, list(ex_b))
            for s in close:
                hit = _pair_contact(
                    points[s, a],
                    points[s, b],
                    centres_mm[s, a],
                    centres_mm[s, b],
                    keep_a,
                    keep_b,
                    owners,
                    reach,
                    model,
                )
                if hit is not None:
                    best = Contact(int(s), a, b, hit[0], hit[1])
                    break
    return best


def _pair_contact(
    pa: FloatArray,
    pb: FloatArray,
    ca: FloatArray,
    cb: FloatArray,
    keep_a: np.ndarray,
    keep_b: np.ndarray,
    owners: np.ndarray,
    reach: float,
    model: BodyModel,
) -> tuple[int, float] | None:
    # Only points inside the other body's sphere (plus contact) can touch it.
    ia = np.flatnonzero(keep_a & (np.linalg.norm(pa - cb, axis=-1) < reach))
    ib = np.flatnonzero(keep_b & (np.linalg.norm(pb - ca, axis=-1) < reach))
    if ia.size == 0 or ib.size == 0:
        return None
    d = np.linalg.norm(pa[ia, None, :] - pb[None, ib, :], axis=-1)
    k = int(np.argmin(d))
    dist = float(d.flat[k])
    if dist >= model.contact_mm:
        return None
    return int(owners[ia[k // ib.size]]), dist


def first_base_contact(points: FloatArray, owners: np.ndarray, model: BodyModel) -> Contact | None:
    """The earliest sample where a body point lies below the base plane, or None."""
    z = points[..., 2]  # (S, N, K)
    low = z < -model.base_tol_mm
    if not low.any():
        return None
    s = int(np.flatnonzero(low.any(axis=(1, 2)))[0])
    flat = int(np.argmin(z[s]))
    module, k = divmod(flat, z.shape[2])
    return Contact(s, module, -1, int(owners[k]), float(z[s, module, k]))
