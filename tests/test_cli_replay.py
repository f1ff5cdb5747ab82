"""``modur replay`` and ``modur preview`` as a user runs them: real processes, files."""

from __future__ import annotations

import json
import subprocess
import sys
from pathlib import Path

from tests.test_replay import GOLDEN, _halve_times, golden

MODUR = [sys.executable, "-m", "api.cli.main"]


def run(args: list[str]) -> subprocess.CompletedProcess[str]:
    return subprocess.run([*MODUR, *args], capture_output=True, text=True, timeout=120)


def test_valid_plan_exits_0_with_json_report() -> None:
    out = run(["replay", str(GOLDEN), "--json"])
    assert out.returncode == 0, out.stderr
    report = json.loads(out.stdout)
    assert report["ok"] is True
    assert [s["ok"] for s in report["steps"]] == [True]
    assert all("violation" not in s for s in report["steps"])
    margins = report["steps"][0]["margins"]
    bodies = margins["bodies"]
    assert bodies["gap_mm"] > 0 and {bodies["module"], bodies["other"]} <= {"M_P", "M_R", "M_C"}
    assert margins["slg_rate"]["peak_deg_s"] <= 1.05 * margins["slg_rate"]["limit_deg_s"]
    table = run(["replay", str(GOLDEN)])
    assert table.returncode == 0, table.stderr
    # the table's margin columns: body gap with its pair, peak rate against the limit
    gap = f"{bodies['gap_mm']:.1f} {bodies['module']}/{bodies['other']}"
    assert gap in table.stdout, table.stdout
    assert f"{margins['slg_rate']['peak_deg_s']:.1f}/12" in table.stdout


def test_violated_plan_exits_1_with_the_violation(tmp_path: Path) -> None:
    plan = tmp_path / "fast.json"
    plan.write_text(json.dumps(_halve_times(golden())))
    out = run(["replay", str(plan), "--json"])
    assert out.returncode == 1, out.stderr
    report = json.loads(out.stdout)
    assert report["ok"] is False
    v = report["steps"][0]["violation"]
    assert v["constraint"] == "slg_rate" and v["unit"] == "deg/s"
    assert v["measured"] > v["limit"] == 12.0
    assert {"t_s", "module", "connector", "slg", "measured", "limit"} <= set(v)
    text = run(["replay", str(plan)])
    assert text.returncode == 1
    assert "slg_rate" in text.stdout and "violated" in text.stdout


def test_slg_rate_flag_changes_the_verdict(tmp_path: Path) -> None:
    plan = tmp_path / "fast.json"
    plan.write_text(json.dumps(_halve_times(golden())))
    assert run(["replay", str(plan), "--slg-rate", "24"]).returncode == 0


def test_unreadable_plans_exit_2(tmp_path: Path) -> None:
    missing = run(["replay", str(tmp_path / "nope.json")])
    assert missing.returncode == 2 and "cannot read" in missing.stderr
    broken = tmp_path / "broken.json"
    broken.write_text('{"version": 1, "steps": [')
    out = run(["replay", str(broken)])
    assert out.returncode == 2 and "not valid JSON" in out.stderr
    wrong = tmp_path / "wrong.json"
    plan = golden()
    plan["steps"][0]["kind"] = "teleport"
    wrong.write_text(json.dumps(plan))
    out = run(["replay", str(wrong)])
    assert out.returncode == 2 and "$.steps[0].kind" in out.stderr
    assert "Traceback" not in out.stderr


def test_structurally_invalid_start_exits_1_naming_it(tmp_path: Path) -> None:
    plan = golden()
    plan["start"]["connections"][3]["b"]["module"] = "M_Q"
    path = tmp_path / "p.json"
    path.write_text(json.dumps(plan))
    out = run(["replay", str(path)])
    assert out.returncode == 1
    assert "plan start" in out.stderr and "M_Q" in out.stderr


def test_preview_writes_html_and_png_frames(tmp_path: Path) -> None:
    html = tmp_path / "preview.html"
    out = run(
        [
            "preview",
            str(GOLDEN),
            "-o",
            str(html),
            "--png",
            str(tmp_path / "png"),
            "--png-frames",
            "3",
        ]
    )
    assert out.returncode == 0, out.stderr
    assert "transition" in out.stdout and str(html) in out.stdout
    page = html.read_text()
    assert "M_C" in page and "<canvas" in page
    pngs = sorted((tmp_path / "png").glob("*.png"))
    assert len(pngs) == 3
    assert all(p.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n" for p in pngs)
    assert len({p.read_bytes() for p in pngs}) == 3  # the frames differ


def test_goal_joints_flag_chooses_what_must_match(tmp_path: Path) -> None:
    plan = golden()
    plan["goal"]["modules"][2]["slg_deg"][0] += 3.0
    path = tmp_path / "p.json"
    path.write_text(json.dumps(plan))
    assert run(["replay", str(path)]).returncode == 1
    assert run(["replay", str(path), "--goal-joints", "none"]).returncode == 0
    assert run(["replay", str(path), "--goal-joints", "M_P,M_R"]).returncode == 0
    assert run(["replay", str(path), "--goal-joints", "M_C"]).returncode == 1
    unknown = run(["replay", str(path), "--goal-joints", "M_Z"])
    assert unknown.returncode == 2 and "M_Z" in unknown.stderr


def test_demo_plans_replays_and_previews(tmp_path: Path) -> None:
    out = run(["demo", "--out", str(tmp_path)])
    assert out.returncode == 0, out.stdout + out.stderr
    plan, html = tmp_path / "plan.json", tmp_path / "preview.html"
    assert str(html.resolve()) in out.stdout and "valid" in out.stdout
    assert html.read_text().count("<canvas") == 1
    # the written plan replays valid on its own, and reaches the example goal
    again = run(["replay", str(plan), "--json"])
    assert again.returncode == 0, again.stdout
    steps = json.loads(plan.read_text())["steps"]
    assert any(s["kind"] == "transition" for s in steps)
