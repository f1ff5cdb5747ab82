"""A module as the control code sees it: calibrated readings in, relay commands out.

:class:`ModuleClient` wraps a :class:`~hw_bridge.link.Link` with the module's
calibration (eq. 7). A reading is fresh or flagged: an SLG whose sensor reports a
failure reads NaN, never an old angle.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np
import numpy.typing as npt

from kinematics.calibration import SlgCalibration
from kinematics.constants import SLG_NAMES
from topology.errors import DeviceFault, ProtocolError, SensorFault

from .codes import MOTOR_COUNT, SLG_COUNT, ConnectorPhase, Direction, Fault, SensorStatus
from .link import Link
from .messages import (
    ClearFaults,
    ConnectorAction,
    ConnectorCommand,
    Drive,
    Nack,
    ReadState,
    State,
    Stop,
)

__all__ = ["DriveEntry", "ModuleClient", "Reading", "raw_to_sensed_rad"]

DriveEntry = tuple[Direction, int]
_OFF: DriveEntry = (Direction.OFF, 0)
_COUNTS_PER_TURN = 4096


def raw_to_sensed_rad(raw: npt.ArrayLike) -> npt.NDArray[np.float64]:
    """AS5600 RAW ANGLE counts (0..4095) to delta_s in rad."""
    return np.asarray(raw, dtype=np.float64) * (2.0 * math.pi / _COUNTS_PER_TURN)


@dataclass(frozen=True)
class Reading:
    """One READ_STATE, interpreted. ``slg_rad`` is NaN where ``status`` is not OK."""

    module_id: str
    time_s: float
    slg_rad: npt.NDArray[np.float64]
    status: tuple[SensorStatus, ...]
    faults: Fault
    phases: tuple[ConnectorPhase, ...]
    motors_on: int

    def require_sensors(self, indices: Sequence[int]) -> None:
        """Raise :class:`SensorFault` naming every needed SLG whose sensor failed."""
        bad = [i for i in indices if self.status[i] != SensorStatus.OK]
        if bad:
            names = ", ".join(f"SLG_{SLG_NAMES[i]} ({self.status[i].name})" for i in bad)
            raise SensorFault(f"{self.module_id}: sensor failure on {names}")


class ModuleClient:
    """One module's calibrated I/O over its link.

    Args:
        link: an open link (``link.open()`` done).
        calibration: per-SLG offsets of eq. (7).
    """

    def __init__(self, link: Link, calibration: SlgCalibration | None = None) -> None:
        self.link = link
        self.calibration = calibration or SlgCalibration()
        self._read_seq: int | None = None

    @property
    def module_id(self) -> str:
        return self.link.module_id

    @property
    def fitted(self) -> tuple[bool, ...]:
        """Motor i is fitted (from HELLO's motor mask); 0..5 SLGs, 6..9 connectors."""
        mask = self.link.hello.motor_mask if self.link.hello is not None else 0
        return tuple(bool(mask >> i & 1) for i in range(MOTOR_COUNT))

    # ------------------------------------------------------------ reading
    def begin_read(self) -> None:
        self._read_seq = self.link.send(ReadState())

    def finish_read(self) -> Reading:
        if self._read_seq is None:
            raise DeviceFault(f"{self.link.name}: finish_read without begin_read")
        seq, self._read_seq = self._read_seq, None
        reply = self.link.collect(seq)
        if not isinstance(reply, State):
            raise ProtocolError(f"{self.link.name}: READ_STATE answered with {reply!r}")
        return self._interpret(reply)

    def read(self) -> Reading:
        self.begin_read()
        return self.finish_read()

    def _interpret(self, state: State) -> Reading:
        status = tuple(s.status for s in state.sensors)
        raw = np.array([s.raw if s.ok else 0 for s in state.sensors], dtype=float)
        slg = self.calibration.actual_from_sensed(raw_to_sensed_rad(raw))
        slg = np.where([s.ok for s in state.sensors], slg, np.nan)
        return Reading(
            self.link.name,
            self.link.clock.now(),
            slg,
            status,
            state.faults,
            state.phases,
            state.motors_on,
        )

    # ------------------------------------------------------------ driving
    def begin_drive(self, entries: Sequence[DriveEntry]) -> int:
        return self.link.send(Drive(tuple(entries)))

    def finish_drive(self, seq: int) -> None:
        reply = self.link.collect(seq)
        if isinstance(reply, Nack):
            raise DeviceFault(
                f"{self.link.name}: DRIVE refused: {reply.reason.name}"
                + (f" (latched faults: {reply.faults!r})" if reply.faults else "")
            )

    def drive(self, entries: Sequence[DriveEntry]) -> None:
        self.finish_drive(self.begin_drive(entries))

    def all_off(self) -> None:
        """Every SLG motor off (accepted even while a fault is latched)."""
        self.drive([_OFF] * SLG_COUNT)

    def estop(self) -> None:
        """STOP: every relay open, sequences aborted, ESTOP latched."""
        self.link.command(Stop())

    def clear_faults(self, mask: Fault = Fault.DEADMAN | Fault.ESTOP) -> Fault:
        self.link.command(ClearFaults(mask))
        return self.link.faults  # what the ACK says is still latched

    def connector(
        self, connector: int, action: ConnectorAction, times_ms: tuple[int, int, int] = (0, 0, 0)
    ) -> None:
        self.link.command(ConnectorCommand(connector, action, *times_ms))
