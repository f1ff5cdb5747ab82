"""One module's kinematics, batch-first: pose parameters, connector vectors, SLG angles.

Pose parameters (docs/model.md) are ``(phi_A, phi_B, theta_B, phi_C, theta_C)`` in rad,
for the roles A, B, C relative to the input connector D, in the module frame {O}:
D at ``-z``, A at azimuth 0. SLG angles are physical: the arcs between the home-named
connectors in the order AB, AC, AD, BC, BD, CD, whichever connector is the input.

>>> import numpy as np
>>> pose = np.radians([0.0, 11.6, -175.4, 33.8, 53.0])
>>> slg = pose_to_slg(pose)
>>> back, residual = slg_to_pose(slg)
>>> bool(np.allclose(wrap_pose(back), wrap_pose(pose), atol=1e-9)), bool(residual < 1e-9)
(True, True)
"""

from __future__ import annotations

from functools import cache
from typing import Final

import numpy as np
import numpy.typing as npt

from kinematics._types import FloatArray, Frames, Poses, SlgAngles, Vectors
from kinematics.constants import (
    CONNECTOR_INDEX,
    CONNECTORS,
    OUTER_PARTNER,
    ROLE_TABLE,
    SLG_INDEX,
    SLG_PAIRS,
    TABLE_I,
)
from topology.errors import PoseInputError

__all__ = [
    "as_poses",
    "connector_frames",
    "interpolate_poses",
    "physical_vectors",
    "pose_from_vectors",
    "pose_to_slg",
    "pose_to_vectors",
    "role_permutation",
    "slg_permutation",
    "slg_to_pose",
    "vectors_to_slg",
    "wrap_pose",
]

_I = np.array([p[0] for p in SLG_PAIRS])
_J = np.array([p[1] for p in SLG_PAIRS])
_TWO_PI: Final = 2.0 * np.pi


def as_poses(pose: npt.ArrayLike, *, where: str = "pose") -> Poses:
    """Check and convert pose parameters to a float array of shape (..., 5).

    Raises:
        PoseInputError: wrong last dimension or a value that is not finite.
    """
    arr = np.asarray(pose, dtype=np.float64)
    if arr.ndim == 0 or arr.shape[-1] != 5:
        raise PoseInputError(f"{where}: expected 5 pose parameters, got shape {arr.shape}")
    bad = ~np.isfinite(arr)
    if bad.any():
        index = tuple(int(i) for i in np.argwhere(bad)[0])
        raise PoseInputError(f"{where}{list(index)}: pose parameter is not a finite number")
    return arr


def wrap_pose(pose: npt.ArrayLike) -> Poses:
    """Azimuths wrapped to [0, 2 pi); elevations unchanged."""
    arr = np.array(pose, dtype=np.float64)
    arr[..., [2, 4]] = np.mod(arr[..., [2, 4]], _TWO_PI)
    return arr


def _unit(phi: FloatArray, theta: FloatArray) -> Vectors:
    c = np.cos(phi)
    return np.stack([c * np.cos(theta), c * np.sin(theta), np.sin(phi)], axis=-1)


def pose_to_vectors(pose: npt.ArrayLike) -> Vectors:
    """Unit vectors of the roles A, B, C, D in {O}; shape (..., 4, 3)."""
    p = np.asarray(pose, dtype=np.float64)
    zero = np.zeros(p.shape[:-1])
    a = _unit(p[..., 0], zero)
    b = _unit(p[..., 1], p[..., 2])
    c = _unit(p[..., 3], p[..., 4])
    d = np.zeros_like(a)
    d[..., 2] = -1.0
    return np.stack([a, b, c, d], axis=-2)


def pose_from_vectors(vectors: npt.ArrayLike) -> Poses:
    """Pose parameters of role vectors A, B, C, D given in any frame; shape (..., 5).

    The frame {O} is rebuilt from D and A: ``z = -d``, ``x`` towards A's azimuth.
    """
    v = np.asarray(vectors, dtype=np.float64)
    a, b, c, d = (v[..., k, :] for k in range(4))
    z = -d
    x = a - np.sum(a * z, axis=-1, keepdims=True) * z
    norm = np.linalg.norm(x, axis=-1, keepdims=True)
    x = np.where(norm > 1e-12, x / np.maximum(norm, 1e-300), _any_perpendicular(z))
    y = np.cross(z, x)

    def angles(p: FloatArray) -> tuple[FloatArray, FloatArray]:
        pz = np.clip(np.sum(p * z, axis=-1), -1.0, 1.0)
        return np.arcsin(pz), np.arctan2(np.sum(p * y, axis=-1), np.sum(p * x, axis=-1))

    phi_a, _ = angles(a)
    phi_b, theta_b = angles(b)
    phi_c, theta_c = angles(c)
    return wrap_pose(np.stack([phi_a, phi_b, theta_b, phi_c, theta_c], axis=-1))


