"""``modur hw``: simulated modules on pseudo-terminals, and finding real ones.

``modur hw sim --modules m1,m2 [--json]`` prints ``{"ports": {"m1": "/dev/pts/N"}}``
as its first line and serves until interrupted (Ctrl-C or SIGTERM); ``--start
CONFIG.json`` starts every module of a configuration in its joint states with the
hooks of its locked connections locked. ``modur hw clear-faults`` is the operator's
explicit clearing of latched faults.
"""

from __future__ import annotations

import argparse
import json
import signal
import sys
import threading
import time
from pathlib import Path
from typing import Any

import numpy as np

from api.cli._common import print_json
from api.cli.configfile import read_document
from hw_bridge.client import ModuleClient
from hw_bridge.codes import SensorStatus, fault_names
from hw_bridge.discovery import candidate_ports, discover, open_link
from hw_bridge.sim.fleet import SimModuleSpec, locked_connectors, start_sim_server
from kinematics.constants import SLG_NAMES, TABLE_I
from topology.errors import BridgeError, InputError
from topology.units import deg_to_rad, rad_to_deg

__all__ = [
    "parse_faults",
    "parse_module_ids",
    "register",
    "run_clear_faults",
    "run_discover",
    "run_sim",
]

_FAULT_HELP = (
    "fault knob MODULE:KNOB[=VALUE], repeatable: drop=P, corrupt=P (both directions), "
    "delay=S, stuck=SLG, stall=SLG, sensor_fail=SLG, remove_motor=SLG (SLG as AB..CD), "
    "spike=P (sensor reads off by 30 deg with probability P)"
)


def register(sub: Any) -> None:
    hw = sub.add_parser("hw", help="simulated and real module hardware")
    hw_sub = hw.add_subparsers(dest="hw_command", metavar="ACTION", required=True)
    sim = hw_sub.add_parser("sim", help="serve simulated modules on pseudo-terminals")
    sim.add_argument("--modules", help="comma-separated module ids (default: --start's)")
    sim.add_argument("--json", action="store_true", help="print only the JSON ports line")
    sim.add_argument("--tcp", action="store_true", help="also serve each module on TCP")
    sim.add_argument("--seed", type=int, default=0, help="noise and fault seed")
    sim.add_argument("--start-deg", metavar="A,B,..", help="six start SLG angles (deg)")
    sim.add_argument(
        "--start",
        type=Path,
        metavar="CONFIG.json",
        help="start each module in this configuration's joint states and connector locks",
    )
    sim.add_argument(
        "--no-auto-reset",
        action="store_true",
        help="opening a port does not reset the module (latched faults survive reconnecting)",
    )
    sim.add_argument("--fault", action="append", default=[], metavar="M:KNOB", help=_FAULT_HELP)
    sim.add_argument(
        "--firmware",
        action="store_true",
        help="run each module on the real firmware image in simavr (builds it if needed)",
    )
    sim.set_defaults(func=run_sim)
    disc = hw_sub.add_parser("discover", help="map module ids to serial ports")
    disc.add_argument("--ports", help="comma-separated ports (default: every likely port)")
    disc.add_argument("--json", action="store_true")
    disc.set_defaults(func=run_discover)
    clear = hw_sub.add_parser(
        "clear-faults", help="clear the latched faults of modules (an operator's decision)"
    )
    clear.add_argument(
        "--ports", help="comma-separated PORT or MODULE=PORT (default: every likely port)"
    )
    clear.add_argument("--journal", type=Path, help="append what was cleared here (JSON lines)")
    clear.add_argument("--json", action="store_true")
    clear.set_defaults(func=run_clear_faults)


def parse_module_ids(text: str, *, flag: str = "--modules") -> list[str]:
    ids = [part.strip() for part in text.split(",")]
    if not ids or any(not i for i in ids):
        raise InputError(f"{flag} {text!r}: expected comma-separated module ids")
    if len(set(ids)) != len(ids):
        raise InputError(f"{flag} {text!r}: a module id appears twice")
    return ids


def _slg_index(value: str, where: str) -> int:
    if value.upper() not in SLG_NAMES:
        raise InputError(f"{where}: {value!r} is not an SLG (AB, AC, AD, BC, BD, CD)")
    return SLG_NAMES.index(value.upper())


def parse_faults(items: list[str], ids: list[str]) -> dict[str, dict[str, str]]:
    """``["m1:drop=0.2", ...]`` -> ``{"m1": {"drop": "0.2"}}``, checked."""
    known = {"drop", "corrupt", "delay", "stuck", "stall", "sensor_fail", "remove_motor", "spike"}
    out: dict[str, dict[str, str]] = {}
    for item in items:
        module, _, knob = item.partition(":")
        name, _, value = knob.partition("=")
        if module not in ids:
            raise InputError(f"--fault {item!r}: unknown module {module!r}")
        if name not in known:
            raise InputError(
                f"--fault {item!r}: unknown knob {name!r} ({', '.join(sorted(known))})"
            )
        out.setdefault(module, {})[name] = value
    return out


