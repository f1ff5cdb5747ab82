"""The one place where degrees (the edges: CLI, JSON, HTTP) become radians and back."""

from __future__ import annotations

import math
from typing import TypeVar

import numpy as np
import numpy.typing as npt

__all__ = ["deg_to_rad", "rad_to_deg"]

_T = TypeVar("_T", float, npt.NDArray[np.float64])


def deg_to_rad(value_deg: _T) -> _T:
    """Degrees to radians, for a float or an array."""
    if isinstance(value_deg, np.ndarray):
        return np.deg2rad(value_deg)
    return math.radians(value_deg)


def rad_to_deg(value_rad: _T) -> _T:
    """Radians to degrees, for a float or an array."""
    if isinstance(value_rad, np.ndarray):
        return np.rad2deg(value_rad)
    return math.degrees(value_rad)
