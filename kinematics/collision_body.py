"""The collision body of a module (see :mod:`kinematics.collision`) and its elements
in world coordinates, batch-first."""

from __future__ import annotations

import math
from dataclasses import dataclass
from functools import cached_property
from typing import Final

import numpy as np

from kinematics._types import FloatArray
from kinematics.assembly import AssemblyPose
from kinematics.constants import CONNECTORS, SLG_NAMES, SLG_PAIRS, TABLE_I

__all__ = ["DEFAULT_BODY", "BodyElements", "BodyModel", "body_elements"]


@dataclass(frozen=True, kw_only=True)
class BodyModel:
    """Dimensions of the collision body of one module (mm).

    ``connector_depth_mm`` (how deep the connector's cylinder reaches into the module),
    ``band_half_thickness_mm`` (half the radial and lateral size of an SLG band,
    taken as one rod width w) and ``band_outer_radius_mm`` (the band stays 2 mm inside
    the faces' sphere so that mated faces touch first) are estimates from the paper's
    dimensions, not measured. ``tolerance_mm``: penetrations up to this depth count as
    contact, not collision (numerical noise, touching faces).
    """

    L_mm: float = TABLE_I.L_mm
    connector_radius_mm: float = TABLE_I.connector_radius_mm
    connector_depth_mm: float = 20.0
    band_outer_radius_mm: float = TABLE_I.L_mm - 2.0
    band_half_thickness_mm: float = TABLE_I.w_mm
    band_segments: int = 6
    tolerance_mm: float = 0.1
    plane_z_mm: float = 0.0

    def __post_init__(self) -> None:
        if not 0 < self.connector_depth_mm < self.L_mm:
            raise ValueError("BodyModel.connector_depth_mm must be in (0, L)")
        if not 0 < self.band_half_thickness_mm < self.band_outer_radius_mm <= self.L_mm:
            raise ValueError("BodyModel: need 0 < band_half_thickness < band_outer_radius <= L")
        if self.band_segments < 1 or self.connector_radius_mm <= self.connector_depth_mm / 4:
            raise ValueError("BodyModel: band_segments >= 1 and connector_radius > depth / 4")

    @property
    def puck_ball_mm(self) -> float:
        """Ball radius of each of the two pucks of a connector (a quarter of the depth)."""
        return self.connector_depth_mm / 4

    @property
    def band_centre_mm(self) -> float:
        return self.band_outer_radius_mm - self.band_half_thickness_mm

    @property
    def band_trim_rad(self) -> float:
        """Arc angle from a connector's axis to where its bands start (its rim)."""
        return math.asin(min(1.0, self.connector_radius_mm / self.band_centre_mm))

    def band_end_radius_mm(self, span_rad: float) -> float:
        """Radius of the capsule ends for a band arc of ``span_rad``: the chord chain
        then strays equally inside and outside the arc."""
        half_step = span_rad / (2 * self.band_segments)
        return 2 * self.band_centre_mm / (1 + math.cos(half_step))

    @cached_property
    def bound_mm(self) -> float:
        """Radius of a sphere about the centre holding the whole body."""
        eps = self.puck_ball_mm
        puck = math.hypot(self.L_mm - eps, self.connector_radius_mm - eps) + eps
        band = self.band_end_radius_mm(math.pi) + self.band_half_thickness_mm
        return max(puck, band)

    @cached_property
    def element_names(self) -> tuple[str, ...]:
        """Names of a module's elements in order: 8 pucks, then the band capsules."""
        pucks = tuple(f"connector {c}" for c in CONNECTORS for _ in range(2))
        bands = tuple(f"SLG_{s}" for s in SLG_NAMES for _ in range(self.band_segments))
        return pucks + bands


DEFAULT_BODY: Final = BodyModel()
_I: Final = np.array([a for a, _ in SLG_PAIRS])
_J: Final = np.array([b for _, b in SLG_PAIRS])
_OTHER_A, _OTHER_B = (
    np.array([[k for k in range(4) if k not in pair][m] for pair in SLG_PAIRS]) for m in (0, 1)
)


