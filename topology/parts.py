"""Small immutable values of a configuration: ports, connections, docks.

Physical connectors keep their home names A, B, C, D; which one is a module's input
is derived from the spanning tree (:mod:`topology.tree`), never stored.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Literal

from topology.errors import StructureError

__all__ = ["CONNECTOR_ORDER", "Connection", "Connector", "Dock", "Port", "Vec3"]

Connector = Literal["A", "B", "C", "D"]
#: Physical connectors in their fixed order (also the order children are visited in).
CONNECTOR_ORDER: tuple[Connector, ...] = ("A", "B", "C", "D")
Vec3 = tuple[float, float, float]


@dataclass(frozen=True, slots=True, order=True)
class Port:
    """One mating face: a module's physical connector, or a dock (``connector=None``)."""

    node: str
    connector: Connector | None = None

    @classmethod
    def of_module(cls, module_id: str, connector: str) -> Port:
        """The port of ``module_id``'s connector; raises StructureError on a bad name."""
        if connector not in CONNECTOR_ORDER:
            raise StructureError(f"module {module_id!r}: unknown connector {connector!r}")
        return cls(module_id, connector)

    @classmethod
    def of_dock(cls, dock_id: str) -> Port:
        return cls(dock_id, None)

    @property
    def is_dock(self) -> bool:
        return self.connector is None

    def __str__(self) -> str:
        return self.node if self.connector is None else f"{self.node}.{self.connector}"


@dataclass(frozen=True, slots=True)
class Connection:
    """Two mated faces at a deflection of ``deflection_quarters`` * 90 deg.

    The deflection is symmetric in the two ends (MODEL.md), so ``Connection(a, b, ...)``
    and ``Connection(b, a, ...)`` are the same physical connection; see
    :meth:`normalized`. ``locked``: the hooks hold; a released connection's faces still
    touch but carry no load and do not define the spanning tree.

    Raises:
        StructureError: a deflection outside 0..3 quarter turns, or both ends the same.
    """

    a: Port
    b: Port
    deflection_quarters: int = 0
    locked: bool = True

    def __post_init__(self) -> None:
        if self.deflection_quarters not in (0, 1, 2, 3):
            raise StructureError(
                f"connection {self.a} - {self.b}: deflection must be 0..3 quarter turns, "
                f"got {self.deflection_quarters!r}"
            )
        if self.a.node == self.b.node:
            raise StructureError(f"connection {self.a} - {self.b}: both ends on {self.a.node!r}")

    @property
    def ports(self) -> tuple[Port, Port]:
        return (self.a, self.b)

    @property
    def deflection_rad(self) -> float:
        """The deflection angle in radians (0, pi/2, pi or 3pi/2)."""
        return self.deflection_quarters * (math.pi / 2)

    def other(self, port: Port) -> Port:
        """The end facing ``port``; raises StructureError if ``port`` is not an end."""
        if port == self.a:
            return self.b
        if port == self.b:
            return self.a
        raise StructureError(f"{port} is not an end of connection {self.a} - {self.b}")

    def normalized(self) -> Connection:
        """The same connection with its ends in sorted order (for comparisons)."""
        if self.b < self.a:
            return Connection(self.b, self.a, self.deflection_quarters, self.locked)
        return self

    def __str__(self) -> str:
        state = "locked" if self.locked else "released"
        return f"{self.a} - {self.b} ({90 * self.deflection_quarters} deg, {state})"


def _unit(v: Vec3, what: str) -> Vec3:
    n = math.sqrt(sum(c * c for c in v))
    if not math.isfinite(n) or n < 1e-9:
        raise StructureError(f"{what}: not a usable direction {v!r}")
    return (v[0] / n, v[1] / n, v[2] / n)


@dataclass(frozen=True, slots=True)
class Dock:
    """A connector frame fixed to the world.

    ``position_mm``: centre of the mating face; ``z_axis``: outward unit normal;
    ``x_axis``: unit deflection reference, perpendicular to ``z_axis``. Build with
    :meth:`create`, which normalises the axes.
    """

    id: str
    position_mm: Vec3
    z_axis: Vec3 = (0.0, 0.0, 1.0)
    x_axis: Vec3 = (1.0, 0.0, 0.0)

    @classmethod
    def create(
        cls,
        dock_id: str,
        position_mm: Vec3,
        z_axis: Vec3 = (0.0, 0.0, 1.0),
        x_axis: Vec3 = (1.0, 0.0, 0.0),
        *,
        perpendicular_tol: float = 1e-3,
    ) -> Dock:
        """A dock with unit axes; ``x_axis`` is made exactly perpendicular to ``z_axis``.

        Raises:
            StructureError: a zero axis, or axes whose normalised dot product exceeds
                ``perpendicular_tol`` in magnitude.
        """
        z = _unit(z_axis, f"dock {dock_id!r} z_axis")
        x = _unit(x_axis, f"dock {dock_id!r} x_axis")
        dot = sum(a * b for a, b in zip(z, x, strict=True))
        if abs(dot) > perpendicular_tol:
            raise StructureError(f"dock {dock_id!r}: x_axis is not perpendicular to z_axis")
        x = _unit((x[0] - dot * z[0], x[1] - dot * z[1], x[2] - dot * z[2]), dock_id)
        pos = (float(position_mm[0]), float(position_mm[1]), float(position_mm[2]))
        return cls(dock_id, pos, z, x)
