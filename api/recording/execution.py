"""Recording an execution as it runs, off the control loop.

:class:`ExecutionRecorder` is given to a :class:`~hw_bridge.execute.PlanExecutor` as
its observer: :meth:`~ExecutionRecorder.on_event` takes every journal entry and
:meth:`~ExecutionRecorder.on_sample` every step schedule and poll
(:mod:`hw_bridge.samples`). Both only put the object on a queue; a thread of the
recorder's own turns them into MCAP messages (:mod:`api.recording.writer`):

* every journal entry, whatever its kind, as a Log on ``/journal``; the kinds it
  knows also change what is drawn: ``step_started`` the step, an entry's
  ``slg_deg`` the measured angles, ``connected``/``locked`` and ``released`` the
  connections of the step's transition;
* every poll: each module's measured angles, its relays and hooks, and for the
  modules that move their commanded setpoint (the window of the host's schedule that
  holds the present, or the goal it holds afterwards) and every module's planned
  angles (the plan's waypoints placed at the times the schedule reaches them, linear
  between them);
* frames and scene at most every ``pose_period_s`` of execution time and after every
  journal entry, from the measured angles by the assembly kinematics.

Times: the wall clock when the ``started`` entry was made, plus the journal's ``t_s``.
"""

from __future__ import annotations

import logging
import queue
import threading
import time
from collections.abc import Mapping
from pathlib import Path
from typing import Any

import numpy as np
from foxglove.messages import LogLevel

from api.recording.scene import Geometry, lock_states
from api.recording.writer import ChannelSet, McapRecording
from hw_bridge.client import Reading
from hw_bridge.codes import ConnectorPhase, Fault
from hw_bridge.execute import JournalEntry
from hw_bridge.plan_input import ExecutablePlan
from hw_bridge.samples import ExecutionSample, StateSample, StepSchedule
from kinematics.assembly import forward_kinematics
from topology.configuration import Configuration, Topology
from topology.convert import configuration_from_document
from topology.document import document_from_data
from topology.errors import ModurError
from topology.parts import CONNECTOR_ORDER, Port
from topology.plan import ConnectionChange

__all__ = ["ExecutionRecorder", "plan_states_before"]

_log = logging.getLogger("modur.recording")
_STOP = object()
_MOVING_PHASES = {ConnectorPhase.THRUST, ConnectorPhase.ROTATE, ConnectorPhase.HOLD,
                  ConnectorPhase.RELEASING}  # fmt: skip


def plan_states_before(plan: ExecutablePlan) -> list[dict[str, np.ndarray]]:
    """Per step, every module's plan angles (rad) before it; one more entry: the end."""
    state = {mid: a.copy() for mid, a in plan.start_slg_rad().items()}
    out = [dict(state)]
    for step in plan.steps:
        for mid, deg in step.waypoints[-1].slg_deg.items():
            state[mid] = np.radians(np.asarray(deg, dtype=float))
        out.append(dict(state))
    return out


class _Schedule:
    """One moving module's schedule in a step: commanded and planned at a time."""

    def __init__(self, segments: Any, goals: Any, before: np.ndarray) -> None:
        self.t0 = np.array([s.t0_s for s in segments])
        self.t1 = np.array([s.t1_s for s in segments])
        self.targets = [s.target_rad for s in segments]
        self.goal = np.asarray(goals[-1], dtype=float)
        knots_t = [float(self.t0[0]) if segments else 0.0]
        knots = [before]
        for w, goal in enumerate(goals):
            ends = [s.t1_s for s in segments if s.waypoint == w]
            knots_t.append(max(ends) if ends else knots_t[-1])
            knots.append(np.asarray(goal, dtype=float))
        self.knots_t = np.array(knots_t)
        self.knots = np.array(knots)

    def commanded(self, t_s: float) -> np.ndarray | None:
        if self.t0.size == 0 or t_s < self.t0[0]:
            return None
        k = int(np.searchsorted(self.t0, t_s, side="right")) - 1
        if t_s < self.t1[k]:
            return np.asarray(self.targets[k], dtype=float)
        return self.goal if t_s >= self.t1[-1] else None

    def planned(self, t_s: float) -> np.ndarray:
        return np.array([np.interp(t_s, self.knots_t, self.knots[:, j]) for j in range(6)])