def _apply_faults(engine: Any, knobs: dict[str, str], where: str) -> None:
    try:
        if "drop" in knobs:
            engine.faults.drop_rx = engine.faults.drop_tx = float(knobs["drop"])
        if "corrupt" in knobs:
            engine.faults.corrupt_rx = engine.faults.corrupt_tx = float(knobs["corrupt"])
        if "delay" in knobs:
            engine.faults.delay_s = float(knobs["delay"])
        if "spike" in knobs:
            engine.faults.spike = _probability(knobs["spike"])
    except ValueError as exc:
        raise InputError(f"--fault {where}: {exc}") from exc
    if "stuck" in knobs:
        engine.stick_sensor(_slg_index(knobs["stuck"], where))
    if "stall" in knobs:
        engine.faults.stalled.add(_slg_index(knobs["stall"], where))
    if "sensor_fail" in knobs:
        engine.faults.sensor_fail[_slg_index(knobs["sensor_fail"], where)] = (
            SensorStatus.SENSOR_NACK
        )


def _probability(text: str) -> float:
    try:
        value = float(text)
    except ValueError:
        value = -1.0
    if not 0.0 <= value <= 1.0:
        raise InputError(f"spike={text} is not a probability 0..1")
    return value


def _start(text: str | None) -> np.ndarray | None:
    if text is None:
        return None
    try:
        values = [float(x) for x in text.split(",")]
    except ValueError as exc:
        raise InputError(f"--start-deg {text!r}: {exc}") from exc
    lo, hi = rad_to_deg(TABLE_I.delta_min_rad), rad_to_deg(TABLE_I.delta_max_rad)
    if len(values) != 6 or not all(lo <= v <= hi for v in values):
        raise InputError(f"--start-deg {text!r}: expected six angles in {lo:g}..{hi:g} deg")
    return deg_to_rad(np.array(values))


def _start_states(
    args: argparse.Namespace,
) -> tuple[list[str], dict[str, list[float]], dict[str, frozenset[int]]]:
    """Module ids, start angles (deg) and locked connectors from ``--modules``,
    ``--start-deg`` and ``--start``."""
    if args.start is not None and args.start_deg is not None:
        raise InputError("--start and --start-deg: give one of them")
    if args.start is None:
        if args.modules is None:
            raise InputError("--modules: required without --start")
        ids = parse_module_ids(args.modules)
        start = _start(args.start_deg)
        angles = {} if start is None else {m: rad_to_deg(start).tolist() for m in ids}
        return ids, angles, {}
    doc = read_document(args.start).model_dump(mode="json")
    have = {m["id"]: [float(a) for a in m["slg_deg"]] for m in doc["modules"]}
    ids = parse_module_ids(args.modules) if args.modules else list(have)
    missing = [m for m in ids if m not in have]
    if missing:
        raise InputError(f"--start {args.start}: no module {', '.join(missing)} in it")
    return ids, {m: have[m] for m in ids}, locked_connectors(doc)


def run_sim(args: argparse.Namespace) -> int:
    ids, start_deg, locked = _start_states(args)
    faults = parse_faults(args.fault, ids)
    if args.firmware:
        return _run_sim_firmware(args, ids, faults, start_deg, locked)
    specs = []
    for mid in ids:
        removed = faults.get(mid, {}).get("remove_motor")
        gone = frozenset({_slg_index(removed, mid)}) if removed else frozenset()
        start = deg_to_rad(np.array(start_deg[mid])) if mid in start_deg else None
        specs.append(SimModuleSpec(mid, start, removed=gone, locked=locked.get(mid, frozenset())))
    server = start_sim_server(specs, seed=args.seed, tcp=args.tcp)
    stop = threading.Event()
    try:
        with server.locked():
            for mid, knobs in faults.items():
                _apply_faults(server.modules[mid].engine, knobs, mid)
            for module in server.modules.values():
                module.auto_reset = not args.no_auto_reset
        first: dict[str, Any] = {"ports": {m: server.modules[m].port for m in ids}}
        if args.tcp:
            first["tcp"] = {m: server.modules[m].tcp_url for m in ids}
        sys.stdout.write(json.dumps(first) + "\n")
        sys.stdout.flush()
        signal.signal(signal.SIGTERM, lambda *_: stop.set())
        if not args.json:
            print(f"serving {len(ids)} simulated module(s); Ctrl-C stops", file=sys.stderr)
        while not stop.wait(0.2):
            pass
    except KeyboardInterrupt:
        pass
    finally:
        server.stop()
    return 0


