"""``modur report``: tracking error and phase times from a recording or a journal.

The recordings here are written with known angles, so the RMSE and peaks are known
exactly; a recording stores angles to 0.0001 deg, hence the 1e-3 deg tolerance.
"""

from __future__ import annotations

import json
from pathlib import Path
from typing import Any

import numpy as np
import pytest

from api.cli.main import main
from api.recording.writer import McapRecording

from .bridge_plans import rotation_plan

ANGLE_DEG = 1e-3
T0_NS = 1_700_000_000 * 10**9


def _recording(path: Path) -> Path:
    """m1 tracks its plan with AB 0.5 deg high, AC alternately 1 deg high and low."""
    rec = McapRecording(path, metadata={"kind": "execution"})
    journal = [(0.0, "started"), (0.1, "start_checked"), (0.2, "step_started"),
               (2.2, "motion_done"), (5.2, "connected"), (7.2, "released"),
               (7.3, "step_succeeded"), (7.4, "finished")]  # fmt: skip
    for i, (t, event) in enumerate(journal):
        entry: dict[str, Any] = {"index": i, "t_s": t, "event": event, "step": None}
        if event == "finished":
            entry["status"] = "succeeded"
        rec.entry(T0_NS + round(t * 1e9), entry)
    for k in range(20):
        t_s = 0.2 + 0.1 * k
        planned = np.radians(np.full(6, 100.0) + k)
        measured = planned + np.radians([0.5, 1.0 if k % 2 else -1.0, 0, 0, 0, 0])
        t_ns = T0_NS + round(t_s * 1e9)
        rec.angles(t_ns, "m1", "planned", 0, planned)
        rec.angles(t_ns, "m1", "measured", 0, measured)
        rec.angles(t_ns, "m1", "commanded", 0, planned + np.radians(2.0))
    return rec.close()


def test_report_of_a_recording(tmp_path: Path, capsys: Any) -> None:
    source = _recording(tmp_path / "run.mcap")
    out = tmp_path / "report"
    assert main(["report", str(source), "-o", str(out), "--json"]) == 0
    printed = json.loads(capsys.readouterr().out)
    summary = json.loads((out / "summary.json").read_text())
    assert printed == summary and summary["status"] == "succeeded"
    ab, ac, ad = (summary["modules"]["m1"][n] for n in ("AB", "AC", "AD"))
    assert ab["rmse_deg"] == pytest.approx(0.5, abs=ANGLE_DEG)
    assert ab["peak_deg"] == pytest.approx(0.5, abs=ANGLE_DEG)
    assert ac["rmse_deg"] == pytest.approx(1.0, abs=ANGLE_DEG)
    assert ad["rmse_deg"] == pytest.approx(0.0, abs=ANGLE_DEG)
    assert ab["samples"] == 20
    # measured - commanded: AB is 1.5 deg below the setpoint throughout
    assert ab["setpoint_rmse_deg"] == pytest.approx(1.5, abs=ANGLE_DEG)
    assert summary["phases_s"] == pytest.approx(
        {"start check": 0.1, "motion": 2.0, "locking": 3.0, "releasing": 2.0, "other": 0.3}
    )
    assert summary["duration_s"] == pytest.approx(7.4)
    assert summary["figures"] == {"m1": "m1.png"}
    assert (out / "m1.png").read_bytes().startswith(b"\x89PNG")
    md = (out / "summary.md").read_text()
    assert "| m1 | AB | 0.500 | 0.500 |" in md and "| locking | 3.00 |" in md


def test_report_of_a_journal_with_its_plan(tmp_path: Path) -> None:
    doc = rotation_plan(("m1",), n=3)
    plan_path = tmp_path / "plan.json"
    plan_path.write_text(json.dumps(doc))
    start = doc["start"]["modules"][0]["slg_deg"]
    there = doc["steps"][0]["waypoints"][-1]["slg_deg"]["m1"]
    off = [a + 0.25 for a in there]  # measured 0.25 deg past the first step's goal
    entries = [
        {"index": 0, "t_s": 0.0, "event": "started", "step": None},
        {"index": 1, "t_s": 0.1, "event": "start_checked", "step": None, "slg_deg": {"m1": start}},
        {"index": 2, "t_s": 0.2, "event": "step_started", "step": 0},
        {"index": 3, "t_s": 3.2, "event": "motion_done", "step": 0, "slg_deg": {"m1": off}},
        {"index": 4, "t_s": 3.3, "event": "finished", "step": None, "status": "aborted"},
    ]
    lines = tmp_path / "journal.jsonl"
    lines.write_text("".join(json.dumps(e) + "\n" for e in entries))
    resource = tmp_path / "execution.json"
    resource.write_text(json.dumps({"id": "x", "status": "aborted", "journal": entries}))
    for source in (lines, resource):
        out = tmp_path / f"report-{source.stem}"
        assert main(["report", str(source), "-o", str(out), "--plan", str(plan_path)]) == 0
        summary = json.loads((out / "summary.json").read_text())
        row = summary["modules"]["m1"]
        # the start matches exactly, the motion's end is 0.25 deg off on every SLG
        assert all(c["peak_deg"] == pytest.approx(0.25, abs=1e-9) for c in row.values())
        assert all(c["samples"] == 2 and c["peak_t_s"] == 3.2 for c in row.values())
        assert summary["status"] == "aborted" and summary["phases_s"]["motion"] == 3.0
        assert (out / "m1.png").is_file()


def test_report_names_what_it_cannot_read(tmp_path: Path, capsys: Any) -> None:
    bad = tmp_path / "bad.json"
    bad.write_text(json.dumps({"status": "succeeded"}))
    assert main(["report", str(bad), "-o", str(tmp_path / "r")]) == 2
    assert "neither a recording nor a journal" in capsys.readouterr().err
    broken = tmp_path / "broken.mcap"
    broken.write_bytes(b"not an mcap file")
    assert main(["report", str(broken), "-o", str(tmp_path / "r")]) == 2
    assert "broken.mcap" in capsys.readouterr().err
    assert main(["report", str(tmp_path / "missing.mcap"), "-o", str(tmp_path / "r")]) == 2
    assert "cannot read" in capsys.readouterr().err
