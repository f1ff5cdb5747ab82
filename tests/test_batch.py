"""``modur batch``: many problems on local processes or a real Dask cluster."""

from __future__ import annotations

import json
import os
import shutil
import signal
import subprocess
import sys
import threading
import time
from pathlib import Path

import pytest

from tests.dask_cluster import dask_cluster
from tests.tty import run_with_terminal

ROOT = Path(__file__).resolve().parent.parent
EXAMPLES = ROOT / "examples"
MODUR = [sys.executable, "-m", "api.cli.main"]


def _modur(*args: str, cwd: Path = ROOT, timeout: float = 600) -> subprocess.CompletedProcess[str]:
    return subprocess.run(
        [*MODUR, *args], capture_output=True, text=True, cwd=cwd, timeout=timeout, check=False
    )


def _folder(tmp: Path) -> Path:
    """Two problems in sub-folders, the paper's transition and a chain's end moved to a
    sibling (a topology-only goal), and a folder without a goal, which is not a problem."""
    problems = tmp / "problems"
    paper = EXAMPLES / "paper_transition"
    for name, start, goal in (
        ("paper", paper / "start.json", paper / "goal.json"),
        (
            "sibling",
            ROOT / "bench/problems/chain3_sibling/start.json",
            ROOT / "bench/problems/chain3_sibling/goal.json",
        ),
    ):
        (problems / name).mkdir(parents=True)
        shutil.copy(start, problems / name / "start.json")
        shutil.copy(goal, problems / name / "goal.json")
    # the sibling's goal as a person writes it: its topology alone, no joint states
    goal = json.loads((problems / "sibling" / "goal.json").read_text())
    for module in goal["modules"]:
        del module["slg_deg"]
    (problems / "sibling" / "goal.json").write_text(json.dumps(goal))
    (problems / "notes").mkdir()
    (problems / "notes" / "start.json").write_text("{}")
    return problems


def test_a_folder_of_problems_gives_a_plan_each_and_a_summary(tmp_path: Path) -> None:
    out = tmp_path / "out"
    # stderr on a terminal: the progress bar shows there, and --json on stdout stays clean
    done = run_with_terminal(
        [*MODUR, "batch", str(_folder(tmp_path)), "-o", str(out), "--workers", "1", "--json"],
        cwd=ROOT,
    )
    assert done.returncode == 0, done.terminal
    assert "planning" in done.terminal
    summary = json.loads(done.stdout)
    assert [r["name"] for r in summary] == ["paper", "sibling"]
    assert json.loads((out / "summary.json").read_text()) == summary
    for row in summary:
        assert row["status"] == "solved" and row["replay"] == "valid" and row["steps"] == 1
        assert row["worker"] and row["error"] is None and row["time_s"] > 0
        plan = json.loads((out / f"{row['name']}.plan.json").read_text())
        assert len(plan["steps"]) == 1 and plan["goal_match"]["match"] == "renaming"
    table = _modur("batch", str(_folder(tmp_path / "again")), "-o", str(out), "--workers", "1")
    assert table.returncode == 0 and "problem" in table.stdout and "valid" in table.stdout


def test_a_problem_list_with_seeds_and_an_impossible_goal(tmp_path: Path) -> None:
    # a goal with a module more than the start: invalid, and the batch says so (exit 1)
    goal = json.loads((EXAMPLES / "chains/chain_4.json").read_text())
    (tmp_path / "four.json").write_text(json.dumps(goal))
    listing = [
        {
            "name": "paper",
            "start": "examples/paper_transition/start.json",
            "goal": "examples/paper_transition/goal.json",
        },
        {"name": "grow", "start": str(EXAMPLES / "chains/chain_3.json"), "goal": "four.json"},
    ]
    problems = tmp_path / "problems.json"
    problems.write_text(json.dumps(listing))
    out = tmp_path / "out"
    done = _modur("batch", str(problems), "-o", str(out), "--seeds", "1-2", "--json")
    assert done.returncode == 1, done.stderr
    rows = {r["name"]: r for r in json.loads(done.stdout)}
    assert sorted(rows) == ["grow@seed1", "grow@seed2", "paper@seed1", "paper@seed2"]
    assert rows["paper@seed2"]["status"] == "solved" and (out / "paper@seed2.plan.json").is_file()
    grow = rows["grow@seed1"]
    assert grow["status"] == "invalid" and "module" in grow["error"]
    assert not (out / "grow@seed1.plan.json").exists()


