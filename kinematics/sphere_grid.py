"""A latitude-longitude grid of cells on the unit sphere, weighted by their area."""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np
import numpy.typing as npt

from kinematics._types import FloatArray
from topology.errors import InputError

__all__ = ["SphereGrid"]


@dataclass(frozen=True)
class SphereGrid:
    """Latitude-longitude cells of equal angular size on the unit sphere.

    Row ``i`` spans latitudes ``[-pi/2 + i res, -pi/2 + (i+1) res]``, column ``j``
    longitudes ``[j res, (j+1) res]``; ``resolution_rad`` divides pi.
    """

    resolution_rad: float
    n_lat: int = field(init=False)
    n_lon: int = field(init=False)

    def __post_init__(self) -> None:
        res = self.resolution_rad
        n = round(math.pi / res) if math.isfinite(res) and res > 0 else 0
        if n < 2 or abs(n * res - math.pi) > 1e-9:
            raise InputError(
                f"grid resolution {math.degrees(res):g} deg: must divide 180 deg into "
                "at least 2 rows"
            )
        object.__setattr__(self, "n_lat", n)
        object.__setattr__(self, "n_lon", 2 * n)

    @property
    def shape(self) -> tuple[int, int]:
        return (self.n_lat, self.n_lon)

    @property
    def lat_centres_rad(self) -> FloatArray:
        """(n_lat,) latitudes of the cell centres."""
        i = np.arange(self.n_lat, dtype=np.float64)
        lat: FloatArray = -0.5 * math.pi + (i + 0.5) * self.resolution_rad
        return lat

    @property
    def lon_centres_rad(self) -> FloatArray:
        """(n_lon,) longitudes of the cell centres, in [0, 2 pi)."""
        lon: FloatArray = (np.arange(self.n_lon, dtype=np.float64) + 0.5) * self.resolution_rad
        return lon

    @property
    def cell_area(self) -> FloatArray:
        """(n_lat,) area of one cell of each row as a fraction of the sphere."""
        edges = -0.5 * math.pi + np.arange(self.n_lat + 1) * self.resolution_rad
        area: FloatArray = np.diff(np.sin(edges)) * self.resolution_rad / (4.0 * math.pi)
        return area

    def area_of(self, mask: npt.ArrayLike) -> float:
        """Fraction of the sphere covered by the cells where ``mask`` (n_lat, n_lon) holds."""
        m = np.asarray(mask, dtype=bool)
        return float(np.sum(m * self.cell_area[:, None]))
