"""How well two connector faces line up for mating (docs/model.md, "Connector frames
and mating"): the one measure of face error, used for closures, transitions, the
planner's inverse kinematics and the simulator.

Mated faces coincide: origins equal, ``z_Q = -z_P``, and ``x_Q`` is ``x_P`` rotated by
the deflection about ``z_P`` (a multiple of 90 deg; symmetric in P and Q). For two free
connectors this measures how far they are from mating; for a connection it is the
closure error (zero along the spanning tree by construction).

>>> import numpy as np
>>> a = np.eye(4)
>>> b = np.diag([1.0, -1.0, -1.0, 1.0])           # facing a, deflection 0
>>> m = measure_alignment(a, b)
>>> float(m.position_error_mm), float(m.axis_error_rad), int(m.quarters)
(0.0, 0.0, 0)
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Final

import numpy as np
import numpy.typing as npt

from kinematics._types import BoolArray, FloatArray

__all__ = [
    "DEFAULT_ALIGNMENT_TOLERANCES",
    "Alignment",
    "AlignmentTolerances",
    "measure_alignment",
]

_QUARTER: Final = math.pi / 2


@dataclass(frozen=True, kw_only=True)
class AlignmentTolerances:
    """When two faces count as aligned (connectable, or a closed loop).

    Defaults: 3 mm between the face centres, 2 deg between the axes, 5 deg of twist
    from the nearest multiple of 90 deg (the connector's magnets pull it the rest).
    """

    position_mm: float = 3.0
    axis_rad: float = math.radians(2.0)
    deflection_rad: float = math.radians(5.0)

    def __post_init__(self) -> None:
        for name in ("position_mm", "axis_rad", "deflection_rad"):
            value = getattr(self, name)
            if not (math.isfinite(value) and value >= 0):
                raise ValueError(f"AlignmentTolerances.{name} must be finite and >= 0")


DEFAULT_ALIGNMENT_TOLERANCES: Final = AlignmentTolerances()


@dataclass(frozen=True)
class Alignment:
    """Alignment of pairs of faces; every field has the batch shape (...).

    Attributes:
        position_error_mm: distance between the two face centres.
        axis_error_rad: angle between ``z_Q`` and ``-z_P``.
        deflection_rad: angle of ``x_Q`` about ``z_P`` from ``x_P``, in [0, 2 pi).
        quarters: the nearest multiple of 90 deg (0..3), or the expected one when
            given to :func:`measure_alignment`.
        deflection_error_rad: ``|deflection - quarters * 90 deg|``, wrapped, in [0, pi].
    """

    position_error_mm: FloatArray
    axis_error_rad: FloatArray
    deflection_rad: FloatArray
    quarters: npt.NDArray[np.intp]
    deflection_error_rad: FloatArray

    def twist_from_rad(self, claimed_rad: float) -> FloatArray:
        """``|deflection - claimed|``, wrapped to [0, pi] (any claimed angle, in rad)."""
        return _wrapped(self.deflection_rad - claimed_rad)

    def within(self, tolerances: AlignmentTolerances = DEFAULT_ALIGNMENT_TOLERANCES) -> BoolArray:
        """True where all three errors are within ``tolerances``."""
        ok: BoolArray = (
            (self.position_error_mm <= tolerances.position_mm)
            & (self.axis_error_rad <= tolerances.axis_rad)
            & (self.deflection_error_rad <= tolerances.deflection_rad)
        )
        return ok


def measure_alignment(
    frame_p: npt.ArrayLike,
    frame_q: npt.ArrayLike,
    *,
    expected_quarters: npt.ArrayLike | None = None,
) -> Alignment:
    """Alignment of faces P and Q from their world frames, (..., 4, 4) each.

    Args:
        frame_p, frame_q: outward connector (or dock) frames; broadcast together.
        expected_quarters: (...) deflection the faces should have (0..3); when None
            the nearest multiple of 90 deg is used.
    """
    fp, fq = np.asarray(frame_p, dtype=np.float64), np.asarray(frame_q, dtype=np.float64)
    xp, zp, op = fp[..., :3, 0], fp[..., :3, 2], fp[..., :3, 3]
    xq, zq, oq = fq[..., :3, 0], fq[..., :3, 2], fq[..., :3, 3]
    position = np.linalg.norm(oq - op, axis=-1)
    # atan2 of |cross| and dot stays accurate for small angles (arccos does not).
    axis = np.arctan2(np.linalg.norm(np.cross(zp, -zq), axis=-1), np.sum(zp * -zq, axis=-1))
    deflection = np.mod(
        np.arctan2(np.sum(np.cross(xp, xq) * zp, axis=-1), np.sum(xp * xq, axis=-1)),
        2 * math.pi,
    )
    if expected_quarters is None:
        quarters = np.rint(deflection / _QUARTER).astype(np.intp) % 4
    else:
        quarters = np.broadcast_to(np.asarray(expected_quarters, dtype=np.intp), deflection.shape)
    error = _wrapped(deflection - quarters * _QUARTER)
    return Alignment(position, axis, deflection, quarters, error)


def _wrapped(diff: FloatArray) -> FloatArray:
    """``|diff|`` wrapped to [0, pi]."""
    out: FloatArray = np.abs(np.mod(diff + math.pi, 2 * math.pi) - math.pi)
    return out
