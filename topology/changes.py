"""Changes a planner applies to a configuration, as plain values.

A plan step is a sequence of these; :meth:`topology.configuration.Configuration.apply`
performs one. A transition, for example, is ``Connect`` of the new pair, then
``SetLocked(old_parent_port, False)``, and later ``Disconnect`` once the faces part.
"""

from __future__ import annotations

from dataclasses import dataclass

from topology.parts import Port

__all__ = ["Change", "Connect", "Disconnect", "SetJointState", "SetLocked"]


@dataclass(frozen=True, slots=True)
class Connect:
    """Mate two free ports at ``deflection_quarters`` * 90 deg."""

    a: Port
    b: Port
    deflection_quarters: int = 0
    locked: bool = True


@dataclass(frozen=True, slots=True)
class SetLocked:
    """Lock or release the connection at ``port`` (the faces stay together)."""

    port: Port
    locked: bool


@dataclass(frozen=True, slots=True)
class Disconnect:
    """Remove the connection at ``port`` (the faces part)."""

    port: Port


@dataclass(frozen=True, slots=True)
class SetJointState:
    """Set one module's six SLG angles (radians, order AB, AC, AD, BC, BD, CD)."""

    module_id: str
    slg_rad: tuple[float, float, float, float, float, float]


Change = Connect | SetLocked | Disconnect | SetJointState
