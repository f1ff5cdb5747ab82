"""``modur hw sim --firmware``: the real image behind the same first line, and a
whole plan executed on it by ``modur execute``."""

from __future__ import annotations

import json
import subprocess
import sys
from pathlib import Path

import pytest

from tests.bridge_plans import POSE_A, rotation_plan, slg_deg
from tests.system_tools import need_tool

pytestmark = pytest.mark.firmware

MODUR = [sys.executable, "-m", "api.cli.main"]


@pytest.fixture(scope="module", autouse=True)
def _toolchain() -> None:
    need_tool("avr-gcc", "gcc-avr")


def test_execute_runs_a_plan_on_the_firmware_image(tmp_path: Path) -> None:
    plan = tmp_path / "plan.json"
    plan.write_text(json.dumps(rotation_plan(("m1", "m2"))))
    start = ",".join(str(x) for x in slg_deg(POSE_A))
    cmd = [*MODUR, "hw", "sim", "--firmware", "--modules", "m1,m2", "--start-deg", start]
    sim = subprocess.Popen(cmd, stdout=subprocess.PIPE, stderr=subprocess.DEVNULL, text=True)
    try:
        assert sim.stdout is not None
        first = json.loads(sim.stdout.readline())
        assert sorted(first) == ["ports"] and sorted(first["ports"]) == ["m1", "m2"]
        ports = ",".join(f"{m}={p}" for m, p in first["ports"].items())
        run = [*MODUR, "execute", str(plan), "--ports", ports, "--json"]
        result = subprocess.run(run, capture_output=True, text=True, timeout=120, check=False)
        assert result.returncode == 0, result.stderr
        doc = json.loads(result.stdout)
        assert doc["status"] == "succeeded" and doc["steps_done"] == 2
        for mid in ("m1", "m2"):  # back at the start shape, within the control's tolerance
            assert (
                max(
                    abs(a - b)
                    for a, b in zip(doc["final_slg_deg"][mid], slg_deg(POSE_A), strict=True)
                )
                < 2.0
            )
    finally:
        sim.terminate()
        sim.wait(timeout=10)


def test_firmware_refuses_knobs_it_cannot_model() -> None:
    cmd = [*MODUR, "hw", "sim", "--firmware", "--modules", "m1", "--fault", "m1:drop=0.1"]
    result = subprocess.run(cmd, capture_output=True, text=True, timeout=60, check=False)
    assert result.returncode == 2
    assert "drop not available with --firmware" in result.stderr
