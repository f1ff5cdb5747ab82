"""The robot over the hardware bridge: real devices, simulated ones, or both.

:class:`BridgeRobot` holds one open :class:`~hw_bridge.client.ModuleClient` per
module for the bridge's lifetime, keeps every link's dead-man fed from a background
thread, runs plans with :class:`~hw_bridge.execute.PlanExecutor` and stops every relay
on an emergency stop. It runs in the bridge's own process
(:mod:`api.service.bridge_process`), built there by :func:`build_bridge` from the
:class:`BridgeSpec` that :func:`bridge_spec` derives from the service settings:
simulated modules (``hw_bridge.sim``, each on its own pseudo-terminal) start in the
robot's last known state from the store, or in the paper's example when there is none.
"""

from __future__ import annotations

import contextlib
import logging
import threading
import time
from collections.abc import Callable, Mapping
from dataclasses import dataclass
from pathlib import Path
from typing import TYPE_CHECKING, Any

import numpy as np

from api.service.core import example_start
from api.service.robot import (
    ExecutionOutcome,
    ModuleReading,
    OutcomeStatus,
    RobotBackend,
    RobotKind,
)
from api.service.settings import ServiceSettings
from api.service.store import Store
from hw_bridge.calibration import calibrate, load_calibrations
from hw_bridge.client import ModuleClient, Reading
from hw_bridge.codes import SensorStatus, fault_names
from hw_bridge.discovery import open_link
from hw_bridge.execute import ExecutionSettings, JournalEntry, PlanExecutor
from hw_bridge.plan_input import ExecutablePlan, parse_plan
from hw_bridge.resume import ResumePoint
from hw_bridge.sim.fleet import SimModuleSpec, locked_connectors, start_sim_server
from hw_bridge.sim.server import SimServer
from topology.errors import BridgeError, ModurError
from topology.units import deg_to_rad, rad_to_deg

if TYPE_CHECKING:  # the Foxglove SDK is loaded only where a recording is made
    from api.recording import ExecutionRecorder
    from api.recording.live import LiveView

__all__ = [
    "DEFAULT_SLG_DEG",
    "BridgeRobot",
    "BridgeSpec",
    "bridge_spec",
    "build_bridge",
    "robot_from_settings",
]

_log = logging.getLogger("modur.service.robot")
KEEPALIVE_PERIOD_S = 0.05
DEFAULT_SLG_DEG = (109.4712206,) * 6  # the regular tetrahedron


def _reading(reading: Reading) -> ModuleReading:
    angles = tuple(
        None if np.isnan(x) else round(float(rad_to_deg(float(x))), 3) for x in reading.slg_rad
    )
    bad = [f"SLG {i} sensor {s.name}" for i, s in enumerate(reading.status) if s != SensorStatus.OK]
    faults = f"latched faults {reading.faults!r}" if reading.faults else None
    detail = "; ".join([*bad, *([faults] if faults else [])]) or None
    return ModuleReading(
        slg_deg=angles, ok=not bad, detail=detail, faults=fault_names(reading.faults)
    )


