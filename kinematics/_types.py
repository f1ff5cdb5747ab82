"""Array aliases that name shapes. ``...`` is any batch shape."""

from __future__ import annotations

from typing import TypeAlias

import numpy as np
import numpy.typing as npt

__all__ = ["BoolArray", "FloatArray", "Frames", "Poses", "SlgAngles", "Vectors"]

FloatArray: TypeAlias = npt.NDArray[np.float64]
BoolArray: TypeAlias = npt.NDArray[np.bool_]
Poses: TypeAlias = npt.NDArray[np.float64]
"""(..., 5): phi_A, phi_B, theta_B, phi_C, theta_C in rad (roles relative to the input)."""
Vectors: TypeAlias = npt.NDArray[np.float64]
"""(..., 4, 3): unit vectors of connectors A, B, C, D from the module centre."""
SlgAngles: TypeAlias = npt.NDArray[np.float64]
"""(..., 6): SLG angles in rad in the order AB, AC, AD, BC, BD, CD."""
Frames: TypeAlias = npt.NDArray[np.float64]
"""(..., 4, 4): homogeneous transforms."""