class ExecutionRecorder:
    """Writes one execution of ``plan`` into ``path`` (an ``.mcap`` file).

    Args:
        plan: the plan being executed.
        path: the file; written as ``path.part`` and renamed by :meth:`close`.
        pose_period_s: shortest execution time between two frames/scene messages.
        metadata: extra key/values for the file's ``modur`` metadata record.
        live: the channels of a live view (:mod:`api.recording.live`) to write to too.

    Raises:
        OSError: the file cannot be created.
    """

    def __init__(
        self,
        plan: ExecutablePlan,
        path: Path | str,
        *,
        pose_period_s: float = 0.1,
        metadata: Mapping[str, str] | None = None,
        live: ChannelSet | None = None,
    ) -> None:
        self.plan = plan
        self.pose_period_s = pose_period_s
        self._before = plan_states_before(plan)
        self._epoch_ns = time.time_ns()
        self._file = McapRecording(
            path,
            metadata={
                "kind": "execution",
                "modules": ",".join(plan.module_ids),
                "steps": str(len(plan.steps)),
                **(metadata or {}),
            },
            live=live,
        )
        self._queue: queue.SimpleQueue[Any] = queue.SimpleQueue()
        self._step = -1
        self._schedules: dict[str, _Schedule] = {}
        self._measured = {mid: a.copy() for mid, a in plan.start_slg_rad().items()}
        self._moving: dict[Port, Any] = {}
        self._changed: set[tuple[int, str]] = set()
        self._last_pose_s = -np.inf
        self._faults: dict[str, int] = {}
        self.cpu_s = 0.0
        """CPU time the recorder's thread has spent (the cost of recording)."""
        self.error: str | None = None
        self._configuration = self._start_configuration()
        self._thread = threading.Thread(target=self._work, name="modur-recorder", daemon=True)
        self._thread.start()

    # --------------------------------------------------- executor's thread
    def on_event(self, entry: JournalEntry) -> None:
        """The executor's ``on_event``: queue the entry."""
        if entry.index == 0:
            self._epoch_ns = time.time_ns() - round(entry.t_s * 1e9)
        self._queue.put(entry)

    def on_sample(self, sample: ExecutionSample) -> None:
        """The executor's ``on_sample``: queue the sample."""
        self._queue.put(sample)

    def close(self) -> Path | None:
        """Write what is queued, finish the file; its path, or None if writing failed."""
        self._queue.put(_STOP)
        self._thread.join()
        if self.error is not None:
            self._file.discard()
            return None
        return self._file.close()

    # ---------------------------------------------------- recorder's thread
    def _work(self) -> None:
        start = time.thread_time()
        while True:
            item = self._queue.get()
            if item is _STOP:
                break
            if self.error is not None:
                continue
            try:
                if isinstance(item, JournalEntry):
                    self._entry(item)
                elif isinstance(item, StepSchedule):
                    self._schedule(item)
                elif isinstance(item, StateSample):
                    self._state(item)
            except Exception as exc:  # never the execution's problem: the file is dropped
                _log.exception("recording failed")
                self.error = f"{type(exc).__name__}: {exc}"
            self.cpu_s = time.thread_time() - start

    def _ns(self, t_s: float) -> int:
        return self._epoch_ns + round(t_s * 1e9)

    def _start_configuration(self) -> Configuration | None:
        try:
            return configuration_from_document(document_from_data(dict(self.plan.document.start)))
        except ModurError as exc:
            self._file.log(self._epoch_ns, "recording", f"no frames or scene: {exc}",
                           level=LogLevel.Warning)  # fmt: skip
            return None

    def _entry(self, entry: JournalEntry) -> None:
        t_ns = self._ns(entry.t_s)
        data = entry.to_json()
        self._file.entry(t_ns, data)
        if entry.event == "step_started" and entry.step is not None:
            self._step = entry.step
            self._schedules = {}
            self._part_released()
        measured = entry.detail.get("slg_deg")
        if isinstance(measured, dict):
            for mid, angles in measured.items():
                rad = np.radians(np.array([np.nan if a is None else a for a in angles], float))
                self._measured[mid] = np.where(np.isfinite(rad), rad, self._measured.get(mid, rad))
                self._file.angles(t_ns, mid, "measured", self._step, rad)
        if entry.step is not None and entry.event in ("connected", "locked"):
            self._change(entry.step, "connect")
        elif entry.step is not None and entry.event == "released":
            self._change(entry.step, "release")
        self._pose(entry.t_s, force=True)

    def _part_released(self) -> None:
        """A released connection's faces part in the next motion."""
        config = self._configuration
        if config is None:
            return
        topo = config.topology
        for conn in [c for c in topo.connections if not c.locked]:
            topo = topo.disconnect(conn.a)
        self._configuration = config.with_topology(topo)

    def _change(self, step: int, what: str) -> None:
        if (step, what) in self._changed or self._configuration is None:
            return
        self._changed.add((step, what))
        change: ConnectionChange | None = getattr(self.plan.steps[step], what)
        if change is None:
            return
        a, b = (Port(m, c) for m, c in zip(change.modules, change.connectors, strict=True))
        topo: Topology = self._configuration.topology
        try:
            if what == "release":
                topo = topo.set_locked(a, False)
            elif topo.connection_at(a) is not None:
                topo = topo.set_locked(a, True)
            else:
                topo = topo.connect(a, b, deflection_quarters=change.deflection_deg // 90)
        except ModurError as exc:
            self._file.log(self._ns(0), "recording", f"step {step} {what}: {exc}",
                           level=LogLevel.Warning)  # fmt: skip
            return
        self._configuration = self._configuration.with_topology(topo)

    def _schedule(self, schedule: StepSchedule) -> None:
        self._step = schedule.step
        before = self._before[schedule.step]
        self._schedules = {
            mid: _Schedule(segments, schedule.goals_rad[mid], before[mid])
            for mid, segments in schedule.segments.items()
        }

    def _state(self, sample: StateSample) -> None:
        t_ns, step = self._ns(sample.t_s), sample.step
        before = self._before[step]
        for mid, reading in sample.readings.items():
            self._reading(t_ns, step, mid, reading)
            schedule = self._schedules.get(mid)
            if schedule is not None:
                commanded = schedule.commanded(sample.t_s)
                if commanded is not None:
                    self._file.angles(t_ns, mid, "commanded", step, commanded)
                self._file.angles(t_ns, mid, "planned", step, schedule.planned(sample.t_s))
            elif mid in before:
                self._file.angles(t_ns, mid, "planned", step, before[mid])
        self._pose(sample.t_s)

    def _reading(self, t_ns: int, step: int, mid: str, reading: Reading) -> None:
        self._file.angles(t_ns, mid, "measured", step, reading.slg_rad)
        finite = np.isfinite(reading.slg_rad)
        self._measured[mid] = np.where(finite, reading.slg_rad, self._measured[mid])
        phases = tuple(ConnectorPhase(p).name for p in reading.phases)
        self._file.relays(t_ns, mid, motors_on=reading.motors_on, phases=phases,
                          queued=reading.queued, faults=int(reading.faults))  # fmt: skip
        for c, p in zip(CONNECTOR_ORDER, reading.phases, strict=False):
            port = Port(mid, c)
            if p in _MOVING_PHASES:
                self._moving[port] = "moving"
            elif p == ConnectorPhase.ABORTED:
                self._moving[port] = "fault"
            else:
                self._moving.pop(port, None)
        faults = int(reading.faults)
        if faults != self._faults.get(mid, 0):
            self._faults[mid] = faults
            if faults:
                text = f"{mid}: latched faults {Fault(faults)!r}"
                self._file.log(t_ns, mid, text, level=LogLevel.Error, faults=True)

    def _pose(self, t_s: float, *, force: bool = False) -> None:
        if self._configuration is None or (
            not force and t_s - self._last_pose_s < self.pose_period_s
        ):
            return
        self._last_pose_s = t_s
        config = self._configuration
        slg = np.array([self._measured[mid] for mid in config.module_ids])
        world = forward_kinematics(config.topology, slg_rad=slg, unlinked="nan")
        locks = lock_states(config.topology, self._moving)
        self._file.pose(self._ns(t_s), Geometry.of(world), locks)
