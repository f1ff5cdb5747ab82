"""Recovery figures: faults at a random moment of the paper's plan, then ``--resume``.

For each fault of the fault suite, the paper's transition plan
(``tests/data/paper_transition_plan.json``) runs on simulated modules (the Python
device on pseudo-terminals, real time) and the fault is injected at a random moment
of the run. Then, as an operator would: the fault is removed (the cable plugged back,
the jam or the sensor fixed), the links reopened, the latched faults cleared
explicitly, the robot read and its configuration built as ``GET /robot`` builds it
(topology from the journal, joint states snapped to the plan: ``api.service.robot_state``)
and validated; then the plan is resumed from the journal's last confirmed state.

Reported per fault: runs the fault interrupted (a fault after the plan finished, or
in a phase it cannot touch, leaves it succeeded), the share of those the resume
completed, and the median time from the fault to a valid (plannable) robot state.

    .venv/bin/python bench/bench_recovery.py [--runs 3] [--only estop,reboot,...] [--seed 1]
"""

from __future__ import annotations

import argparse
import contextlib
import json
import os
import random
import statistics
import sys
import threading
import time
from collections.abc import Callable
from pathlib import Path
from typing import Any

import numpy as np

ROOT = Path(__file__).resolve().parent.parent
sys.path.insert(0, str(ROOT))

from api.service import core  # noqa: E402
from api.service.robot_state import plan_states, rest_index, snap_measured  # noqa: E402
from hw_bridge.calibration import calibrate  # noqa: E402
from hw_bridge.client import ModuleClient  # noqa: E402
from hw_bridge.codes import ResetCause  # noqa: E402
from hw_bridge.discovery import open_link  # noqa: E402
from hw_bridge.execute import ExecutionResult, ExecutionStatus, PlanExecutor  # noqa: E402
from hw_bridge.plan_input import parse_plan  # noqa: E402
from hw_bridge.resume import resume_point  # noqa: E402
from hw_bridge.sim.fleet import SimModuleSpec, locked_connectors, start_sim_server  # noqa: E402
from hw_bridge.sim.server import SimServer  # noqa: E402
from topology.errors import BridgeError  # noqa: E402

PLAN_PATH = ROOT / "tests" / "data" / "paper_transition_plan.json"
DOC: dict[str, Any] = json.loads(PLAN_PATH.read_text())
PLAN = parse_plan(DOC)
STATES = plan_states(DOC)
TOLERANCE_DEG = 3.0  # the service's start tolerance
RUN_S = 15.0  # the plan's run time on an idle machine (motion 10 s, lock 3 s, release 2 s)
MOVING = "M_C"
BC = 3

Inject = Callable[[SimServer, PlanExecutor, str], None]
Remove = Callable[[SimServer, str], None]


def _in(server: SimServer, fn: Callable[[], object]) -> None:
    server.call(fn)


FAULTS: dict[str, tuple[str, Inject, Remove]] = {
    "estop": (
        "operator's emergency stop",
        lambda s, ex, m: ex.estop(),
        lambda s, m: None,
    ),
    "reboot": (
        "a module resets (power dip, watchdog)",
        lambda s, ex, m: _in(s, lambda: s.modules[m].engine.reset(ResetCause.WATCHDOG, s.now())),
        lambda s, m: None,
    ),
    "unplug": (
        "a module's cable is pulled (port gone), plugged back after",
        lambda s, ex, m: s.vanish(m),
        lambda s, m: None,  # replugged when the links are reopened
    ),
    "stall": (
        "SLG_BC of the moving module jams, freed after",
        lambda s, ex, m: _in(s, lambda: s.modules[MOVING].engine.faults.stalled.add(BC)),
        lambda s, m: _in(s, lambda: s.modules[MOVING].engine.faults.stalled.discard(BC)),
    ),
    "stuck_sensor": (
        "SLG_BC's encoder of the moving module freezes, fixed after",
        lambda s, ex, m: _in(s, lambda: s.modules[MOVING].engine.stick_sensor(BC)),
        lambda s, m: _in(s, lambda: s.modules[MOVING].engine.faults.stuck.discard(BC)),
    ),
    "byte_loss": (
        "a link loses 20 % of its bytes, cable replaced after",
        lambda s, ex, m: _set_drop(s, m, 0.2),
        lambda s, m: _set_drop(s, m, 0.0),
    ),
}


def _set_drop(server: SimServer, module_id: str, p: float) -> None:
    with server.locked():
        faults = server.modules[module_id].engine.faults
        faults.drop_rx = faults.drop_tx = p


def _open(server: SimServer, calibrations: dict[str, Any]) -> dict[str, ModuleClient]:
    clients = {}
    for mid in PLAN.module_ids:
        module = server.modules[mid]
        if module.port is None:
            module = server.replug(mid)
        assert module.port is not None
        clients[mid] = ModuleClient(open_link(module.port, expect_id=mid), calibrations.get(mid))
    return clients


