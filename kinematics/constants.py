"""The robot's constants (Table I) and the names every part agrees on (docs/model.md).

Table I describes the built robot; eqs. (1)-(4) are a design calculator that does
not reproduce it (:func:`slg_design` reports by how much).
"""

from __future__ import annotations

import math
from dataclasses import dataclass, fields
from typing import Final

__all__ = [
    "CONNECTORS",
    "CONNECTOR_INDEX",
    "OUTER_PARTNER",
    "ROLE_TABLE",
    "SLG_INDEX",
    "SLG_NAMES",
    "SLG_PAIRS",
    "SLG_TYPES",
    "TABLE_I",
    "ModuleGeometry",
    "SlgDesign",
    "slg_design",
]

CONNECTORS: Final = ("A", "B", "C", "D")
CONNECTOR_INDEX: Final = {name: i for i, name in enumerate(CONNECTORS)}

#: The six SLGs in the order used everywhere (files, protocol, arrays).
SLG_NAMES: Final = ("AB", "AC", "AD", "BC", "BD", "CD")
SLG_INDEX: Final = {name: i for i, name in enumerate(SLG_NAMES)}
#: Connector index pairs of the six SLGs, in ``SLG_NAMES`` order.
SLG_PAIRS: Final = tuple((CONNECTOR_INDEX[n[0]], CONNECTOR_INDEX[n[1]]) for n in SLG_NAMES)

#: The three SLG types, each a pair of opposite edges.
SLG_TYPES: Final = {"outer": ("AD", "BC"), "middle": ("BD", "AC"), "inner": ("CD", "AB")}
#: Each connector is fixed to its Outer SLG; its Outer partner shares that SLG.
OUTER_PARTNER: Final = {"A": "D", "D": "A", "B": "C", "C": "B"}

#: ``ROLE_TABLE[input]`` is the physical connector that plays roles D, A, B, C when
#: ``input`` is the input connector (docs/model.md, "Input connector and relabeling").
ROLE_TABLE: Final = {
    "D": ("D", "A", "B", "C"),
    "A": ("A", "D", "C", "B"),
    "B": ("B", "C", "D", "A"),
    "C": ("C", "B", "A", "D"),
}


@dataclass(frozen=True, kw_only=True)
class ModuleGeometry:
    """Dimensions of one module as built (Table I). Lengths in mm, angles in rad."""

    r_mm: float = 3.0
    """Radius of the hinge holes between rods."""
    w_mm: float = 9.0
    """Width of a rod."""
    l_mm: float = 31.0
    """Length of a rod."""
    alpha_rad: float = math.radians(20.0)
    """Deflection angle of the edge rod; the sensor offset is 2 alpha (eq. 7)."""
    lambda_mm: float = 7.0
    """Interference adjustment length."""
    kappa: float = 0.38
    """Lever arm adjustment factor."""
    connector_radius_mm: float = 16.7
    """Table I's "R = 16.7 mm", read as a radius: the connector is 33 mm across."""
    L_mm: float = 98.26
    """Distance from the module centre to a connector's mating face."""
    l_dk_mm: float = 8.0
    """Approach gap between two connectors before they lock."""
    delta_min_rad: float = math.radians(60.0)
    delta_max_rad: float = math.radians(180.0)
    delta_e_max_rad: float = math.radians(9.0)
    """Largest unfold-angle error of an SLG under load."""

    def __post_init__(self) -> None:
        for f in fields(self):
            value = getattr(self, f.name)
            if not (math.isfinite(value) and value > 0):
                raise ValueError(f"ModuleGeometry.{f.name} must be finite and > 0, got {value}")
        if not self.delta_min_rad < self.delta_max_rad <= math.pi:
            raise ValueError("ModuleGeometry needs delta_min_rad < delta_max_rad <= pi")

    @property
    def centre_distance_mm(self) -> float:
        """Distance between the centres of two connected modules (2 L)."""
        return 2.0 * self.L_mm


TABLE_I: Final = ModuleGeometry()


@dataclass(frozen=True)
class SlgDesign:
    """Result of the SLG design calculator, eqs. (1)-(4), with its gap to Table I."""

    delta_col_rad: float
    l_mm: float
    L_mm: float
    R_mm: float
    L_vs_table_mm: float
    R_vs_table_mm: float


def slg_design(
    *,
    delta_min_rad: float = TABLE_I.delta_min_rad,
    alpha_rad: float = TABLE_I.alpha_rad,
    r_mm: float = TABLE_I.r_mm,
    w_mm: float = TABLE_I.w_mm,
    lambda_mm: float = TABLE_I.lambda_mm,
    l_mm: float | None = None,
    table: ModuleGeometry = TABLE_I,
) -> SlgDesign:
    """Eqs. (1)-(4): rod length l, radius L and connector size R from the design inputs.

    ``l_mm`` overrides eq. (2) (Table I builds with 31 mm where eq. (2) gives 28 mm).

    >>> d = slg_design()
    >>> round(d.l_mm), round(d.L_mm, 2), round(d.R_mm, 2)
    (28, 75.76, 23.07)
    """
    delta_col = delta_min_rad - 2.0 * alpha_rad  # eq. (1)
    if delta_col <= 0:
        raise ValueError("slg_design: delta_min must exceed 2 alpha (eq. 1)")
    if l_mm is None:
        l_mm = math.floor((r_mm + w_mm / 2.0) / (2.0 * math.sin(delta_col / 2.0))) + lambda_mm
    L = l_mm * (1.0 + math.cos(alpha_rad) + math.cos(2.0 * alpha_rad))  # eq. (3)
    R = l_mm * (math.sin(alpha_rad) + math.sin(2.0 * alpha_rad)) - w_mm / 2.0  # eq. (4)
    return SlgDesign(
        delta_col_rad=delta_col,
        l_mm=float(l_mm),
        L_mm=L,
        R_mm=R,
        L_vs_table_mm=L - table.L_mm,
        R_vs_table_mm=R - table.connector_radius_mm,
    )
