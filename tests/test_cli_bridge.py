"""The command-line shapes the acceptance checks rely on: hw sim, execute, experiment."""

from __future__ import annotations

import json
import os
import select
import signal
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
import pytest

from api.cli.main import main
from hw_bridge.codes import Fault
from hw_bridge.discovery import open_link
from hw_bridge.messages import Ping
from hw_bridge.sim.fleet import SimModuleSpec

from .bridge_helpers import FAST, sim_server
from .bridge_plans import rotation_plan

MODUR = [sys.executable, "-m", "api.cli.main"]


def test_hw_sim_prints_its_ports_first_and_stops_on_sigterm() -> None:
    proc = subprocess.Popen(
        [*MODUR, "hw", "sim", "--modules", "m1,m2,m3", "--json"],
        stdout=subprocess.PIPE,
        stderr=subprocess.PIPE,
        text=True,
    )
    try:
        assert proc.stdout is not None
        first = json.loads(proc.stdout.readline())
        assert sorted(first["ports"]) == ["m1", "m2", "m3"]
        link = open_link(first["ports"]["m2"], expect_id="m2", settings=FAST)
        assert link.request(Ping())
        link.close()
        # Hold m1's terminal open: when the simulator's side closes, it hangs up
        # (checking that the path is gone is not enough: another process may get the
        # same /dev/pts number at once).
        held = os.open(first["ports"]["m1"], os.O_RDWR | os.O_NOCTTY | os.O_NONBLOCK)
        poll = select.poll()
        poll.register(held, select.POLLIN)
        try:
            assert not any(ev & select.POLLHUP for _, ev in poll.poll(0))  # still served
            proc.send_signal(signal.SIGTERM)
            assert proc.wait(timeout=10) == 0
            [(_, events)] = poll.poll(5000)
            assert events & select.POLLHUP  # the ptys went with it
        finally:
            os.close(held)
    finally:
        proc.kill()
        proc.wait()