class BridgeRobot:
    """Modules behind open clients; ``server`` hosts the simulated ones (if any)."""

    def __init__(
        self,
        clients: Mapping[str, ModuleClient],
        *,
        kind: RobotKind,
        server: SimServer | None = None,
        settings: ExecutionSettings | None = None,
        live: LiveView | None = None,
    ) -> None:
        self._clients = dict(clients)
        self._live = live
        self._kind: RobotKind = kind
        self._server = server
        self._settings = settings or ExecutionSettings()
        self._lock = threading.Lock()
        # One command at a time per link: reads, the start of an execution and the
        # confirmation of a stop take turns (the executor then owns its links).
        self._io = threading.Lock()
        self._running: dict[str, PlanExecutor] = {}  # module id -> its executor
        self._last: dict[str, ModuleReading] = {}
        self._down: dict[str, str] = {}
        self._stop = threading.Event()
        self._keepalive = threading.Thread(target=self._feed, name="modur-keepalive", daemon=True)
        self._keepalive.start()

    @property
    def kind(self) -> RobotKind:
        return self._kind

    @property
    def module_ids(self) -> tuple[str, ...]:
        return tuple(sorted(self._clients))

    # ----------------------------------------------------------- keepalive
    def _feed(self) -> None:
        while not self._stop.wait(KEEPALIVE_PERIOD_S):
            for module_id, client in list(self._clients.items()):
                try:
                    client.link.keepalive()
                except BridgeError as exc:
                    with self._lock:
                        if module_id not in self._down:
                            _log.warning("module %s: %s", module_id, exc)
                        self._down[module_id] = str(exc)
                else:
                    with self._lock:
                        self._down.pop(module_id, None)

    # ------------------------------------------------------------- reading
    def read(self) -> dict[str, ModuleReading]:
        """Idle modules are read now; a module in an execution gives its last reading."""
        with self._io:
            return self._read()

    def _read(self) -> dict[str, ModuleReading]:
        with self._lock:
            busy = set(self._running)
            last = dict(self._last)
        out: dict[str, ModuleReading] = {}
        started: list[str] = []
        for module_id, client in sorted(self._clients.items()):
            if module_id in busy:
                previous = last.get(module_id)
                out[module_id] = ModuleReading(
                    slg_deg=None if previous is None else previous.slg_deg,
                    ok=previous is not None and previous.ok,
                    detail="in an execution: the last reading it confirmed",
                )
                continue
            try:
                client.begin_read()
                started.append(module_id)
            except BridgeError as exc:
                out[module_id] = ModuleReading(slg_deg=None, ok=False, detail=str(exc))
        for module_id in started:
            try:
                out[module_id] = _reading(self._clients[module_id].finish_read())
            except BridgeError as exc:
                out[module_id] = ModuleReading(slg_deg=None, ok=False, detail=str(exc))
        with self._lock:
            self._last.update({m: r for m, r in out.items() if m not in busy and r.ok})
        return out

    # ----------------------------------------------------------- executing
    def execute(
        self,
        plan: dict[str, Any],
        *,
        on_step: Callable[[dict[str, Any]], None],
        should_abort: Callable[[], bool],
        record_to: str | None = None,
        resume: dict[str, Any] | None = None,
    ) -> ExecutionOutcome:
        """Run ``plan`` (the rest of it from ``resume``) with the bridge's executor; every
        journal entry goes to ``on_step``; with ``record_to`` a recorder writes the MCAP
        file there. Latched faults are not cleared here: only :meth:`clear_faults` does
        (the executor refuses to start while one is latched)."""
        executable = parse_plan(plan, source="plan")
        point = None
        if resume is not None:
            point = ResumePoint(
                int(resume["from_step"]),
                motion_done=bool(resume.get("motion_done")),
                locked=bool(resume.get("locked")),
                released=bool(resume.get("released")),
                source=resume.get("from"),
            )
        clients = {m: self._clients[m] for m in executable.module_ids}
        recorder = _recorder(executable, record_to, self._live)

        def on_event(entry: JournalEntry) -> None:
            if recorder is not None:
                recorder.on_event(entry)
            data = entry.to_json()
            self._remember(data)
            on_step(data)

        executor = PlanExecutor(
            executable,
            clients,
            settings=self._settings,
            on_event=on_event,
            on_sample=None if recorder is None else recorder.on_sample,
        )
        with self._io, self._lock:  # no read is in flight on these links from here on
            for module_id in clients:
                self._running[module_id] = executor

        done = threading.Event()
        watcher = threading.Thread(
            target=self._watch, args=(executor, should_abort, done), daemon=True
        )
        watcher.start()
        try:
            result = executor.run(point)
        finally:
            done.set()
            watcher.join()
            with self._lock:
                for module_id in clients:
                    self._running.pop(module_id, None)
            if recorder is not None and recorder.close() is None:
                _log.warning("the recording %s was not written: %s", record_to, recorder.error)
        status: OutcomeStatus = "failed"  # queued or running: not expected after run()
        if result.status.value in ("succeeded", "failed", "aborted", "interrupted"):
            status = result.status.value  # type: ignore[assignment]
        error = None
        if result.error is not None:
            code = {"aborted": "execution_aborted", "interrupted": "execution_interrupted"}
            error = {
                "type": "https://modur.dev/problems/" + code.get(status, "execution_error"),
                "title": f"Execution {status}",
                "status": 409,
                "detail": result.error,
                "code": code.get(status, "execution_error"),
                "steps_done": result.steps_done,
            }
        return ExecutionOutcome(status=status, error=error)

    @staticmethod
    def _watch(
        executor: PlanExecutor, should_abort: Callable[[], bool], done: threading.Event
    ) -> None:
        while not done.wait(0.02):
            if should_abort():
                executor.cancel()
                return

    def _remember(self, entry: dict[str, Any]) -> None:
        measured = entry.get("slg_deg")
        if not isinstance(measured, dict):
            return
        with self._lock:
            for module_id, angles in measured.items():
                ok = all(a is not None for a in angles)
                self._last[module_id] = ModuleReading(slg_deg=tuple(angles), ok=ok)

    # -------------------------------------------------------------- faults
    def clear_faults(self, modules: list[str] | None = None) -> dict[str, dict[str, Any]]:
        """CLEAR_FAULTS to every idle module named (all when None); a module in an
        execution is left alone (its faults end that execution)."""
        names = sorted(self._clients) if modules is None else modules
        with self._lock:
            busy = set(self._running)
        out: dict[str, dict[str, Any]] = {}
        with self._io:
            for module_id in names:
                client = self._clients[module_id]
                if module_id in busy:
                    out[module_id] = {"cleared": [], "remaining": [], "error": "in an execution"}
                    continue
                try:
                    before = client.read().faults
                    remaining = client.clear_faults()
                except BridgeError as exc:
                    out[module_id] = {"cleared": [], "remaining": [], "error": str(exc)}
                    continue
                out[module_id] = {
                    "cleared": list(fault_names(before & ~remaining)),
                    "remaining": list(fault_names(remaining)),
                    "error": None,
                }
        return out

    # ------------------------------------------------------------ stopping
    def estop(self) -> dict[str, str | None]:
        """STOP to every device now (running executions first), then confirm each."""
        with self._lock:
            executors = {id(e): e for e in self._running.values()}
            busy = set(self._running)
        for executor in executors.values():
            executor.estop()
        out: dict[str, str | None] = {}
        for module_id, client in sorted(self._clients.items()):
            try:
                client.link.emergency_stop()  # now, without waiting for any lock
                out[module_id] = None
            except (BridgeError, OSError) as exc:
                out[module_id] = str(exc)
        with self._io:
            # An execution that registered meanwhile owns its links from here on: it
            # is stopped too, and its modules are not asked while it may hold them.
            with self._lock:
                late = {id(e): e for e in self._running.values() if id(e) not in executors}
                busy |= set(self._running)
            for executor in late.values():
                executor.estop()
            for module_id, client in sorted(self._clients.items()):
                if module_id in busy or out[module_id] is not None:
                    continue
                out[module_id] = _confirm_stop(module_id, client)
        return out

    def close(self) -> None:
        self._stop.set()
        self._keepalive.join(timeout=1.0)
        for client in self._clients.values():
            with contextlib.suppress(BridgeError, OSError):
                client.all_off()
            with contextlib.suppress(BridgeError, OSError):
                client.link.close()
        if self._server is not None:
            self._server.stop()
        if self._live is not None:
            self._live.close()


