"""Simulated modules that start in a configuration: per-module joint states and locks,
the Python device and the firmware image alike, from one table of model parameters."""

from __future__ import annotations

import argparse
import importlib.util
import json
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

from api.cli.cmd_hw import _start_states
from hw_bridge.client import ModuleClient
from hw_bridge.discovery import open_link
from hw_bridge.firmware_sim import FIRMWARE_DIR, FirmwareBuild
from hw_bridge.firmware_sim import start_firmware_device as start
from hw_bridge.sim.fleet import locked_connectors
from hw_bridge.sim.mechanics import MODEL_PARAMS_PATH, MechanicsParams, ModuleMechanics
from kinematics.constants import TABLE_I
from kinematics.motion import DEFAULT_MOTION
from topology.errors import InputError

from .bridge_helpers import FAST

ROOT = Path(__file__).resolve().parent.parent
EXAMPLES = ROOT / "examples"
PAPER_START = EXAMPLES / "paper_transition" / "start.json"
MODUR = [sys.executable, "-m", "api.cli.main"]
# A module settles under gravity (c_g) and its six drives' conflict: at most 1.5 deg
# from its drive angles in every example state (1.33 deg measured).
SAG_DEG = 1.5


def _example_states() -> list[tuple[float, ...]]:
    states = set()
    for path in sorted(EXAMPLES.rglob("*.json")):
        for module in json.loads(path.read_text()).get("modules", []):
            states.add(tuple(float(a) for a in module["slg_deg"]))
    return sorted(states)


def _generator() -> object:
    spec = importlib.util.spec_from_file_location(
        "gen_model_params", FIRMWARE_DIR / "tools" / "gen_model_params.py"
    )
    assert spec is not None and spec.loader is not None
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    return module


def test_one_table_gives_both_device_models_their_parameters() -> None:
    table = json.loads(MODEL_PARAMS_PATH.read_text())
    params = MechanicsParams()
    assert np.isclose(np.degrees(params.slg_rate_rad_s), table["slg_rate_deg_s"])
    assert params.gravity_weight == table["gravity_weight"]
    assert (params.hook_lock_s, params.hook_release_s) == (
        table["hook_lock_s"],
        table["hook_release_s"],
    )
    assert np.allclose(np.degrees(params.mounting_error_rad), table["mounting_error_deg"])
    # the device moves as the planner's motion model times it; offsets are 2 alpha + u
    assert np.isclose(params.slg_rate_rad_s, DEFAULT_MOTION.slg_rate_rad_s)
    assert np.isclose(params.sensor_offset_rad, 2.0 * TABLE_I.alpha_rad)
    header = _generator().generate(table, "model_params.json")  # type: ignore[attr-defined]
    assert f"#define MP_SLG_RATE_DEG_S {float(table['slg_rate_deg_s'])!r}" in header
    assert f"#define MP_GRAVITY_WEIGHT {float(table['gravity_weight'])!r}" in header
    assert f"#define MP_HOOK_LOCK_S {float(table['hook_lock_s'])!r}" in header


@pytest.mark.firmware
def test_both_device_models_hold_every_start_state_of_the_examples(
    build: FirmwareBuild,
) -> None:
    generated = (build.build_dir / "gen" / "model_params.h").read_text()
    table = json.loads(MODEL_PARAMS_PATH.read_text())
    assert generated == _generator().generate(table, MODEL_PARAMS_PATH.name)  # type: ignore[attr-defined]
    for state in _example_states():
        python = np.degrees(ModuleMechanics(np.radians(state)).slg())
        with start("x", start_slg_deg=state, build=build) as device:
            firmware = np.array(device.state()["slg_deg"])
        assert np.abs(python - state).max() < SAG_DEG, state
        assert np.abs(firmware - state).max() < SAG_DEG, state
        # the same model with the same parameters: the same equilibrium (0.01 deg)
        assert np.abs(firmware - python).max() < 0.01, state


def _args(**kw: object) -> argparse.Namespace:
    return argparse.Namespace(**{"modules": None, "start": None, "start_deg": None, **kw})


def test_start_takes_each_modules_joint_states_and_locks_from_the_configuration() -> None:
    doc = json.loads(PAPER_START.read_text())
    ids, angles, locked = _start_states(_args(start=PAPER_START))
    assert ids == ["M_P", "M_R", "M_C"]
    assert angles == {m["id"]: m["slg_deg"] for m in doc["modules"]}
    # dock_P-M_P.D, dock_R-M_R.D, M_P.A-M_R.A, M_P.C-M_C.D: their hooks start locked
    assert locked == {"M_P": {3, 0, 2}, "M_R": {3, 0}, "M_C": {3}} == locked_connectors(doc)
    assert _start_states(_args(start=PAPER_START, modules="M_C"))[0] == ["M_C"]
    with pytest.raises(InputError, match="no module M_X"):
        _start_states(_args(start=PAPER_START, modules="M_X"))
    with pytest.raises(InputError, match="give one of them"):
        _start_states(_args(start=PAPER_START, start_deg="90,90,90,90,90,90"))


def test_hw_sim_start_serves_the_papers_start_state() -> None:
    proc = subprocess.Popen(
        [*MODUR, "hw", "sim", "--start", str(PAPER_START), "--json"],
        stdout=subprocess.PIPE,
        stderr=subprocess.DEVNULL,
        text=True,
    )
    try:
        assert proc.stdout is not None
        ports = json.loads(proc.stdout.readline())["ports"]
        doc = json.loads(PAPER_START.read_text())
        for module in doc["modules"]:
            link = open_link(ports[module["id"]], expect_id=module["id"], settings=FAST)
            try:
                measured = np.degrees(ModuleClient(link).read().slg_rad)
            finally:
                link.close()
            # uncalibrated: the mounting error (<= 0.9 deg) on top of the sag
            assert np.abs(measured - module["slg_deg"]).max() < SAG_DEG + 1.0, module["id"]
    finally:
        proc.terminate()
        proc.wait(timeout=10)
