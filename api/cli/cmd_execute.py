"""``modur execute PLAN``: run a plan on the robot, or on simulated modules.

Without ``--ports`` (and without ``address`` fields in the plan's start), every
module of the plan is simulated on its own pseudo-terminal, calibrated at the plan's
start shape. ``--json`` prints ``{"status", "steps_done", "final_slg_deg", "error"}``;
the exit code is 0 only when the plan succeeded.

``--resume JOURNAL`` goes on from the last state that journal confirmed (a step, and
within it the motion, lock and release confirmed), after checking the robot measures
what the plan has there; simulated modules then start where the journal last
measured them, with the connectors the plan has locked there.
"""

from __future__ import annotations

import argparse
import json
import signal
import sys
import threading
from collections.abc import Iterator
from contextlib import ExitStack, contextmanager
from pathlib import Path
from typing import IO, TYPE_CHECKING, Any

import numpy as np

from api.cli._common import print_json
from api.cli.progress import ExecuteStatus, StatusLine
from hw_bridge.calibration import calibrate, load_calibrations
from hw_bridge.client import ModuleClient
from hw_bridge.discovery import open_link
from hw_bridge.execute import ExecutionStatus, JournalEntry, PlanExecutor
from hw_bridge.plan_input import ExecutablePlan, load_plan
from hw_bridge.resume import ResumePoint, expected_state, last_measured, load_journal, resume_point
from hw_bridge.sim.fleet import SimModuleSpec, start_sim_server
from topology.errors import InputError
from topology.units import deg_to_rad

if TYPE_CHECKING:  # the recorder (Foxglove SDK) is imported only when asked for
    from api.recording import ExecutionRecorder

__all__ = ["parse_ports", "register", "run"]


def register(sub: Any) -> None:
    p = sub.add_parser("execute", help="execute a plan on the robot or on simulated modules")
    p.add_argument("plan", type=Path, help="plan document (JSON)")
    p.add_argument("--ports", help="module=PORT,... (default: simulated modules)")
    p.add_argument("--calibration", type=Path, help="calibration file of the real modules")
    p.add_argument("--journal", type=Path, help="append every journal entry here (JSON lines)")
    p.add_argument(
        "--record",
        type=Path,
        metavar="FILE.mcap",
        help="record the execution as an MCAP file (opens in Foxglove; docs/recordings.md)",
    )
    p.add_argument(
        "--resume",
        type=Path,
        metavar="JOURNAL",
        help="go on from the last state this journal (of an earlier run) confirmed",
    )
    p.add_argument("--json", action="store_true", help="print the result as JSON")
    p.set_defaults(func=run)


def parse_ports(text: str) -> dict[str, str]:
    out: dict[str, str] = {}
    for item in text.split(","):
        module, sep, port = item.partition("=")
        if not sep or not module.strip() or not port.strip():
            raise InputError(f"--ports: {item!r} is not MODULE=PORT")
        if module.strip() in out:
            raise InputError(f"--ports: module {module.strip()!r} given twice")
        out[module.strip()] = port.strip()
    return out


@contextmanager
def _real_clients(
    plan: ExecutablePlan, ports: dict[str, str], calibration: Path | None
) -> Iterator[dict[str, ModuleClient]]:
    missing = [m for m in plan.module_ids if m not in ports]
    if missing:
        raise InputError(f"--ports: no port for module(s) {', '.join(missing)}")
    unknown = [m for m in ports if m not in plan.module_ids]
    if unknown:
        raise InputError(f"--ports: module(s) {', '.join(unknown)} are not in the plan")
    calibrations = load_calibrations(calibration) if calibration else {}
    clients: dict[str, ModuleClient] = {}
    try:
        for mid in plan.module_ids:
            clients[mid] = ModuleClient(open_link(ports[mid], expect_id=mid), calibrations.get(mid))
        yield clients
    finally:
        for client in clients.values():
            client.link.close()


