"""Executing a plan on several modules at once, with a truthful journal.

:class:`PlanExecutor` is what the command line and the HTTP service call: build it
with the plan and one :class:`~hw_bridge.client.ModuleClient` per module, call
:meth:`~PlanExecutor.run` (blocking, e.g. in a worker thread), and from any other
thread :meth:`~PlanExecutor.cancel` or :meth:`~PlanExecutor.estop`. Every entry of
the journal records something the devices confirmed (an ACK, a reading, a phase);
``on_event`` receives each entry as it is made, so the caller can persist it.

Statuses: ``queued`` (built, not started), ``running``, ``succeeded``, ``failed`` (a
step could not be executed: start mismatch, stalled motor, sensor failure, time
limit, refused command), ``aborted`` (the caller cancelled or stopped it),
``interrupted`` (a link was lost, a device rebooted or its dead-man tripped: what
the robot did after the last journal entry is unknown).

Every journal entry goes through one function, :meth:`PlanExecutor._record`; it hands
the entry to ``on_event`` and to every listener added with
:meth:`PlanExecutor.add_listener` (a recorder, a persister), in that order.

``run(resume=...)`` goes on from a :class:`~hw_bridge.resume.ResumePoint` (the last
confirmed state of an earlier run's journal) after checking that the robot measures
what the plan has there.
"""

from __future__ import annotations

import contextlib
import enum
import threading
from collections.abc import Callable, Mapping
from dataclasses import dataclass, field
from typing import Any

import numpy as np
import numpy.typing as npt

from kinematics.calibration import estimate_unfold_error
from kinematics.constants import SLG_NAMES
from kinematics.motion import DEFAULT_MOTION, MotionModel
from topology.errors import (
    BridgeError,
    DeviceFault,
    DeviceRebooted,
    ExecutionError,
    LinkError,
    ModurError,
)
from topology.plan import PlanStep
from topology.units import deg_to_rad, rad_to_deg

from .client import ModuleClient, Reading
from .codes import Fault, SensorStatus
from .connectors import ConnectorTimes, run_connector_sequence
from .control import StopRequested, read_all
from .hapid import DEFAULT_HAPID, HapidSettings, local_input_for, slgs_of_connector
from .plan_input import ExecutablePlan
from .resume import ResumePoint, nearest_waypoint, resume_problems
from .samples import ExecutionSample, ScheduledSegment, StateSample, StepSchedule
from .stream import DEFAULT_STREAM, ModuleStream, StreamSettings, stream_motion
from .transport import Clock, RealClock

__all__ = [
    "ExecutionResult",
    "ExecutionSettings",
    "ExecutionStatus",
    "JournalEntry",
    "PlanExecutor",
]

FloatArray = npt.NDArray[np.float64]


class ExecutionStatus(enum.StrEnum):
    QUEUED = "queued"
    RUNNING = "running"
    SUCCEEDED = "succeeded"
    FAILED = "failed"
    ABORTED = "aborted"
    INTERRUPTED = "interrupted"


@dataclass(frozen=True, kw_only=True)
class ExecutionSettings:
    start_tolerance_rad: float = float(np.radians(3.0))
    """Largest difference between a measured and the plan's start angle."""
    tick_s: float = 0.02
    hapid: HapidSettings = DEFAULT_HAPID
    stream: StreamSettings = DEFAULT_STREAM
    motion: MotionModel = DEFAULT_MOTION
    connector_times: ConnectorTimes = field(default_factory=ConnectorTimes)


@dataclass(frozen=True)
class JournalEntry:
    index: int
    t_s: float
    event: str
    step: int | None
    detail: dict[str, Any]

    def to_json(self) -> dict[str, Any]:
        return {
            "index": self.index,
            "t_s": round(self.t_s, 4),
            "event": self.event,
            "step": self.step,
            **self.detail,
        }