def test_execute_on_simulated_modules_prints_the_result(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    plan = tmp_path / "plan.json"
    plan.write_text(json.dumps(rotation_plan(("m1",))))
    journal = tmp_path / "journal.jsonl"
    assert main(["execute", str(plan), "--json", "--journal", str(journal)]) == 0
    out = json.loads(capsys.readouterr().out)
    assert out["status"] == "succeeded" and out["steps_done"] == 2 and out["error"] is None
    goal = rotation_plan(("m1",))["steps"][-1]["waypoints"][-1]["slg_deg"]["m1"]
    assert np.abs(np.array(out["final_slg_deg"]["m1"]) - goal).max() < 0.6
    lines = [json.loads(line) for line in journal.read_text().splitlines()]
    assert [e["event"] for e in lines][-1] == "finished"


def test_execute_fails_with_exit_1_when_the_start_does_not_match(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    doc = rotation_plan(("m1",))
    # A start outside the SLG range is refused before any device is touched.
    doc["start"]["modules"][0]["slg_deg"][2] = 200.0
    plan = tmp_path / "plan.json"
    plan.write_text(json.dumps(doc))
    assert main(["execute", str(plan), "--json"]) == 1
    err = capsys.readouterr().err
    assert "start.modules[0].slg_deg[2]: SLG_AD of m1 is 200 deg, outside 60..180" in err


@pytest.mark.parametrize("start", ["60,60,60,60,60,59.9", "180.1,90,90,90,90,90", "90,90"])
def test_hw_sim_refuses_a_start_outside_the_slg_range(
    start: str, capsys: pytest.CaptureFixture[str]
) -> None:
    # the range is Table I's (kinematics.constants), the same the simulator checks
    assert main(["hw", "sim", "--modules", "m1", "--start-deg", start]) == 2
    assert "expected six angles in 60..180 deg" in capsys.readouterr().err


def test_execute_bad_input_exits_2_with_a_message(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    plan = tmp_path / "plan.json"
    plan.write_text(json.dumps(rotation_plan(("m1",))))
    assert main(["execute", str(plan), "--ports", "m1"]) == 2
    assert "--ports: 'm1' is not MODULE=PORT" in capsys.readouterr().err
    assert main(["execute", str(tmp_path / "missing.json")]) == 2
    assert "cannot read the plan" in capsys.readouterr().err


def test_experiment_helix_json(capsys: pytest.CaptureFixture[str], tmp_path: Path) -> None:
    figure = tmp_path / "helix.png"
    assert main(["experiment", "helix", "--no-redundant", "--json", "--plot", str(figure)]) == 0
    runs = json.loads(capsys.readouterr().out)["runs"]
    assert [r["redundant"] for r in runs] == [False]
    assert runs[0]["goals"] == 50 and runs[0]["rmse_deg"] > 1.0
    assert figure.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"


def _wait_for_entry(journal: Path, event: str, step: int, proc: subprocess.Popen[str]) -> None:
    deadline = time.monotonic() + 60
    while time.monotonic() < deadline and proc.poll() is None:
        if journal.exists():
            entries = [json.loads(x) for x in journal.read_text().splitlines() if x.strip()]
            if any(e["event"] == event and e["step"] == step for e in entries):
                return
        time.sleep(0.05)
    raise AssertionError(f"no {event} of step {step} in the journal")


def test_execute_resume_goes_on_from_an_interrupted_run(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    plan = tmp_path / "plan.json"
    plan.write_text(json.dumps(rotation_plan(("m1",))))
    journal = tmp_path / "journal.jsonl"
    proc = subprocess.Popen(
        [*MODUR, "execute", str(plan), "--journal", str(journal)],
        stdout=subprocess.DEVNULL,
        stderr=subprocess.PIPE,
        text=True,
    )
    try:
        _wait_for_entry(journal, "step_started", 1, proc)
        proc.send_signal(signal.SIGINT)  # the operator's stop, in the middle of step 1
        assert proc.wait(timeout=30) == 1
    finally:
        proc.kill()
        proc.wait()
    assert proc.stderr is not None
    err = proc.stderr.read()
    first = [json.loads(x) for x in journal.read_text().splitlines()]
    assert first[-1]["event"] == "finished" and first[-1]["status"] == "aborted", err
    assert first[-1]["steps_done"] == 1 and len(first[-1]["slg_deg"]["m1"]) == 6
    assert (
        main(["execute", str(plan), "--resume", str(journal), "--journal", str(journal), "--json"])
        == 0
    )
    out = json.loads(capsys.readouterr().out)
    assert out["status"] == "succeeded" and out["steps_done"] == 2, out
    entries = [json.loads(x) for x in journal.read_text().splitlines()][len(first) :]
    assert [e["event"] for e in entries][:2] == ["started", "resumed"]
    assert entries[1]["from_step"] == 1 and entries[1]["from"] == str(journal)
    assert not any(e["step"] == 0 for e in entries)  # step 0 is not run again
    # a finished plan has nothing left to resume
    assert main(["execute", str(plan), "--resume", str(journal)]) == 1
    assert "nothing to resume" in capsys.readouterr().err


def test_hw_clear_faults_clears_what_is_latched_and_journals_it(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    with sim_server([SimModuleSpec("m1"), SimModuleSpec("m2")]) as server:
        ports = {m: server.modules[m].port for m in ("m1", "m2")}
        with server.locked():
            server.modules["m1"].auto_reset = False  # its faults outlive a reconnection
        link = open_link(str(ports["m1"]), expect_id="m1", settings=FAST)
        link.emergency_stop()  # latches ESTOP on m1
        # STOP is sent without waiting for its ACK, and a pseudo-terminal closed at
        # once may drop what the device has not read yet: close once it has latched
        deadline = time.monotonic() + 10.0
        while time.monotonic() < deadline:
            with server.locked():
                if server.modules["m1"].engine.latched & Fault.ESTOP:
                    break
            time.sleep(0.01)
        link.close()
        journal = tmp_path / "journal.jsonl"
        argv = ["hw", "clear-faults", "--ports", f"m1={ports['m1']},{ports['m2']}"]
        assert main([*argv, "--json", "--journal", str(journal)]) == 0
        out = json.loads(capsys.readouterr().out)["modules"]
        assert "ESTOP" in out["m1"]["cleared"] and out["m1"]["remaining"] == []
        assert out["m2"] == {"port": ports["m2"], "cleared": [], "remaining": []}
        [entry] = [json.loads(x) for x in journal.read_text().splitlines()]
        assert entry["event"] == "faults_cleared" and entry["modules"] == out
        with server.locked():
            assert server.modules["m1"].engine.latched == 0
        # a port that reports another module is refused, naming the port
        assert main(["hw", "clear-faults", "--ports", f"m2={ports['m1']}"]) == 1
        assert f"--ports m2={ports['m1']}" in capsys.readouterr().err