def _close(clients: dict[str, ModuleClient]) -> None:
    for client in clients.values():
        with contextlib.suppress(BridgeError, OSError):
            client.link.close()


def _plannable(clients: dict[str, ModuleClient], journal: list[dict[str, Any]]) -> list[str]:
    """The robot as GET /robot builds it: what the service's validator says of it."""
    measured = {mid: np.degrees(c.read().slg_rad).round(3).tolist() for mid, c in clients.items()}
    snapped, _ = snap_measured(
        measured, STATES, TOLERANCE_DEG, preferred=STATES[rest_index(DOC, journal)]
    )
    config = core.with_slg(core.apply_changes(DOC["start"], journal), snapped)
    return [e.detail for e in core.check_configuration(config).errors]


def one_run(fault: str, rng: random.Random) -> dict[str, Any]:
    _, inject, remove = FAULTS[fault]
    start = PLAN.start_slg_rad()
    locked = locked_connectors(DOC["start"])
    specs = [SimModuleSpec(m, start[m], locked=locked.get(m, frozenset())) for m in start]
    server = start_sim_server(specs, seed=rng.randrange(1000))
    target = rng.choice(list(PLAN.module_ids))
    at_s = rng.uniform(0.5, RUN_S - 0.5)
    out: dict[str, Any] = {"fault": fault, "module": target, "at_s": round(at_s, 2)}
    clients: dict[str, ModuleClient] = {}
    try:
        clients = _open(server, {})
        calibrations = {m: calibrate(c, start[m]) for m, c in clients.items()}
        executor = PlanExecutor(PLAN, clients)
        result: list[ExecutionResult] = []
        worker = threading.Thread(target=lambda: result.append(executor.run()))
        t0 = time.monotonic()
        worker.start()
        worker.join(timeout=at_s)
        t_fault = time.monotonic()
        if worker.is_alive():
            inject(server, executor, target)
        worker.join(timeout=120)
        first = result[0]
        out["status"] = first.status.value
        out["error"] = first.error
        out["phase"] = next(
            (e.event for e in reversed(first.journal[:-1]) if e.event != "estop"), None
        )
        if first.status == ExecutionStatus.SUCCEEDED:
            out["interrupted"] = False
            return out
        out["interrupted"] = True
        journal = [e.to_json() for e in first.journal]
        # the operator: remove the cause, reconnect, clear the latched faults
        remove(server, target)
        _close(clients)
        clients = _open(server, calibrations)
        for client in clients.values():
            client.clear_faults()
        problems = _plannable(clients, journal)
        out["plannable"] = not problems
        if problems:
            out["problems"] = problems[:3]
        out["to_plannable_s"] = round(time.monotonic() - t_fault, 2)
        second = PlanExecutor(PLAN, clients).run(resume=resume_point(PLAN, journal))
        out["resumed"] = second.status.value
        out["resume_error"] = second.error
        out["total_s"] = round(time.monotonic() - t0, 2)
        return out
    finally:
        _close(clients)
        # How starved the simulated modules' thread was (its clocks stood still for
        # gaps longer than 0.1 s), and whether a dead-man tripped at all.
        out["device_gap_s"] = round(server.max_gap_s, 3)
        out["device_starved_s"] = round(server.starved_s, 3)
        out["deadman_trips"] = sum(len(m.engine.deadman_trips) for m in server.modules.values())
        out["load"] = round(os.getloadavg()[0], 1)
        server.stop()


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--runs", type=int, default=3)
    ap.add_argument("--only", help="comma-separated faults: " + ",".join(FAULTS))
    ap.add_argument("--seed", type=int, default=1)
    ap.add_argument("--json", type=Path, help="also write every run here")
    args = ap.parse_args()
    names = args.only.split(",") if args.only else list(FAULTS)
    rng = random.Random(args.seed)
    runs = []
    print(f"load average before: {os.getloadavg()}", flush=True)
    for name in names:
        for _ in range(args.runs):
            run = one_run(name, rng)
            runs.append(run)
            print(json.dumps(run), flush=True)
    print(f"load average after: {os.getloadavg()}")
    columns = ["fault", "runs", "interrupted", "resumed to the end", "plannable"]
    print("| " + " | ".join([*columns, "fault to plannable (median)"]) + " |")
    print("|---|---|---|---|---|---|")
    for name in names:
        mine = [r for r in runs if r["fault"] == name]
        cut = [r for r in mine if r["interrupted"]]
        done = sum(1 for r in cut if r["resumed"] == "succeeded")
        ok = sum(1 for r in cut if r["plannable"])
        times = [r["to_plannable_s"] for r in cut if r["plannable"]]
        median = f"{statistics.median(times):.1f} s" if times else "-"
        print(
            f"| {name}: {FAULTS[name][0]} | {len(mine)} | {len(cut)} | {done} of {len(cut)} "
            f"| {ok} of {len(cut)} | {median} |"
        )
    if args.json is not None:
        args.json.write_text(json.dumps(runs, indent=1) + "\n")
    return 0


if __name__ == "__main__":
    sys.exit(main())