# ------------------------------------------------------------ --firmware
# The same first line and the same knobs, served by the real image in simavr
# (hw_bridge.firmware_sim); byte-level knobs and TCP belong to the Python device.
_FIRMWARE_KNOBS = {"stuck": "stuck {i}", "stall": "stall {i}", "sensor_fail": "sensor_fail {i}:2"}


def _run_sim_firmware(
    args: argparse.Namespace,
    ids: list[str],
    faults: dict[str, Any],
    start_deg: dict[str, list[float]],
    locked: dict[str, frozenset[int]],
) -> int:
    from hw_bridge.firmware_sim import build_firmware, start_firmware_device

    if args.tcp:
        raise InputError("--tcp: not available with --firmware (the image speaks on a pty)")
    for mid, knobs in faults.items():
        other = sorted(set(knobs) - set(_FIRMWARE_KNOBS) - {"spike"})
        other = [k for k in other if k != "remove_motor"]
        if other:
            raise InputError(f"--fault {mid}: {', '.join(other)} not available with --firmware")
    devices = []
    stop = threading.Event()
    try:
        for mid in ids:
            knobs = faults.get(mid, {})
            gone = [_slg_index(knobs["remove_motor"], mid)] if "remove_motor" in knobs else []
            device = start_firmware_device(
                mid,
                start_slg_deg=start_deg.get(mid),
                locked=sorted(locked.get(mid, ())),
                seed=args.seed,
                reset_on_open=not args.no_auto_reset,
                build=build_firmware(unfitted=gone),
            )
            devices.append(device)
            for name, template in _FIRMWARE_KNOBS.items():
                if name in knobs:
                    device.knob(template.format(i=_slg_index(knobs[name], mid)))
            if "spike" in knobs:
                try:
                    device.knob(f"spike {_probability(knobs['spike'])}")
                except InputError as exc:
                    raise InputError(f"--fault {mid}: {exc}") from exc
        sys.stdout.write(json.dumps({"ports": {d.module_id: d.port for d in devices}}) + "\n")
        sys.stdout.flush()
        signal.signal(signal.SIGTERM, lambda *_: stop.set())
        if not args.json:
            print(
                f"serving {len(ids)} module(s) on the firmware image; Ctrl-C stops", file=sys.stderr
            )
        while not stop.wait(0.2):
            if not all(d.running for d in devices):
                print("a firmware simulator ended", file=sys.stderr)
                return 1
    except KeyboardInterrupt:
        pass
    finally:
        for device in devices:
            device.close()
    return 0


def run_discover(args: argparse.Namespace) -> int:
    ports = parse_module_ids(args.ports, flag="--ports") if args.ports else None
    found = discover(ports)
    if args.json:
        print_json({"modules": found})
    else:
        for mid, port in sorted(found.items()):
            print(f"{mid}\t{port}")
        if not found:
            print("no modules found", file=sys.stderr)
    return 0


def run_clear_faults(args: argparse.Namespace) -> int:
    """CLEAR_FAULTS to every module named; exit 0 when none has a fault left."""
    items = parse_module_ids(args.ports, flag="--ports") if args.ports else candidate_ports()
    results: dict[str, dict[str, Any]] = {}
    for item in items:
        expect, sep, port = item.partition("=")
        port, expect_id = (port, expect) if sep else (item, None)
        try:
            link = open_link(port, expect_id=expect_id, keepalive=False)
        except BridgeError as exc:
            raise BridgeError(f"--ports {item}: {exc}") from exc
        try:
            client = ModuleClient(link)
            before = client.read().faults
            remaining = client.clear_faults()
            results[client.module_id] = {
                "port": port,
                "cleared": list(fault_names(before & ~remaining)),
                "remaining": list(fault_names(remaining)),
            }
        finally:
            link.close()
    if args.journal is not None:
        entry = {"event": "faults_cleared", "t": round(time.time(), 3), "modules": results}
        with args.journal.open("a", encoding="utf-8") as stream:
            stream.write(json.dumps(entry) + "\n")
    if args.json:
        print_json({"modules": results})
    else:
        for mid, r in sorted(results.items()):
            left = f"; still latched: {', '.join(r['remaining'])}" if r["remaining"] else ""
            print(f"{mid}\t{r['port']}\tcleared: {', '.join(r['cleared']) or 'none'}{left}")
        if not results:
            print("no modules found", file=sys.stderr)
    return 1 if any(r["remaining"] for r in results.values()) else 0