def _confirm_stop(module_id: str, client: ModuleClient, attempts: int = 3) -> str | None:
    """STOP to an idle module until one is acknowledged: None, or why none was.

    STOP runs on every receipt and changes nothing the second time, so a confirmation
    lost to a busy host (a reply that came too late, a keep-alive's command crossing
    the emergency STOP) is asked for again rather than reported as a failed stop.
    """
    error = "not tried"
    for attempt in range(attempts):
        if attempt:
            time.sleep(0.1)  # a command another thread has in flight is answered meanwhile
        try:
            client.estop()  # confirmed by its ACK
            return None
        except BridgeError as exc:
            error = str(exc)
            _log.warning("module %s: STOP %d not confirmed: %s", module_id, attempt + 1, exc)
    return error


def _recorder(
    plan: ExecutablePlan, path: str | None, live: LiveView | None
) -> ExecutionRecorder | None:
    """A recorder into ``path`` (and the live view), or None (none asked for, or the
    file cannot be made: the execution runs all the same)."""
    if path is None:
        return None
    from api.recording import ExecutionRecorder

    try:
        return ExecutionRecorder(plan, path, live=None if live is None else live.channels)
    except OSError as exc:
        _log.warning("no recording: %s", exc)
        return None


# ------------------------------------------------------------------ building
def _sim_specs(
    module_ids: tuple[str, ...], known: Mapping[str, Any], locked: Mapping[str, frozenset[int]]
) -> list[SimModuleSpec]:
    specs = []
    for module_id in module_ids:
        angles = known.get(module_id) or DEFAULT_SLG_DEG
        start = deg_to_rad(np.array(angles, dtype=float))
        specs.append(SimModuleSpec(module_id, start, locked=locked.get(module_id, frozenset())))
    return specs


