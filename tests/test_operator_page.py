"""The operator page at ``/`` in a real headless Chromium against a real ``modur serve``:
submit the paper's goal, watch it plan, execute it on simulated modules, press the
emergency stop mid-run and see the execution ``aborted``. The page's POSTs go through
the request guard (JSON, same origin) with the bearer token the operator typed."""

from __future__ import annotations

import os
import shutil
import signal
import subprocess
import sys
from collections.abc import Iterator
from pathlib import Path

import httpx
import pytest

ROOT = Path(__file__).resolve().parent.parent
START = ROOT / "examples" / "paper_transition" / "start.json"
GOAL = ROOT / "examples" / "paper_transition" / "goal.json"
TOKEN = "operator-page-token"
CHROMIUM = shutil.which("chromium")
# Generous: planning the paper's transition and its motions take seconds, more on a
# loaded 2-core machine; the assertions are on states reached, not on time.
WAIT_MS = 180_000

pytestmark = [
    pytest.mark.browser,
    pytest.mark.slow,  # a real browser against a real server: about a minute on 2 cores
    pytest.mark.skipif(CHROMIUM is None, reason="chromium is not on PATH (the system browser)"),
]


@pytest.fixture
def server(tmp_path: Path) -> Iterator[str]:
    proc = subprocess.Popen(
        [
            sys.executable,
            "-m",
            "api.cli.main",
            "serve",
            "--port",
            "0",
            "--db",
            str(tmp_path / "db"),
        ],
        cwd=ROOT,
        stdout=subprocess.PIPE,
        stderr=subprocess.PIPE,
        text=True,
        env={**os.environ, "MODUR_TOKEN": TOKEN},
    )
    try:
        assert proc.stdout is not None
        line = proc.stdout.readline()
        assert "listening on http://127.0.0.1:" in line, line
        yield line.split("listening on ", 1)[1].split()[0]
    finally:
        proc.send_signal(signal.SIGTERM)
        try:
            proc.communicate(timeout=30)
        except subprocess.TimeoutExpired:
            proc.kill()
            proc.communicate()


def test_page_is_served_offline_and_lists_what_it_shows(server: str) -> None:
    page = httpx.get(server + "/", timeout=10)
    assert page.status_code == 200 and page.headers["content-type"].startswith("text/html")
    html = page.text
    # every asset is the page itself: no script, style or font from anywhere else
    assert "<script src" not in html and "<link" not in html
    assert "http://" not in html and "https://" not in html
    for path in ("/plans", "/executions", "/configurations"):
        listed = httpx.get(server + path, timeout=10)
        assert listed.status_code == 200 and listed.json() == [], path
    robot = httpx.get(server + "/robot/preview", timeout=30)
    assert robot.status_code == 200 and "the robot, as measured" in robot.text


def test_plan_execute_and_emergency_stop_from_the_page(server: str) -> None:
    from playwright.sync_api import sync_playwright

    with sync_playwright() as p:
        browser = p.chromium.launch(executable_path=CHROMIUM, args=["--no-sandbox"])
        try:
            page = browser.new_page()
            page.goto(server + "/")
            page.wait_for_selector("body[data-ready=true]")
            assert page.is_visible("#estop")
            # without the token the service refuses the stop, and the page says so
            page.click("#estop")
            page.wait_for_function(
                "document.getElementById('estop-result').textContent.includes('failed')"
            )
            assert "bearer" in page.inner_text("#estop-result").lower()
            page.fill("#token", TOKEN)
            # the robot's modules and their measured angles, drawn in 3-D
            page.wait_for_selector("#robot-modules tbody tr >> nth=2")
            assert page.locator("#robot-modules tbody tr").count() == 3
            page.wait_for_function(
                "document.getElementById('robot-view').src.includes('/robot/preview')"
            )
            # the example's start as written (the robot's measured angles differ from it
            # by their noise, within the 3 deg the execution's start check allows)
            page.set_input_files("#start-file", str(START))
            page.set_input_files("#goal-file", str(GOAL))
            page.click("#submit-goal")
            page.wait_for_selector("#plan-watch[data-status=succeeded]", timeout=WAIT_MS)
            plan_id = page.get_attribute("#plan-watch", "data-plan")
            assert plan_id and plan_id.startswith("plan_")
            # the replay's margins of the succeeded plan, and its preview
            page.wait_for_selector("#margins tbody tr")
            row = page.locator("#margins tbody tr").first.inner_text()
            assert "transition" in row and "ok" in row and " of 12 " in row
            assert "/preview" in (page.get_attribute("#preview", "src") or "")
            page.wait_for_selector(f"#plans tr[data-plan={plan_id}] button.execute")
            page.click(f"#plans tr[data-plan={plan_id}] button.execute")
            page.wait_for_selector("#execution[data-status=running]", timeout=WAIT_MS)
            page.wait_for_selector("#journal li:has-text('step_started')", timeout=WAIT_MS)
            page.click("#estop")
            page.wait_for_selector("#execution[data-status=aborted]", timeout=WAIT_MS)
            assert "stopped" in page.inner_text("#estop-result")
            assert "aborted" in page.inner_text("#estop-result")
        finally:
            browser.close()
    execution = httpx.get(server + "/executions", timeout=10).json()[0]
    assert execution["status"] == "aborted" and execution["steps_done"] < execution["steps_total"]
