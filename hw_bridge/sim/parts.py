"""Pieces of the simulated device's state: fault knobs, motors, connector sequences."""

from __future__ import annotations

from dataclasses import dataclass, field

from ..codes import ConnectorPhase, SensorStatus

__all__ = ["RUNNING", "FaultKnobs", "Motor", "Sequence"]

RUNNING = (
    ConnectorPhase.THRUST,
    ConnectorPhase.ROTATE,
    ConnectorPhase.HOLD,
    ConnectorPhase.RELEASING,
)


@dataclass
class FaultKnobs:
    """Fault injection (docs/simulated-device.md, "Fault knobs"). Mutable at run time."""

    drop_rx: float = 0.0
    drop_tx: float = 0.0
    corrupt_rx: float = 0.0
    corrupt_tx: float = 0.0
    delay_s: float = 0.0
    stuck: set[int] = field(default_factory=set)
    sensor_fail: dict[int, SensorStatus] = field(default_factory=dict)
    stalled: set[int] = field(default_factory=set)
    spike: float = 0.0
    """Probability that a sensor read is off by 30 deg (an electrically noisy bus)."""


@dataclass
class Motor:
    direction: int = 0  # requested: -1, 0, +1
    active_from: float = 0.0
    deadline: float = 0.0

    def energised(self, now: float) -> int:
        if self.direction and self.active_from <= now < self.deadline:
            return self.direction
        return 0

    def stop(self) -> None:
        self.direction = 0


@dataclass
class Sequence:
    phase: ConnectorPhase = ConnectorPhase.IDLE
    bounds: tuple[float, ...] = ()  # end times of the phases
    phases: tuple[ConnectorPhase, ...] = ()