@dataclass(frozen=True)
class BridgeSpec:
    """What the bridge opens, as plain data (it crosses into the bridge's process)."""

    hardware: dict[str, str]
    sim_ids: tuple[str, ...]
    known_slg_deg: dict[str, Any]
    configuration: dict[str, Any] | None
    start_tolerance_deg: float
    calibration: Path | None = None
    foxglove: tuple[str, int] | None = None
    """(host, port) of the live view (:mod:`api.recording.live`), or None."""


def bridge_spec(settings: ServiceSettings, store: Store) -> BridgeSpec:
    """The robot the settings name: hardware ports, simulated ids, or the paper's example.

    Simulated modules start where the store last saw them (their angles, their locked
    connectors), else in the paper's example start state.
    """
    configuration = store.robot_value("configuration")
    known: dict[str, Any] = dict(store.robot_value("slg_deg") or {})
    sim_ids = settings.sim_modules
    if not sim_ids and not settings.hardware:
        example = example_start()
        if example is not None:
            configuration = configuration or example
            sim_ids = tuple(m["id"] for m in example["modules"])
            for module in example["modules"]:
                known.setdefault(module["id"], module["slg_deg"])
    if configuration is not None:
        for module in configuration.get("modules", []):
            known.setdefault(module["id"], module["slg_deg"])
    return BridgeSpec(
        dict(settings.hardware),
        tuple(sim_ids),
        known,
        configuration,
        float(settings.start_tolerance_deg),
        settings.calibration,
        _foxglove_address(settings),
    )


def _foxglove_address(settings: ServiceSettings) -> tuple[str, int] | None:
    """Loopback unless a token is set (the protocol has no authentication)."""
    if settings.foxglove_port is None:
        return None
    return (settings.host if settings.token else "127.0.0.1", settings.foxglove_port)


def build_bridge(spec: BridgeSpec) -> BridgeRobot:
    """Open every link of ``spec`` in this process; hardware modules take their
    calibration from the spec's file, simulated ones are calibrated where they start.

    Raises:
        BridgeError: a hardware port cannot be opened or reports another module.
        ConfigurationFormatError: the calibration file cannot be read.
    """
    clients: dict[str, ModuleClient] = {}
    server: SimServer | None = None
    calibrations = load_calibrations(spec.calibration) if spec.calibration else {}
    try:
        for module_id, port in sorted(spec.hardware.items()):
            link = open_link(port, expect_id=module_id)
            clients[module_id] = ModuleClient(link, calibrations.get(module_id))
        if spec.sim_ids:
            specs = _sim_specs(
                spec.sim_ids, spec.known_slg_deg, locked_connectors(spec.configuration)
            )
            server = start_sim_server(specs)
            for sim in specs:
                sim_port = server.modules[sim.module_id].port
                assert sim_port is not None
                client = ModuleClient(open_link(sim_port, expect_id=sim.module_id))
                assert sim.start_slg_rad is not None
                calibrate(client, sim.start_slg_rad)
                clients[sim.module_id] = client
    except (ModurError, OSError):
        for client in clients.values():
            client.link.close()
        if server is not None:
            server.stop()
        raise
    kind: RobotKind = (
        "mixed" if spec.sim_ids and spec.hardware else "simulated" if spec.sim_ids else "hardware"
    )
    tolerance = ExecutionSettings(start_tolerance_rad=deg_to_rad(spec.start_tolerance_deg))
    live = None
    if spec.foxglove is not None:
        from api.recording.live import LiveView

        try:
            live = LiveView(*spec.foxglove)
        except OSError:
            for client in clients.values():
                client.link.close()
            if server is not None:
                server.stop()
            raise
    return BridgeRobot(clients, kind=kind, server=server, settings=tolerance, live=live)


def robot_from_settings(settings: ServiceSettings, store: Store) -> RobotBackend:
    """The bridge for the settings, running in a process of its own
    (:mod:`api.service.bridge_process`): no load on the service can delay it.

    Raises:
        BridgeError: a hardware port cannot be opened or reports another module.
    """
    from api.service.bridge_process import BridgeProcess

    return BridgeProcess(bridge_spec(settings, store))
