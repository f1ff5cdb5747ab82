"""Plan executions: one at a time per module, journalled step by step in the store.

Before anything moves, the plan's start state is checked against the robot: its
topology (from the execution journal) and every SLG angle the devices measure now.
Each confirmed step is journalled (and the robot's topology updated) in the same
transaction, so a restart marks an interrupted execution ``interrupted`` at its last
confirmed step and reads the robot's state back.
"""

from __future__ import annotations

import logging
import threading
import time
from pathlib import Path
from typing import Any

from api.service import core
from api.service.events import EventHub
from api.service.problems import ApiProblem, item, not_found
from api.service.resuming import (
    expected_topology,
    measured_problems,
    resume_of,
    start_state_problems,
)
from api.service.robot import ModuleReading, RobotBackend
from api.service.robot_state import plan_states, rest_index, snap_measured
from api.service.store import Store
from hw_bridge.resume import ResumePoint

__all__ = ["SLG_NAMES", "ExecutionManager", "start_state_problems"]

_log = logging.getLogger("modur.service.executions")
SLG_NAMES = ("AB", "AC", "AD", "BC", "BD", "CD")
ROBOT_CONFIGURATION = "configuration"
ROBOT_SLG = "slg_deg"
ROBOT_FAULT_CLEARINGS = "fault_clearings"
#: How many explicit fault clearings the robot's state keeps.
FAULT_CLEARINGS_KEPT = 20
#: How old a reading of the devices ``GET /robot`` may answer with (seconds).
READING_MAX_AGE_S = 0.25