def _any_perpendicular(z: FloatArray) -> FloatArray:
    helper = np.where(np.abs(z[..., :1]) < 0.9, [1.0, 0.0, 0.0], [0.0, 1.0, 0.0])
    x = np.cross(np.cross(z, helper), z)
    return x / np.linalg.norm(x, axis=-1, keepdims=True)


def vectors_to_slg(vectors: npt.ArrayLike) -> SlgAngles:
    """Arc angles between connector vectors in SLG order; shape (..., 6).

    Uses atan2 of the cross and dot products, accurate near 0 and near pi.
    """
    v = np.asarray(vectors, dtype=np.float64)
    p, q = v[..., _I, :], v[..., _J, :]
    cross = np.linalg.norm(np.cross(p, q), axis=-1)
    return np.arctan2(cross, np.sum(p * q, axis=-1))


@cache
def role_permutation(input_connector: str) -> npt.NDArray[np.intp]:
    """Index array ``perm`` with ``physical[k] = roles[perm[k]]`` (both in A, B, C, D order).

    Raises:
        PoseInputError: ``input_connector`` is not one of A, B, C, D.
    """
    if input_connector not in ROLE_TABLE:
        raise PoseInputError(f"input connector must be one of A, B, C, D, got {input_connector!r}")
    physical_for_role = dict(zip("DABC", ROLE_TABLE[input_connector], strict=True))
    perm = np.empty(4, dtype=np.intp)
    for role, physical in physical_for_role.items():
        perm[CONNECTOR_INDEX[physical]] = CONNECTOR_INDEX[role]
    perm.setflags(write=False)
    return perm


@cache
def slg_permutation(input_connector: str) -> npt.NDArray[np.intp]:
    """Index array ``perm`` with ``role_slg = physical_slg[..., perm]``."""
    to_physical = role_permutation(input_connector)
    role_of_physical = {int(to_physical[k]): k for k in range(4)}
    perm = np.empty(6, dtype=np.intp)
    for k, (i, j) in enumerate(SLG_PAIRS):  # k: a role edge (i, j)
        pi, pj = sorted((role_of_physical[i], role_of_physical[j]))
        perm[k] = SLG_INDEX[CONNECTORS[pi] + CONNECTORS[pj]]
    perm.setflags(write=False)
    return perm


def physical_vectors(pose: npt.ArrayLike, input_connector: str = "D") -> Vectors:
    """Unit vectors of the physical connectors A, B, C, D in {O}; shape (..., 4, 3)."""
    return pose_to_vectors(pose)[..., role_permutation(input_connector), :]


def pose_to_slg(pose: npt.ArrayLike, input_connector: str = "D") -> SlgAngles:
    """The six physical SLG angles of a pose whose input is ``input_connector``."""
    return vectors_to_slg(physical_vectors(pose, input_connector))


def _initial_pose(role_slg: FloatArray) -> Poses:
    # Closed form from five angles (AD, BD, CD, AB, AC); handedness puts C at
    # theta in (0, pi) and B at theta in (pi, 2 pi).
    ab, ac, ad, _bc, bd, cd = (role_slg[..., k] for k in range(6))
    half = np.pi / 2
    phi_a, phi_b, phi_c = ad - half, bd - half, cd - half

    def azimuth(delta: FloatArray, phi: FloatArray) -> FloatArray:
        den = np.cos(phi_a) * np.cos(phi)
        cos_t = (np.cos(delta) - np.sin(phi_a) * np.sin(phi)) / np.where(
            np.abs(den) > 1e-9, den, 1e-9
        )
        return np.arccos(np.clip(cos_t, -1.0, 1.0))

    theta_b = _TWO_PI - azimuth(ab, phi_b)
    theta_c = azimuth(ac, phi_c)
    return np.stack([phi_a, phi_b, theta_b, phi_c, theta_c], axis=-1)


def _jacobian(pose: Poses) -> tuple[FloatArray, FloatArray]:
    """SLG angles (role order) and their Jacobian (..., 6, 5) w.r.t. the pose."""
    v = pose_to_vectors(pose)
    delta = vectors_to_slg(v)
    p, q = v[..., _I, :], v[..., _J, :]

    # d(delta)/dp = -(unit tangent at p towards q); bounded also near delta = pi.
    def tangent(a: FloatArray, b: FloatArray) -> FloatArray:
        t = b - np.sum(a * b, axis=-1, keepdims=True) * a
        n = np.linalg.norm(t, axis=-1, keepdims=True)
        return t / np.maximum(n, 1e-12)

    tp, tq = tangent(p, q), tangent(q, p)
    phi = pose[..., [0, 1, 3]]
    theta = np.stack([np.zeros(pose.shape[:-1]), pose[..., 2], pose[..., 4]], axis=-1)
    sp, cp, st, ct = np.sin(phi), np.cos(phi), np.sin(theta), np.cos(theta)
    dphi = np.stack([-sp * ct, -sp * st, cp], axis=-1)  # (..., 3 connectors, 3)
    dtheta = np.stack([-cp * st, cp * ct, np.zeros_like(cp)], axis=-1)
    # derivative of each connector vector (A, B, C; D fixed) w.r.t. each parameter
    dv = np.zeros((*pose.shape[:-1], 4, 5, 3))
    dv[..., 0, 0, :] = dphi[..., 0, :]
    dv[..., 1, 1, :] = dphi[..., 1, :]
    dv[..., 1, 2, :] = dtheta[..., 1, :]
    dv[..., 2, 3, :] = dphi[..., 2, :]
    dv[..., 2, 4, :] = dtheta[..., 2, :]
    jac = -np.einsum("...ek,...epk->...ep", tp, dv[..., _I, :, :])
    jac -= np.einsum("...ek,...epk->...ep", tq, dv[..., _J, :, :])
    return delta, jac