@dataclass
class ExecutionResult:
    status: ExecutionStatus
    steps_done: int
    final_slg_rad: dict[str, FloatArray]
    error: str | None
    journal: list[JournalEntry]

    def to_json(self) -> dict[str, Any]:
        """``{"status", "steps_done", "final_slg_deg", "error", "journal"}``."""
        return {
            "status": self.status.value,
            "steps_done": self.steps_done,
            "final_slg_deg": {mid: _deg_list(v) for mid, v in self.final_slg_rad.items()},
            "error": self.error,
            "journal": [e.to_json() for e in self.journal],
        }


def _deg_list(slg_rad: FloatArray) -> list[float | None]:
    return [None if np.isnan(x) else round(float(rad_to_deg(float(x))), 3) for x in slg_rad]


class PlanExecutor:
    """Runs an :class:`ExecutablePlan` on the modules behind ``clients``.

    Args:
        plan: the checked plan.
        clients: one open client per module id of the plan's start configuration.
        clock: real time, or a virtual clock for in-process simulation.
        on_event: called with every journal entry as it is made.
        on_progress: called every control tick with ``(step, waypoint, of)``.
        on_sample: called with each step's setpoint schedule and every poll's readings
            (:mod:`hw_bridge.samples`); it should only queue them.
    """

    def __init__(
        self,
        plan: ExecutablePlan,
        clients: Mapping[str, ModuleClient],
        *,
        clock: Clock | None = None,
        settings: ExecutionSettings | None = None,
        on_event: Callable[[JournalEntry], None] | None = None,
        on_progress: Callable[[int, int, int], None] | None = None,
        on_sample: Callable[[ExecutionSample], None] | None = None,
    ) -> None:
        missing = [mid for mid in plan.module_ids if mid not in clients]
        if missing:
            raise ExecutionError(f"no link to module(s) {', '.join(missing)}")
        self.plan = plan
        self.clients = {mid: clients[mid] for mid in plan.module_ids}
        self.clock: Clock = clock if clock is not None else RealClock()
        self.settings = settings or ExecutionSettings()
        self.on_event = on_event
        self.on_progress = on_progress
        self.on_sample = on_sample
        self.status = ExecutionStatus.QUEUED
        self.journal: list[JournalEntry] = []
        self.steps_done = 0
        self._stop_reason: str | None = None
        self._estop = threading.Event()
        self._last: dict[str, Reading] = {}
        self._t0 = self.clock.now()
        self._listeners: list[Callable[[JournalEntry], None]] = []

    def add_listener(self, listener: Callable[[JournalEntry], None]) -> None:
        """Also hand every journal entry to ``listener`` (after ``on_event``)."""
        self._listeners.append(listener)

    # ------------------------------------------------------------ control
    def cancel(self) -> None:
        """Stop at the next control tick: motors off, status ``aborted``."""
        self._stop_reason = self._stop_reason or "cancelled by the caller"

    def estop(self) -> None:
        """Emergency stop now: STOP to every device (every relay off), then abort."""
        self._stop_reason = "emergency stop"
        self._estop.set()
        for client in self.clients.values():
            with contextlib.suppress(BridgeError):
                client.link.emergency_stop()

    def _should_stop(self) -> str | None:
        return self._stop_reason

    # ---------------------------------------------------------------- run
    def run(self, resume: ResumePoint | None = None) -> ExecutionResult:
        """Execute the whole plan, or the rest of it from ``resume``; never raises for
        a robot failure (see the status)."""
        self.status = ExecutionStatus.RUNNING
        self._t0 = self.clock.now()
        self._record(
            "started", None, modules=list(self.plan.module_ids), steps=len(self.plan.steps)
        )
        error: str | None = None
        first = 0 if resume is None else resume.step
        self.steps_done = first
        try:
            if resume is None:
                self._check_start()
            else:
                self._check_resume(resume)
            for i in range(first, len(self.plan.steps)):
                self._run_step(i, self.plan.steps[i], resume if i == first else None)
                self.steps_done = i + 1
            self.status = ExecutionStatus.SUCCEEDED
        except StopRequested as exc:
            self.status, error = ExecutionStatus.ABORTED, exc.reason
        except (LinkError, DeviceRebooted) as exc:
            self.status, error = ExecutionStatus.INTERRUPTED, str(exc)
        except DeviceFault as exc:
            interrupted = any(c.link.faults & Fault.DEADMAN for c in self.clients.values())
            self.status = ExecutionStatus.INTERRUPTED if interrupted else ExecutionStatus.FAILED
            error = str(exc)
        except ModurError as exc:
            self.status, error = ExecutionStatus.FAILED, _message(exc)
        if self._stop_reason is not None and self.status != ExecutionStatus.SUCCEEDED:
            # A command cut short by the stop fails in its own way; the cause is the stop.
            self.status, error = ExecutionStatus.ABORTED, self._stop_reason
        self._finish(error)
        final = {mid: r.slg_rad for mid, r in self._last.items()}
        return ExecutionResult(self.status, self.steps_done, final, error, list(self.journal))

    def _finish(self, error: str | None) -> None:
        for client in self.clients.values():
            client.link.abandon()
        if self._estop.is_set():
            confirmed, failed = [], {}
            for mid, client in self.clients.items():
                try:
                    client.estop()
                    confirmed.append(mid)
                except BridgeError as exc:
                    failed[mid] = str(exc)
            self._record("estop", None, confirmed=confirmed, failed=failed)
        elif self.status != ExecutionStatus.SUCCEEDED:
            for client in self.clients.values():
                with contextlib.suppress(BridgeError):
                    client.all_off()
        detail: dict[str, Any] = {"status": self.status.value, "steps_done": self.steps_done}
        if error is not None:
            detail["error"] = error
        fresh: set[str] = set()
        for mid, client in self.clients.items():  # each module alone: one lost link
            with contextlib.suppress(BridgeError):  # keeps its last confirmed reading
                self._last[mid] = client.read()
                fresh.add(mid)
        detail["slg_deg"] = self._measured()
        detail["connectors"] = self._connectors()
        stale = sorted(set(self.clients) - fresh)
        if stale:
            detail["not_read"] = stale
        self._record("finished", None, **detail)

    def _record(self, event: str, step: int | None, **detail: Any) -> None:
        """The one way into the journal: every entry, then its listeners."""
        entry = JournalEntry(len(self.journal), self.clock.now() - self._t0, event, step, detail)
        self.journal.append(entry)
        if self.on_event is not None:
            self.on_event(entry)
        for listener in self._listeners:
            listener(entry)

    # -------------------------------------------------------------- steps
    def _read_plausible(self) -> dict[str, Reading]:
        """Every module read; an implausible sample (a spike read twice) is read again."""
        readings = read_all(self.clients)
        for _ in range(2):
            if not any(SensorStatus.IMPLAUSIBLE in r.status for r in readings.values()):
                break
            readings = read_all(self.clients)
        return readings

    def _require_no_faults(self) -> None:
        latched = {mid: r.faults for mid, r in self._last.items() if r.faults != Fault.NONE}
        if latched:
            raise ExecutionError(
                "latched faults: "
                + "; ".join(f"{mid}: {f!r}" for mid, f in sorted(latched.items()))
                + " (clear them explicitly: `modur hw clear-faults` or POST /robot/clear-faults)"
            )

    def _check_start(self) -> None:
        self._last = self._read_plausible()
        self._require_no_faults()
        problems = []
        for mid, start in self.plan.start_slg_rad().items():
            reading = self._last[mid]
            reading.require_sensors(range(6))
            diff = reading.slg_rad - start
            for j in np.flatnonzero(np.abs(diff) > self.settings.start_tolerance_rad):
                problems.append(
                    f"{mid}: SLG_{SLG_NAMES[j]} measures {np.degrees(reading.slg_rad[j]):.2f}"
                    f" deg, the plan starts at {np.degrees(start[j]):.2f} deg"
                )
        if problems:
            raise ExecutionError(
                "the robot is not in the plan's start state: " + "; ".join(problems)
            )
        self._record("start_checked", None, slg_deg=self._measured())

    def _check_resume(self, point: ResumePoint) -> None:
        """The measured state against the plan's at ``point`` (:func:`resume_problems`)."""
        self._last = self._read_plausible()
        self._require_no_faults()
        for reading in self._last.values():
            reading.require_sensors(range(6))
        problems = resume_problems(self.plan, point, self._last, self.settings.start_tolerance_rad)
        if problems:
            raise ExecutionError(
                f"the robot is not where the journal left it (step {point.step}): "
                + "; ".join(problems)
            )
        self._record(
            "resumed",
            None,
            **point.to_json(),
            slg_deg=self._measured(),
            connectors=self._connectors(),
        )

    def _run_step(self, i: int, step: PlanStep, resume: ResumePoint | None = None) -> None:
        self._record(
            "step_started",
            i,
            kind=step.kind,
            control=step.control,
            modules=sorted(self._moving(step)),
            **({} if resume is None else {"resumed": True}),
        )
        if resume is None or not resume.motion_done:
            self._run_motion(i, step, resumed=resume is not None)
        times = self.settings.connector_times
        if step.connect is not None and (resume is None or not resume.locked):
            targets = list(zip(step.connect.modules, step.connect.connectors, strict=True))
            change = {"modules": step.connect.modules, "connectors": step.connect.connectors}
            self._record("lock_started", i, **change)
            run_connector_sequence(
                self.clients,
                targets,
                "lock",
                clock=self.clock,
                times=times,
                should_stop=self._should_stop,
            )
            self._record("locked", i, **change, deflection_deg=step.connect.deflection_deg)
            self._record("connected", i, **change, deflection_deg=step.connect.deflection_deg)
        if step.release is not None and (resume is None or not resume.released):
            targets = list(zip(step.release.modules, step.release.connectors, strict=True))
            change = {"modules": step.release.modules, "connectors": step.release.connectors}
            self._record("release_started", i, **change)
            run_connector_sequence(
                self.clients,
                targets,
                "release",
                clock=self.clock,
                times=times,
                should_stop=self._should_stop,
            )
            self._record("released", i, **change)
        self._record("step_succeeded", i)

    def _run_motion(self, i: int, step: PlanStep, *, resumed: bool) -> None:
        connectors = self._local_connectors(step) if step.control == "local" else {}
        n = len(step.waypoints)
        moving = sorted(self._moving(step))
        self._last = self._read_plausible()  # also the modules' clocks, for the schedule
        t_start = self.clock.now() + self.settings.stream.lead_s
        all_goals = {
            mid: [
                deg_to_rad(np.array(w.slg_deg[mid], dtype=float))
                for w in step.waypoints
                if mid in w.slg_deg
            ]
            for mid in moving
        }
        # a resumed motion goes on from the waypoint nearest to where the robot is
        skip = nearest_waypoint({m: self._last[m].slg_rad for m in moving}, all_goals)
        skip = skip if resumed else 0
        streams = {}
        for mid in moving:
            goals = all_goals[mid][skip:] or all_goals[mid][-1:]
            fitted = self.clients[mid].fitted[:6]
            connector = connectors.get(mid)
            slgs = range(6) if connector is None else slgs_of_connector(connector)
            streams[mid] = ModuleStream(
                self.clients[mid],
                self._last[mid].slg_rad,
                goals,
                tuple(i for i in slgs if fitted[i]),
                "D" if connector is None else local_input_for(connector),
                t_start,
                hapid=self.settings.hapid,
                motion=self.settings.motion,
                settings=self.settings.stream,
            )
            if connector is None:
                self._last[mid].require_sensors(range(6))

        if self.on_sample is not None:
            self.on_sample(self._schedule(i, streams))

        def tick(readings: dict[str, Reading]) -> None:
            waypoint = min((st.waypoint for st in streams.values()), default=0)
            self._tick(readings, step=i, waypoint=waypoint + skip, of=n)
            if self.on_sample is not None:
                self.on_sample(StateSample(self.clock.now() - self._t0, i, readings))

        stream_motion(
            self.clients,
            streams,
            clock=self.clock,
            should_stop=self._should_stop,
            on_tick=tick,
            settings=self.settings.stream,
        )
        self._record(
            "motion_done",
            i,
            slg_deg=self._measured(set(moving)),
            unfold_rms_deg=self._unfold(set(moving)),
            **({"from_waypoint": skip} if resumed else {}),
        )

    def _tick(self, readings: dict[str, Reading], step: int, waypoint: int, of: int) -> None:
        self._last = readings
        if self.on_progress is not None:
            self.on_progress(step, waypoint, of)

    def _schedule(self, i: int, streams: Mapping[str, ModuleStream]) -> StepSchedule:
        t0 = self._t0
        return StepSchedule(
            i,
            {
                mid: tuple(ScheduledSegment(a - t0, b - t0, x, w) for a, b, x, w in st.schedule())
                for mid, st in streams.items()
            },
            {mid: tuple(st.goals_rad) for mid, st in streams.items()},
            {mid: st.driven for mid, st in streams.items()},
        )

    @staticmethod
    def _moving(step: PlanStep) -> set[str]:
        return {mid for w in step.waypoints for mid in w.slg_deg}

    def _local_connectors(self, step: PlanStep) -> dict[str, str]:
        """The moving connector per module: from the step, else from the SLGs that change."""
        named = {ref.module: ref.connector for ref in step.connectors}
        out: dict[str, str] = {}
        for mid in self._moving(step):
            if mid in named:
                out[mid] = named[mid]
                continue
            first = np.array(step.waypoints[0].slg_deg.get(mid, []), dtype=float)
            last = np.array(step.waypoints[-1].slg_deg.get(mid, []), dtype=float)
            if first.shape != (6,) or last.shape != (6,):
                continue
            changed = set(np.flatnonzero(np.abs(last - first) > 1e-3).tolist())
            fits = [c for c in "ABCD" if changed <= set(slgs_of_connector(c))]
            if len(fits) == 1:
                out[mid] = fits[0]
            else:
                self._record(
                    "note",
                    None,
                    module=mid,
                    message="local control: no single moving connector, using global",
                )
        return out

    def _unfold(self, only: set[str]) -> dict[str, float | None]:
        """The RMS misfit of the six measured angles to a valid shape: delta_e's estimate."""
        out: dict[str, float | None] = {}
        for mid in sorted(only):
            slg = self._last[mid].slg_rad
            rms = float(estimate_unfold_error(slg).rms_rad) if np.isfinite(slg).all() else None
            out[mid] = None if rms is None else round(float(np.degrees(rms)), 4)
        return out

    def _connectors(self) -> dict[str, dict[str, str]]:
        """Each module's connector phases as its device last reported them (``locked``,
        ``released``, ``idle``: no sequence since the device started, ...)."""
        return {
            mid: {c: p.name.lower() for c, p in zip("ABCD", r.phases, strict=False)}
            for mid, r in sorted(self._last.items())
        }

    def _measured(self, only: set[str] | None = None) -> dict[str, list[float | None]]:
        return {
            mid: _deg_list(r.slg_rad)
            for mid, r in self._last.items()
            if only is None or mid in only
        }


def _message(exc: ModurError) -> str:
    problems = getattr(exc, "problems", [])
    return str(exc) + ("".join(f"; {p}" for p in problems) if problems else "")
