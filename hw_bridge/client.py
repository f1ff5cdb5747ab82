"""A module as the control code sees it: calibrated readings in, relay commands out.

:class:`ModuleClient` wraps a :class:`~hw_bridge.link.Link` with the module's
calibration (eq. 7). A reading is fresh or flagged: an SLG whose sensor reports a
failure reads NaN, never an old angle.
"""

from __future__ import annotations

import math
from collections import deque
from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np
import numpy.typing as npt

from kinematics.calibration import SlgCalibration
from kinematics.constants import SLG_NAMES
from topology.errors import DeviceFault, ProtocolError, SensorFault

from .codes import (
    FAULTS_DEFINED,
    HORIZON_MS,
    MOTOR_COUNT,
    NO_SLG,
    SLG_COUNT,
    ConnectorPhase,
    Direction,
    Fault,
    SensorStatus,
)
from .link import Link
from .messages import (
    ClearFaults,
    ConnectorAction,
    ConnectorCommand,
    Drive,
    Halt,
    Nack,
    ReadState,
    Segment,
    State,
    Stop,
)

__all__ = ["DriveEntry", "ModuleClient", "Reading", "raw_to_sensed_rad"]

DriveEntry = tuple[Direction, int]
_OFF: DriveEntry = (Direction.OFF, 0)
_COUNTS_PER_TURN = 4096
_MIN_WINDOW_MS = 5  # a shorter segment is not sent
_CLOCK_SLACK_S = 0.002  # uptime_ms is whole milliseconds, sampled inside the round trip


def raw_to_sensed_rad(raw: npt.ArrayLike) -> npt.NDArray[np.float64]:
    """AS5600 RAW ANGLE counts (0..4095) to delta_s in rad."""
    return np.asarray(raw, dtype=np.float64) * (2.0 * math.pi / _COUNTS_PER_TURN)


def sensed_rad_to_raw(sensed_rad: npt.ArrayLike) -> tuple[int, ...]:
    """delta_s in rad to the nearest AS5600 counts (0..4095)."""
    counts = np.round(np.asarray(sensed_rad, dtype=np.float64) * (_COUNTS_PER_TURN / (2 * math.pi)))
    return tuple(int(c) % _COUNTS_PER_TURN for c in counts)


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
    queued: int = 0
    """Setpoint segments queued on the module (the active one included)."""
    fault_slg: int = NO_SLG
    """The SLG of a latched STALL or SENSOR fault (0xFF: none)."""
    uptime_ms: int = 0
    loops: int = 0
    rx_overruns: int = 0
    rejected: int = 0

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
        # (round trip, offset) of the recent STATEs: few, since a simulated device's
        # clock may drift against the host's when its machine is busy.
        self._clock: deque[tuple[float, float]] = deque(maxlen=8)
        self.clock_steps = 0
        """Times a STATE contradicted the older clock samples (the module's clock stepped)."""
        self._segment_id = 0
        self._last_t1_ms = self._refused_t1_ms = 0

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
        sent, received = self.link.stats.last_exchange
        self.add_clock_sample(received - sent, state.uptime_ms / 1000.0 - (sent + received) / 2)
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
            state.queued,
            state.fault_slg,
            state.uptime_ms,
            state.loops,
            state.rx_overruns,
            state.rejected,
        )

    # ------------------------------------------------------- device time
    def add_clock_sample(self, round_trip_s: float, offset_s: float) -> None:
        """One (round trip, offset) sample of the module's clock.

        A sample places the offset within half its round trip (plus the whole
        milliseconds of ``uptime_ms``). An older sample that the new one contradicts
        is from before the module's clock stepped against the host's (a simulated
        chip that stood still while its process was starved): it is dropped, so the
        estimate follows the step at once instead of keeping the older sample with
        the shortest round trip for the next eight readings.
        """
        slack = _CLOCK_SLACK_S + round_trip_s / 2
        kept = [(r, o) for r, o in self._clock if abs(o - offset_s) <= slack + r / 2]
        if len(kept) < len(self._clock):
            self.clock_steps += 1
            self._clock.clear()
            self._clock.extend(kept)
        self._clock.append((round_trip_s, offset_s))

    def device_ms(self, host_s: float) -> int:
        """The module's clock (ms since its reset) at host time ``host_s``.

        Estimated from the STATE replies: the uptime they carry against the middle
        of their round trip, from the recent reply with the shortest round trip.

        Raises:
            DeviceFault: no STATE was read yet.
        """
        if not self._clock:
            raise DeviceFault(f"{self.link.name}: the module's clock is unknown (no STATE yet)")
        offset = min(self._clock)[1]
        return max(0, round((host_s + offset) * 1000.0))

    def _latest_device_ms(self) -> int:
        """The module's clock now, from the latest STATE alone (no older estimate)."""
        _, offset = self._clock[-1]
        return round((self.link.clock.now() + offset) * 1000.0)

    # ------------------------------------------------------ streaming
    def segment(
        self, t0_s: float, t1_s: float, mask: int, target_rad: npt.ArrayLike
    ) -> Segment | None:
        """The SEGMENT for host times ``t0_s``..``t1_s`` towards calibrated angles.

        None when, on the module's clock, what is queued already reaches within
        5 ms of the window's end, or of the horizon as the latest STATE places it: the
        module's clock stood still (a starved simulator) and the queue holds the
        motion up to there; the schedule goes on from its present, as after a host
        stall, instead of filling the queue with windows of a millisecond.
        """
        # The clock estimate may move by a millisecond between two segments: they
        # must still join without overlapping.
        t0_ms = max(self.device_ms(t0_s), self._last_t1_ms)
        # Never past the horizon as the latest STATE places the module's clock.
        latest = self._latest_device_ms() + HORIZON_MS - 200
        t1_ms = min(self.device_ms(t1_s), latest)
        if t1_ms - t0_ms < _MIN_WINDOW_MS:
            return None
        self._segment_id = (self._segment_id + 1) & 0xFFFF
        raw = sensed_rad_to_raw(self.calibration.sensed_from_actual(target_rad))
        self._refused_t1_ms, self._last_t1_ms = self._last_t1_ms, t1_ms
        return Segment(self._segment_id, t0_ms, t1_ms, mask, raw)

    def segment_again(
        self, t0_s: float, t1_s: float, mask: int, target_rad: npt.ArrayLike
    ) -> Segment | None:
        """The last segment, which the module refused as out of its time window (its
        clock was behind the estimate), placed again by a STATE read now."""
        self._last_t1_ms = self._refused_t1_ms
        self.read()
        return self.segment(t0_s, t1_s, mask, target_rad)

    def begin_segment(self, segment: Segment) -> int:
        return self.link.send(segment)

    def finish_segment(self, seq: int) -> Nack | None:
        """The NACK if the module refused the segment, else None."""
        reply = self.link.collect(seq)
        return reply if isinstance(reply, Nack) else None

    def halt(self) -> None:
        """Empty the module's setpoint queue: every tracked motor off."""
        self.link.command(Halt())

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

    def clear_faults(self, mask: Fault = FAULTS_DEFINED) -> Fault:
        self.link.command(ClearFaults(mask))
        return self.link.faults  # what the ACK says is still latched

    def connector(
        self, connector: int, action: ConnectorAction, times_ms: tuple[int, int, int] = (0, 0, 0)
    ) -> None:
        self.link.command(ConnectorCommand(connector, action, *times_ms))