def slg_to_pose(
    slg_rad: npt.ArrayLike,
    input_connector: str = "D",
    *,
    iterations: int = 12,
    damping: float = 1e-9,
) -> tuple[Poses, FloatArray]:
    """Forward kinematics from six (sensed) SLG angles, by least squares over all six.

    A closed form from five angles starts a damped Gauss-Newton fit of all six; its
    Jacobian uses unit tangents, so it stays well-behaved near 180 deg. Of a shape and
    its mirror image (same six angles) the right-handed one (eq. 5) is returned.

    Args:
        slg_rad: (..., 6) physical SLG angles in rad, order AB, AC, AD, BC, BD, CD.
        input_connector: the physical connector that is the input (role D).

    Returns:
        The pose parameters (..., 5) and the RMS residual (...) in rad: how far the
        six angles are from any valid shape (the unfold error).

    Raises:
        PoseInputError: wrong shape or values that are not finite.
    """
    slg = np.asarray(slg_rad, dtype=np.float64)
    if slg.ndim == 0 or slg.shape[-1] != 6:
        raise PoseInputError(f"expected six SLG angles, got shape {slg.shape}")
    if not np.isfinite(slg).all():
        raise PoseInputError("SLG angles must be finite numbers")
    target = slg[..., slg_permutation(input_connector)]
    pose = _initial_pose(target)
    eye = np.eye(5)
    for _ in range(iterations):
        delta, jac = _jacobian(pose)
        r = delta - target
        jt = np.swapaxes(jac, -1, -2)
        lhs = jt @ jac + damping * eye
        step = np.linalg.solve(lhs, -(jt @ r[..., None]))[..., 0]
        pose = pose + step
        if np.max(np.abs(step), initial=0.0) < 1e-13:
            break
    v = pose_to_vectors(pose)
    delta = vectors_to_slg(v)
    residual = np.sqrt(np.mean((delta - target) ** 2, axis=-1))
    # A shape and its mirror image share all six angles; the robot is built
    # right-handed (eq. 5), so mirror (theta -> -theta) wherever the fit is not.
    ab, ac, ad = (v[..., k, :] - v[..., 0, :] for k in (1, 2, 3))
    mirrored = np.sum(ab * np.cross(ac, ad), axis=-1) < 0  # det[B-A, C-A, D-A]
    pose[..., 2] = np.where(mirrored, -pose[..., 2], pose[..., 2])
    pose[..., 4] = np.where(mirrored, -pose[..., 4], pose[..., 4])
    return wrap_pose(pose), residual


def connector_frames(
    pose: npt.ArrayLike, input_connector: str = "D", *, L_mm: float = TABLE_I.L_mm
) -> Frames:
    """Outward frames F_P of the physical connectors A, B, C, D in {O}; (..., 4, 4, 4).

    Origin ``L p``, ``z = p``, ``x`` the unit tangent at P along its Outer SLG towards
    its Outer partner, ``y = z x x``. Undefined when the Outer partner is antipodal.
    """
    v = physical_vectors(pose, input_connector)
    partner = np.array([CONNECTOR_INDEX[OUTER_PARTNER[c]] for c in CONNECTORS])
    q = v[..., partner, :]
    x = q - np.sum(v * q, axis=-1, keepdims=True) * v
    x /= np.maximum(np.linalg.norm(x, axis=-1, keepdims=True), 1e-12)
    y = np.cross(v, x)
    frames = np.zeros((*v.shape[:-1], 4, 4))
    frames[..., :3, 0] = x
    frames[..., :3, 1] = y
    frames[..., :3, 2] = v
    frames[..., :3, 3] = L_mm * v
    frames[..., 3, 3] = 1.0
    return frames


def interpolate_poses(p0: npt.ArrayLike, p1: npt.ArrayLike, n: int) -> Poses:
    """``n`` poses from ``p0`` to ``p1`` (both included), linear in pose parameters.

    Azimuths take the short way round. Shape (n, 5).
    """
    if n < 2:
        raise PoseInputError(f"interpolate_poses needs n >= 2, got {n}")
    a, b = as_poses(p0, where="p0"), as_poses(p1, where="p1")
    diff = b - a
    diff[..., [2, 4]] = (diff[..., [2, 4]] + np.pi) % _TWO_PI - np.pi
    s = np.linspace(0.0, 1.0, n).reshape((n,) + (1,) * a.ndim)
    return a + s * diff
