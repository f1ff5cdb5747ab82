"""Progress of long commands: on a terminal (stderr a real pseudo-terminal) it shows
what the work is doing; piped, nothing of it appears, and ``--json`` stays clean."""

from __future__ import annotations

import io
import json
import subprocess
import sys
from pathlib import Path

from api.cli.progress import StatusLine, plan_status
from tests.bridge_plans import rotation_plan
from tests.planner_problems import paper_goal, paper_start
from tests.test_cli_plan import _write
from tests.tty import run_with_terminal

ROOT = Path(__file__).resolve().parent.parent
MODUR = [sys.executable, "-m", "api.cli.main"]


def _paper_problem(tmp_path: Path) -> list[str]:
    _write(tmp_path / "start.json", paper_start())
    _write(tmp_path / "goal.json", paper_goal())
    return ["plan", "start.json", "goal.json", "-o", "plan.json", "--seed", "4"]


def test_plan_shows_its_search_on_a_terminal(tmp_path: Path) -> None:
    run = run_with_terminal([*MODUR, *_paper_problem(tmp_path)], cwd=tmp_path)
    assert run.returncode == 0, run.terminal
    assert (
        "planning" in run.terminal and " expanded" in run.terminal and " generated" in run.terminal
    )
    assert " s " in run.terminal or " s\x1b" in run.terminal  # the elapsed time
    assert run.stdout.startswith("plan: ") and "expanded" not in run.stdout.split("\n", 1)[1]
    assert "\x1b" not in run.stdout  # no terminal control in what a script reads


def test_plan_piped_shows_no_progress(tmp_path: Path) -> None:
    out = subprocess.run(
        [*MODUR, *_paper_problem(tmp_path)],
        cwd=tmp_path,
        capture_output=True,
        text=True,
        timeout=300,
    )
    assert out.returncode == 0, out.stderr
    assert "planning" not in out.stderr and "\x1b" not in out.stderr + out.stdout


def test_execute_shows_step_kind_modules_and_error_on_a_terminal(tmp_path: Path) -> None:
    plan = tmp_path / "plan.json"
    plan.write_text(json.dumps(rotation_plan(("m1",))))
    run = run_with_terminal([*MODUR, "execute", str(plan), "--json"], cwd=tmp_path)
    assert run.returncode == 0, run.terminal
    result = json.loads(run.stdout)  # --json on stdout is untouched by the progress
    assert result["status"] == "succeeded"
    assert "executing" in run.terminal
    assert "step 1 of 2: rotation, moving m1" in run.terminal
    assert "waypoint " in run.terminal and "worst error at a motion's end" in run.terminal


def test_execute_piped_json_has_no_progress(tmp_path: Path) -> None:
    plan = tmp_path / "plan.json"
    plan.write_text(json.dumps(rotation_plan(("m1",))))
    out = subprocess.run(
        [*MODUR, "execute", str(plan), "--json"], capture_output=True, text=True, timeout=300
    )
    assert out.returncode == 0, out.stderr
    assert json.loads(out.stdout)["status"] == "succeeded"
    assert "step 1 of" not in out.stderr and "executing" not in out.stderr


def test_status_line_is_silent_off_a_terminal() -> None:
    stream = io.StringIO()
    with StatusLine("planning", stream=stream) as status:
        status.update(plan_status({"nodes_expanded": 3, "nodes_generated": 9, "open": 4}))
    assert not status.enabled and stream.getvalue() == ""


def test_plan_status_names_what_the_planner_reports() -> None:
    text = plan_status({"nodes_expanded": 3, "nodes_generated": 9, "open": 4, "time_s": 1.0})
    assert text == "3 expanded, 9 generated, 4 open"
    more = plan_status(
        {"nodes_expanded": 3, "nodes_generated": 9, "best_h": 2.0, "motion": "M_C to M_R.B"}
    )
    assert "best remaining estimate 2" in more and "planning M_C to M_R.B" in more
    back = plan_status({"nodes_expanded": 1, "nodes_generated": 2, "direction": "back"})
    assert back == "from the goal back, 1 expanded, 2 generated"