@contextmanager
def _sim_clients(
    plan: ExecutablePlan, resume: tuple[ResumePoint, list[dict[str, Any]]] | None = None
) -> Iterator[dict[str, ModuleClient]]:
    start = plan.start_slg_rad()
    locked: dict[str, set[int]] = {}
    if resume is not None:  # where the journal left the robot
        point, entries = resume
        start.update({m: deg_to_rad(np.array(a)) for m, a in last_measured(entries).items()})
        for mid, c in expected_state(plan, point).locked:
            locked.setdefault(mid, set()).add("ABCD".index(c))
    server = start_sim_server(
        [SimModuleSpec(m, start[m], locked=frozenset(locked.get(m, ()))) for m in plan.module_ids]
    )
    clients: dict[str, ModuleClient] = {}
    try:
        for mid in plan.module_ids:
            port = server.modules[mid].port
            assert port is not None
            clients[mid] = ModuleClient(open_link(port, expect_id=mid))
            calibrate(clients[mid], start[mid])
        yield clients
    finally:
        for client in clients.values():
            client.link.close()
        server.stop()


def _journal_writer(stream: IO[str] | None, recorder: ExecutionRecorder | None) -> Any:
    def write(entry: JournalEntry) -> None:
        if recorder is not None:
            recorder.on_event(entry)
        if stream is not None:
            stream.write(json.dumps(entry.to_json()) + "\n")
            stream.flush()

    return write


def _recorder(plan: ExecutablePlan, path: Path | None, source: Path) -> ExecutionRecorder | None:
    if path is None:
        return None
    if path.suffix != ".mcap":
        raise InputError(f"--record: {path} must end in .mcap")
    from api.recording import ExecutionRecorder

    try:
        return ExecutionRecorder(plan, path, metadata={"plan": source.name})
    except OSError as exc:
        raise InputError(f"--record: {exc}") from exc


def _close_recording(recorder: ExecutionRecorder) -> None:
    if recorder.close() is None:
        print(f"warning: the recording was not written: {recorder.error}", file=sys.stderr)


def run(args: argparse.Namespace) -> int:
    plan = load_plan(args.plan)
    ports = parse_ports(args.ports) if args.ports else plan.addresses()
    recorder = _recorder(plan, args.record, args.plan)
    resume = None
    if args.resume is not None:
        entries = load_journal(args.resume)
        resume = (resume_point(plan, entries, source=str(args.resume)), entries)
    with ExitStack() as stack:
        if recorder is not None:
            stack.callback(_close_recording, recorder)
        journal = stack.enter_context(args.journal.open("a")) if args.journal else None
        if ports:
            clients = stack.enter_context(_real_clients(plan, ports, args.calibration))
        else:
            clients = stack.enter_context(_sim_clients(plan, resume))
        status = stack.enter_context(StatusLine("executing"))  # stderr, only on a terminal
        shown = ExecuteStatus(status, plan.steps)
        write = _journal_writer(journal, recorder)

        def on_event(entry: JournalEntry) -> None:
            write(entry)
            shown.event(entry)

        executor = PlanExecutor(
            plan,
            clients,
            on_event=on_event,
            on_progress=shown.tick,
            on_sample=None if recorder is None else recorder.on_sample,
        )
        point = None if resume is None else resume[0]
        worker_result: list[Any] = []
        done = threading.Event()

        def work() -> None:
            try:
                worker_result.append(executor.run(point))
            finally:
                done.set()

        worker = threading.Thread(target=work)
        previous = signal.signal(signal.SIGTERM, lambda *_: executor.estop())
        worker.start()
        # An Event, not Thread.join: a Ctrl-C that interrupts join() can leave a later
        # join() returning before the thread has ended (and its result is missing).
        try:
            while not done.wait(0.1):
                pass
        except KeyboardInterrupt:
            executor.estop()
            while not done.wait(0.1):
                pass
        finally:
            signal.signal(signal.SIGTERM, previous)
        result = worker_result[0]
    doc = result.to_json()
    if args.json:
        print_json({k: doc[k] for k in ("status", "steps_done", "final_slg_deg", "error")})
    else:
        print(f"{doc['status']}: {doc['steps_done']} of {len(plan.steps)} steps done")
        if doc["error"]:
            print(f"error: {doc['error']}", file=sys.stderr)
    return 0 if result.status == ExecutionStatus.SUCCEEDED else 1