class ExecutionManager:
    """Starts, journals, aborts and recovers executions on ``robot``."""

    def __init__(
        self,
        store: Store,
        hub: EventHub,
        robot: RobotBackend,
        *,
        start_tolerance_deg: float,
        example_start: dict[str, Any] | None = None,
        recordings: Path | None = None,
    ) -> None:
        self._store, self._hub, self._robot = store, hub, robot
        self._recordings = recordings  # a folder: one MCAP file per execution
        self._example_start = example_start
        self._tolerance = start_tolerance_deg
        self._lock = threading.Lock()
        self._busy: dict[str, str] = {}  # module id -> execution id
        self._abort: dict[str, threading.Event] = {}
        self._threads: dict[str, threading.Thread] = {}
        self._stopping = False
        self._read_lock = threading.Lock()  # one reading of the devices at a time
        #: Counts changes to what GET /robot shows besides the readings (the robot's
        #: topology and angles in the store, executions started and ended).
        self.version = 0
        self._latest: tuple[float, dict[str, ModuleReading]] | None = None
        self._reading_epoch = 0  # a reading begun before a fault clearing is not kept
        self._plan_states: tuple[str, Any, list[dict[str, list[float]]]] | None = None

    # ------------------------------------------------------------- recovery
    def recover(self) -> list[str]:
        """Mark executions that a restart cut short ``interrupted``; read the robot back."""
        interrupted = []
        for row in self._store.active_executions():
            last = row["last_confirmed_step"]
            detail = "the service stopped during the execution; " + (
                "no step was confirmed" if last is None else f"last confirmed step {last}"
            )
            error = {
                "type": "https://modur.dev/problems/interrupted",
                "title": "Interrupted",
                "status": 409,
                "detail": detail,
                "code": "interrupted",
                "last_confirmed_step": last,
            }
            if self._store.set_execution_status(row["id"], "interrupted", error=error):
                interrupted.append(row["id"])
        example = self._example_start
        if (
            example is not None
            and self._robot.kind == "simulated"
            and self._store.robot_value(ROBOT_CONFIGURATION) is None
        ):
            self._set_robot_value(ROBOT_CONFIGURATION, example)
        self.remember_measured()
        return interrupted

    def remember_measured(self) -> dict[str, ModuleReading]:
        """Read every module now and keep the angles as the robot's last known state."""
        with self._read_lock:
            return self._measure()

    def readings(self) -> dict[str, ModuleReading]:
        """A recent reading of every module: the latest when it is at most
        :data:`READING_MAX_AGE_S` old, else a new one (callers share one reading)."""
        with self._read_lock:
            fresh = self.fresh_readings()
            return fresh if fresh is not None else self._measure()

    def _set_robot_value(self, name: str, value: Any) -> None:
        self._store.set_robot_value(name, value)
        self.version += 1

    def latest_reading(self) -> tuple[float, dict[str, ModuleReading]] | None:
        """The latest reading of every module and when it was made (``time.monotonic``);
        ``None`` before the first and after a fault clearing. One value: the time and
        the readings always belong together."""
        return self._latest

    def fresh_readings(self) -> dict[str, ModuleReading] | None:
        """The latest reading when it is at most :data:`READING_MAX_AGE_S` old."""
        latest = self._latest
        if latest is None or time.monotonic() - latest[0] > READING_MAX_AGE_S:
            return None
        return latest[1]

    def _measure(self) -> dict[str, ModuleReading]:
        while True:  # faults cleared during a reading: it may show them, read again
            epoch = self._reading_epoch
            readings = self._robot.read()
            if epoch == self._reading_epoch:
                break
        self._latest = (time.monotonic(), readings)
        stored: dict[str, Any] = self._store.robot_value(ROBOT_SLG) or {}
        known = dict(stored)
        for module_id, reading in readings.items():
            if reading.ok and reading.slg_deg is not None:
                known[module_id] = list(reading.slg_deg)
        if known != stored:  # a write is a disk sync: only when something moved
            self._set_robot_value(ROBOT_SLG, known)
        return readings

    # ---------------------------------------------------------------- start
    def start(self, plan_id: str | None, resume: str | None = None) -> str:
        """Check and start an execution of a succeeded plan, or the rest of the plan
        of the execution ``resume``; returns its id.

        Raises:
            ApiProblem: no such plan or execution (404), plan not succeeded, another
                plan than the resumed execution's, an execution that cannot be
                resumed, unknown or busy modules, latched faults, start state not
                matching the robot (409), devices not reachable (503).
        """
        point: ResumePoint | None = None
        resumed_row = None
        if resume is not None:
            resumed_row = self._store.get_execution(resume)
            if resumed_row is None:
                raise not_found("execution", resume)
            if plan_id is not None and plan_id != resumed_row["plan_id"]:
                raise ApiProblem(
                    "plan_mismatch",
                    f"execution {resume} ran plan {resumed_row['plan_id']}, not {plan_id}",
                )
            plan_id = resumed_row["plan_id"]
        assert plan_id is not None
        plan_row = self._store.get_plan(plan_id)
        if plan_row is None:
            raise not_found("plan", plan_id)
        if plan_row["status"] != "succeeded":
            raise ApiProblem(
                "plan_not_succeeded", f"plan {plan_id} is {plan_row['status']}, not succeeded"
            )
        plan = plan_row["plan"]
        if resumed_row is not None:
            point = resume_of(resumed_row, plan)
        expected = core.slg_of(plan["start"])
        modules = sorted(expected)
        unknown = [m for m in modules if m not in self._robot.module_ids]
        if unknown:
            raise ApiProblem(
                "unknown_module",
                f"plan {plan_id} moves modules the robot does not have: {', '.join(unknown)} "
                f"(robot: {', '.join(self._robot.module_ids) or 'none'})",
            )
        with self._lock:
            busy = {m: self._busy[m] for m in modules if m in self._busy}
            if busy:
                raise ApiProblem(
                    "module_busy",
                    "; ".join(f"module {m} is in execution {e}" for m, e in busy.items()),
                )
            self._check_start(plan, expected, point)
            execution_id = self._store.create_execution(
                plan_id, modules, len(plan["steps"]), steps_done=0 if point is None else point.step
            )
            for m in modules:
                self._busy[m] = execution_id
            self.version += 1
            self._abort[execution_id] = threading.Event()
            thread = threading.Thread(
                target=self._run, args=(execution_id, plan, point), name=f"modur-{execution_id}"
            )
            self._threads[execution_id] = thread
        thread.start()
        return execution_id

    def _check_start(
        self, plan: dict[str, Any], expected: dict[str, list[float]], point: ResumePoint | None
    ) -> None:
        robot_config = self._store.robot_value(ROBOT_CONFIGURATION)
        start = plan["start"] if point is None else expected_topology(plan, point)
        where = "start" if point is None else f"state at step {point.step}"
        if robot_config is not None:
            differences = core.topology_differences(robot_config, start)
            if differences:
                raise ApiProblem(
                    "start_state_mismatch",
                    f"the plan's {where} topology is not the robot's (from its journal): "
                    + "; ".join(d.detail for d in differences[:5]),
                    errors=differences,
                )
        readings = self._robot.read()
        unreadable = {m: r.detail for m, r in readings.items() if m in expected and not r.ok}
        if unreadable:
            raise ApiProblem(
                "robot_unavailable",
                "; ".join(f"module {m}: {why}" for m, why in unreadable.items()),
            )
        latched = {
            m: ", ".join(r.faults)
            for m, r in sorted(readings.items())
            if m in expected and r.faults
        }
        if latched:
            raise ApiProblem(
                "faults_latched",
                "; ".join(f"module {m}: latched {f}" for m, f in latched.items())
                + ": clear them with POST /robot/clear-faults once their cause is removed",
                errors=[item(["modules", m], f"latched {f}") for m, f in latched.items()],
            )
        if point is None:
            problems = start_state_problems(expected, readings, self._tolerance)
        else:
            problems = measured_problems(plan, point, readings, self._tolerance)
        if problems:
            raise ApiProblem(
                "start_state_mismatch",
                f"the robot is not in the plan's {where}: "
                + "; ".join(p.detail for p in problems[:5]),
                errors=problems,
            )

    # ------------------------------------------------------------------ run
    def _run(
        self, execution_id: str, plan: dict[str, Any], point: ResumePoint | None = None
    ) -> None:
        topic = f"execution:{execution_id}"
        abort = self._abort[execution_id]
        try:
            if abort.is_set() or not self._store.set_execution_status(execution_id, "running"):
                self._store.set_execution_status(execution_id, "aborted")
                return
            self._hub.notify(topic)
            if point is None:
                self._set_robot_value(ROBOT_CONFIGURATION, plan["start"])

            def on_step(entry: dict[str, Any]) -> None:
                self._store.journal_append(execution_id, entry)
                self._follow_robot(entry)
                self._hub.notify(topic)

            outcome = self._robot.execute(
                plan,
                on_step=on_step,
                should_abort=abort.is_set,
                resume=None if point is None else point.to_json(),
                **self._record_to(execution_id),
            )
            status: str = outcome.status
            error = outcome.error
            if status == "aborted" and self._stopping:
                status, error = "interrupted", _shutdown_error(execution_id, self._store)
            elif status in ("failed", "interrupted") and abort.is_set() and not self._stopping:
                # stopped on request: the devices' reaction to the stop is not the cause
                status = "aborted"
                detail = "stopped on request" + (f" ({error['detail']})" if error else "")
                error = {
                    **(error or {}),
                    "type": "https://modur.dev/problems/execution_aborted",
                    "title": "Execution aborted",
                    "status": 409,
                    "detail": detail,
                    "code": "execution_aborted",
                }
        except Exception as exc:  # a bridge failure must still end the execution
            _log.exception("execution %s failed", execution_id)
            status, error = "failed", _failure(exc)
        finally:
            with self._lock:
                for m in [m for m, e in self._busy.items() if e == execution_id]:
                    del self._busy[m]
                self.version += 1
                self._abort.pop(execution_id, None)
                self._threads.pop(execution_id, None)
        try:
            self.remember_measured()
        except Exception:
            _log.exception("could not read the robot after %s", execution_id)
        self._store.set_execution_status(execution_id, status, error=error)
        self._hub.notify(topic)

    def _follow_robot(self, entry: dict[str, Any]) -> None:
        """Keep the robot's state with the journal: measured angles, made and released
        connections (the connectors' hooks are not sensed: the journal is the truth)."""
        measured = entry.get("slg_deg")
        if isinstance(measured, dict):
            known: dict[str, Any] = dict(self._store.robot_value(ROBOT_SLG) or {})
            for module_id, angles in measured.items():
                if all(a is not None for a in angles):
                    known[module_id] = angles
            self._set_robot_value(ROBOT_SLG, known)
        if entry.get("event") in ("connected", "released"):
            config = self._store.robot_value(ROBOT_CONFIGURATION)
            if config is not None:
                self._set_robot_value(ROBOT_CONFIGURATION, core.apply_changes(config, [entry]))

    def recording_path(self, execution_id: str) -> Path | None:
        """Where the execution's recording is (or will be) kept; None: not recorded."""
        if self._recordings is None:
            return None
        return self._recordings / f"{execution_id}.mcap"

    def _record_to(self, execution_id: str) -> dict[str, str]:
        path = self.recording_path(execution_id)
        if path is None:
            return {}
        try:
            path.parent.mkdir(parents=True, exist_ok=True)
        except OSError as exc:
            _log.warning("no recording of %s: %s", execution_id, exc)
            return {}
        return {"record_to": str(path)}

    # ---------------------------------------------------------------- abort
    def abort(self, execution_id: str) -> str:
        """Ask a running execution to stop; returns its status now.

        Raises:
            ApiProblem: no such execution (404).
        """
        row = self._store.get_execution(execution_id)
        if row is None:
            raise not_found("execution", execution_id)
        if row["status"] not in ("queued", "running"):
            return str(row["status"])
        self._store.request_abort(execution_id)
        with self._lock:
            flag = self._abort.get(execution_id)
        if flag is not None:
            flag.set()
        return str(row["status"])

    def estop(self) -> tuple[list[str], dict[str, str], list[str]]:
        """Every relay off on every module, and every execution aborted.

        Returns (modules stopped, modules that failed with why, executions aborted).
        """
        # the flags first: an execution that sees its devices stop must know why
        with self._lock:
            aborted = list(self._abort)
            for flag in self._abort.values():
                flag.set()
        result = self._robot.estop()
        for execution_id in aborted:
            self._store.request_abort(execution_id)
        stopped = sorted(m for m, why in result.items() if why is None)
        failed = {m: why for m, why in sorted(result.items()) if why is not None}
        return stopped, failed, aborted

    # --------------------------------------------------------------- faults
    def clear_faults(self, modules: list[str] | None) -> dict[str, Any]:
        """The operator's explicit CLEAR_FAULTS (only this clears a latched fault):
        to ``modules`` (every module when None), none of them in an execution.
        Journalled in the robot's state (:data:`ROBOT_FAULT_CLEARINGS`).

        Raises:
            ApiProblem: an unknown module (409 unknown_module) or one in an execution
                (409 module_busy).
        """
        known = self._robot.module_ids
        if modules is not None:
            unknown = sorted(set(modules) - set(known))
            if unknown:
                raise ApiProblem(
                    "unknown_module",
                    f"the robot has no module {', '.join(unknown)} "
                    f"(robot: {', '.join(known) or 'none'})",
                )
        names = sorted(set(modules if modules is not None else known))
        with self._lock:
            busy = {m: self._busy[m] for m in names if m in self._busy}
            if busy:
                raise ApiProblem(
                    "module_busy",
                    "; ".join(f"module {m} is in execution {e}" for m, e in busy.items())
                    + ": its faults end that execution; clear them after it",
                )
            result = self._robot.clear_faults(names)
        entry = {"t": round(time.time(), 3), "modules": result}
        log = list(self._store.robot_value(ROBOT_FAULT_CLEARINGS) or [])
        self._set_robot_value(ROBOT_FAULT_CLEARINGS, [*log, entry][-FAULT_CLEARINGS_KEPT:])
        self._reading_epoch += 1
        self._latest = None  # the next GET /robot reads the devices again
        return entry

    def fault_clearings(self) -> list[dict[str, Any]]:
        return list(self._store.robot_value(ROBOT_FAULT_CLEARINGS) or [])

    # ---------------------------------------------------------------- state
    def busy_modules(self) -> list[str]:
        with self._lock:
            return sorted(self._busy)

    def robot_configuration(self, readings: dict[str, ModuleReading]) -> dict[str, Any] | None:
        """The robot's topology from the journal, joint states as ``readings`` measure,
        snapped to the last execution plan's state they are within the start tolerance
        of (:mod:`api.service.robot_state`)."""
        config = self._store.robot_value(ROBOT_CONFIGURATION)
        if config is None:
            return None
        measured: dict[str, list[float]] = {}
        for m, r in readings.items():
            angles = [x for x in (r.slg_deg or ()) if x is not None]
            if r.ok and len(angles) == len(SLG_NAMES):
                measured[m] = angles
        states, rest = self._last_plan_states()
        snapped, _ = snap_measured(
            measured, [core.slg_of(config), *states], self._tolerance, preferred=rest
        )
        out: dict[str, Any] = core.with_slg(config, snapped)
        return out

    def _last_plan_states(self) -> tuple[list[dict[str, list[float]]], dict[str, Any] | None]:
        """Every state of the last execution's plan (kept while it stays the last), and
        the one where its journal last confirmed the robot at rest."""
        execution_id = self._store.last_execution_id()
        row = None if execution_id is None else self._store.get_execution(execution_id)
        if row is None:
            return [], None
        cached = self._plan_states
        if cached is None or cached[0] != row["plan_id"]:
            plan_row = self._store.get_plan(row["plan_id"])
            plan = None if plan_row is None else plan_row["plan"]
            cached = (row["plan_id"], plan, [] if not plan else plan_states(plan))
            self._plan_states = cached
        _, plan, states = cached
        if not plan or not states:
            return [], None
        return states, states[rest_index(plan, row["journal"])]

    def stop(self, timeout_s: float = 5.0) -> None:
        """At shutdown: abort running executions and wait for their threads."""
        with self._lock:
            self._stopping = True
            flags = list(self._abort.values())
            threads = list(self._threads.values())
        for flag in flags:
            flag.set()
        for thread in threads:
            thread.join(timeout=timeout_s)


def _failure(exc: Exception) -> dict[str, Any]:
    code = getattr(exc, "code", "internal_error")
    return {
        "type": f"https://modur.dev/problems/{code}",
        "title": type(exc).__name__,
        "status": 500 if code == "internal_error" else 409,
        "detail": str(exc) or type(exc).__name__,
        "code": code,
    }


def _shutdown_error(execution_id: str, store: Store) -> dict[str, Any]:
    row = store.get_execution(execution_id)
    last = None if row is None else row["last_confirmed_step"]
    return {
        "type": "https://modur.dev/problems/interrupted",
        "title": "Interrupted",
        "status": 409,
        "detail": "the service shut down during the execution; motors stopped; "
        + ("no step was confirmed" if last is None else f"last confirmed step {last}"),
        "code": "interrupted",
        "last_confirmed_step": last,
    }