@pytest.mark.parametrize(
    ("listing", "message"),
    [
        ([{"name": "x", "start": "missing.json", "goal": "missing.json"}], "[0] (x).start"),
        ([{"start": "a.json"}], "[0]: expected an object with a string 'name'"),
        ({"name": "x"}, "expected a non-empty JSON list"),
    ],
)
def test_a_bad_problem_list_exits_2_naming_the_entry(
    tmp_path: Path, listing: object, message: str
) -> None:
    problems = tmp_path / "problems.json"
    problems.write_text(json.dumps(listing))
    done = _modur("batch", str(problems), "-o", str(tmp_path / "out"))
    assert done.returncode == 2 and message in done.stderr, done.stderr


def test_on_a_dask_cluster_every_job_runs_on_a_worker(tmp_path: Path) -> None:
    with dask_cluster(tmp_path) as cluster:
        workers = set(cluster.worker_pids())
        out = tmp_path / "out"
        done = _modur(
            "batch",
            str(_folder(tmp_path)),
            "-o",
            str(out),
            "--dask",
            cluster.address,
            "--seeds",
            "0-1",
            "--json",
        )
    assert done.returncode == 0, done.stderr
    summary = json.loads(done.stdout)
    assert len(summary) == 4
    assert all(r["status"] == "solved" and r["replay"] == "valid" for r in summary)
    assert {r["worker"] for r in summary} <= workers


@pytest.mark.slow
def test_a_worker_killed_mid_job_makes_the_job_run_again_elsewhere(tmp_path: Path) -> None:
    # A problem the planner cannot finish in 8 s runs its whole limit: long enough to kill
    # its worker. The scheduler runs it again on the survivor, which reports it truthfully.
    listing = [
        {
            "name": "long",
            "start": "bench/problems/chain6_three_moves/start.json",
            "goal": "bench/problems/chain6_three_moves/goal.json",
        }
    ]
    problems = tmp_path / "problems.json"
    problems.write_text(json.dumps(listing))
    from distributed import Client

    with dask_cluster(tmp_path) as cluster:
        pids = cluster.worker_pids()
        limits = ["--dask", cluster.address, "--time-limit", "8", "--max-expansions", "100000"]
        batch = subprocess.Popen(
            [*MODUR, "batch", str(problems), "-o", str(tmp_path / "out"), "--json", *limits],
            stdout=subprocess.PIPE,
            stderr=subprocess.PIPE,
            text=True,
            cwd=ROOT,
        )
        killed: list[str] = []

        def kill_the_busy_worker() -> None:
            with Client(cluster.address, timeout="10s") as client:
                deadline = time.monotonic() + 120
                while time.monotonic() < deadline and not killed:
                    busy = [w for w, keys in client.processing().items() if keys]
                    if busy:
                        time.sleep(1.0)  # well into the job
                        os.kill(pids[busy[0]], signal.SIGKILL)
                        killed.append(busy[0])
                    time.sleep(0.1)

        killer = threading.Thread(target=kill_the_busy_worker)
        killer.start()
        stdout, stderr = batch.communicate(timeout=300)
        killer.join()
    assert killed, "the job never started on a worker"
    [row] = json.loads(stdout)
    survivor = (set(pids) - set(killed)).pop()
    assert row["worker"] == survivor, (row, stderr)
    assert row["status"] == "unsolved" and "time limit" in row["error"]
    assert batch.returncode == 1