@dataclass(frozen=True)
class BodyElements:
    """Elements of every module in world coordinates; B is the flattened batch.

    Element e of a module: ``e < 8`` the puck ``e % 2`` (0 at the face) of connector
    ``e // 2``; else capsule ``(e - 8) % band_segments`` of SLG ``(e - 8) // band_segments``
    (``SLG_NAMES`` order).
    """

    module_centres: FloatArray  # (B, N, 3)
    puck_centres: FloatArray  # (B, N, 8, 3)
    puck_normals: FloatArray  # (B, N, 8, 3)
    segments: FloatArray  # (B, N, 6 S, 2, 3) capsule cores
    centres: FloatArray  # (B, N, E, 3) bounding-sphere centres
    radii: FloatArray  # (B, N, E) bounding-sphere radii
    lowest_z: FloatArray  # (B, N, E) lowest point of each element
    puck_disc_mm: float
    puck_ball_mm: float
    band_ball_mm: float


def _band_tangents(p: FloatArray) -> tuple[FloatArray, FloatArray]:
    """Per SLG (i, j): the arc angle and the unit tangent at p_i towards p_j.

    ``p``: (B, N, 4, 3) connector directions. Returns (B, N, 6) and (B, N, 6, 3). For
    antipodal connectors (any half circle joins them) the band is taken on the side
    away from the other two connectors, where the crossing constraint leaves room.
    """
    pi, pj = p[:, :, _I], p[:, :, _J]
    cos = np.clip(np.einsum("...k,...k->...", pi, pj), -1.0, 1.0)
    sin = np.sqrt(1.0 - cos * cos)
    e = pj - cos[..., None] * pi
    flat = sin < 1e-6
    if flat.any():
        away = -(p[:, :, _OTHER_A] + p[:, :, _OTHER_B])
        away -= np.einsum("...k,...k->...", away, pi)[..., None] * pi
        away /= np.maximum(np.linalg.norm(away, axis=-1, keepdims=True), 1e-300)
        e = np.where(flat[..., None], away, e / np.maximum(sin, 1e-300)[..., None])
    else:
        e /= sin[..., None]
    return np.arccos(cos), e


def body_elements(pose: AssemblyPose, body: BodyModel = DEFAULT_BODY) -> BodyElements:
    """All collision elements of all modules of ``pose`` (batch flattened to B)."""
    n = pose.module_frames.shape[-3]
    states = int(np.prod(pose.module_frames.shape[:-3], dtype=np.intp))
    frames = pose.connector_frames.reshape(states, n, 4, 4, 4)
    centres = pose.module_frames.reshape(states, n, 4, 4)[..., :3, 3]
    p = frames[..., :3, 2]  # (B, N, 4, 3) outward connector axes
    eps = body.puck_ball_mm
    disc = body.connector_radius_mm - eps
    depth = body.L_mm - eps * np.array([1.0, 3.0])  # two pucks per connector
    puck_c = centres[:, :, None, None, :] + depth[None, None, None, :, None] * p[:, :, :, None, :]
    puck_c = puck_c.reshape(*centres.shape[:2], 8, 3)
    puck_n = np.repeat(p, 2, axis=2)

    delta, e = _band_tangents(p)
    trim = body.band_trim_rad
    s_count = body.band_segments
    span = np.maximum(delta - 2 * trim, 0.0)
    t = trim + span[..., None] * (np.arange(s_count + 1) / s_count)  # (B, N, 6, S+1)
    radius = 2 * body.band_centre_mm / (1 + np.cos(span / (2 * s_count)))
    pi = p[:, :, _I]
    direction = np.cos(t)[..., None] * pi[..., None, :] + np.sin(t)[..., None] * e[..., None, :]
    points = centres[:, :, None, None, :] + radius[..., None, None] * direction
    segments = np.stack([points[..., :-1, :], points[..., 1:, :]], axis=-2)
    segments = segments.reshape(*centres.shape[:2], 6 * s_count, 2, 3)

    rho = body.band_half_thickness_mm
    seg_mid = segments.mean(axis=-2)
    half_chord = radius * np.sin(span / (2 * s_count))  # each capsule's half length
    seg_r = np.repeat(half_chord, s_count, axis=-1) + rho
    puck_r = np.full(puck_c.shape[:-1], disc + eps)
    tilt = np.sqrt(np.maximum(0.0, 1.0 - puck_n[..., 2] ** 2))
    return BodyElements(
        module_centres=centres,
        puck_centres=puck_c,
        puck_normals=puck_n,
        segments=segments,
        centres=np.concatenate([puck_c, seg_mid], axis=2),
        radii=np.concatenate([puck_r, seg_r], axis=2),
        lowest_z=np.concatenate(
            [puck_c[..., 2] - disc * tilt - eps, segments[..., 2].min(axis=-1) - rho], axis=2
        ),
        puck_disc_mm=disc,
        puck_ball_mm=eps,
        band_ball_mm=rho,
    )
