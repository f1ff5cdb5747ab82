"""Plan previews: frames follow the replay, the HTML is self-contained, and in headless
Chromium the scene draws and the time slider (set through the URL) moves it."""

from __future__ import annotations

import json
import re
import shutil
import subprocess
from pathlib import Path

import numpy as np
import pytest
from PIL import Image

from api.preview import render_html
from kinematics.replay.preview_frames import plan_frames
from kinematics.replay.report import ReplayReport
from tests.system_tools import need_tool
from tests.test_replay import _halve_times, golden, run

CHROMIUM = shutil.which("chromium") or "/usr/bin/chromium"
BACKGROUND = (0xF4, 0xF5, 0xF7)


@pytest.fixture(scope="module")
def report() -> ReplayReport:
    return run(golden())


def test_frames_cover_the_plan_and_the_connector_changes(report: ReplayReport) -> None:
    frames = plan_frames(report, fps=10.0)
    t = frames.times_s
    assert t[0] == 0.0 and t[-1] == pytest.approx(report.duration_s)
    assert np.all(np.diff(t) >= 0)
    assert np.isfinite(frames.centres_mm).all() and np.isfinite(frames.connectors_mm).all()
    # start, connected (M_C on both), released (M_C hangs from M_R)
    locked = [
        sum(c.locked for c in frames.topologies[k].connections) for k in frames.topology_index
    ]
    assert locked[0] == 4 and 5 in locked and locked[-1] == 4
    # M_P and M_R sit on their docks throughout; M_C moves
    centres = frames.centres_mm
    assert np.allclose(centres[:, 0], centres[0, 0]) and np.allclose(centres[:, 1], centres[0, 1])
    assert np.linalg.norm(centres[-1, 2] - centres[0, 2]) > 20.0
    # at the end C of M_C meets B of M_R
    assert np.linalg.norm(frames.connectors_mm[-1, 2, 2] - frames.connectors_mm[-1, 1, 1]) < 0.1


def test_page_is_self_contained(report: ReplayReport) -> None:
    page = render_html(plan_frames(report).to_json(report))
    for pattern in (r"\bsrc\s*=", r"\bhref\s*=", r"https?://", r"@import", r"url\("):
        assert not re.search(pattern, page), pattern
    data = re.search(r'<script id="plan-data" type="application/json">(.*?)</script>', page, re.S)
    assert data is not None
    parsed = json.loads(data.group(1))
    assert parsed["modules"] == ["M_P", "M_R", "M_C"] and parsed["ok"] is True


def test_script_end_tags_in_data_are_escaped(report: ReplayReport) -> None:
    data = plan_frames(report).to_json(report)
    data["modules"] = ["</script><b>x", *data["modules"][1:]]
    page = render_html(data)
    assert page.count("</script>") == 2  # the data element's and the renderer's


def _chromium(url: str, profile: Path, *args: str) -> subprocess.CompletedProcess[bytes]:
    cmd = [
        CHROMIUM,
        "--headless",
        "--no-sandbox",
        "--disable-gpu",
        "--disable-background-networking",
        "--disable-component-update",
        "--disable-sync",
        "--no-first-run",
        f"--user-data-dir={profile}",
        "--window-size=900,650",
        *args,
        url,
    ]
    return subprocess.run(cmd, capture_output=True, timeout=90, check=False)


def _shot(html: Path, fragment: str, tmp: Path, name: str) -> np.ndarray:
    out = tmp / f"{name}.png"
    _chromium(f"{html.as_uri()}#{fragment}", tmp / "profile", f"--screenshot={out}")
    assert out.exists(), f"no screenshot for #{fragment}"
    return np.asarray(Image.open(out).convert("RGB"), dtype=np.int16)


@pytest.mark.browser
def test_preview_draws_and_the_slider_moves_it(report: ReplayReport, tmp_path: Path) -> None:
    need_tool(CHROMIUM, "chromium")
    html = tmp_path / "p.html"
    html.write_text(render_html(plan_frames(report).to_json(report)), encoding="utf-8")
    end = report.duration_s
    first = _shot(html, "t=0", tmp_path, "first")
    last = _shot(html, f"t={end}", tmp_path, "last")
    turned = _shot(html, f"t={end}&az=0.6", tmp_path, "turned")
    scene = first[: first.shape[0] - 70]  # above the control bar
    drawn = np.any(np.abs(scene - BACKGROUND) > 40, axis=-1).sum()
    assert drawn > 3000, "the scene has hardly any pixels drawn"
    moved = np.any(first != last, axis=-1)[: first.shape[0] - 70].sum()
    assert moved > 1500, "moving the slider from start to end changed little"
    assert np.any(last != turned, axis=-1).sum() > 3000, "the view angle changes the picture"

    dom = _chromium(f"{html.as_uri()}#t={end}", tmp_path / "profile", "--dump-dom").stdout.decode()
    body = re.search(r"<body([^>]*)>", dom)
    assert body is not None
    attrs = dict(re.findall(r'data-([a-z]+)="([^"]*)"', body.group(1)))
    assert attrs["status"] == "drawn"
    frames = len(plan_frames(report).times_s)
    assert int(attrs["frame"]) == frames - 1 and float(attrs["t"]) == pytest.approx(end, abs=1e-3)
    assert int(attrs["drawn"]) > 100


@pytest.mark.browser
def test_preview_of_a_violated_plan_shows_the_violation(tmp_path: Path) -> None:
    need_tool(CHROMIUM, "chromium")
    report = run(_halve_times(golden()))
    html = tmp_path / "bad.html"
    html.write_text(render_html(plan_frames(report).to_json(report)), encoding="utf-8")
    dom = _chromium(f"{html.as_uri()}#t=1", tmp_path / "profile", "--dump-dom").stdout.decode()
    assert "replay: violated" in dom and "slg_rate" in dom
    # the step's margins under the verdict: here the peak SLG rate above its limit
    assert re.search(r"margins: .*SLG rate \d+\.\d/12 deg/s", dom), dom[-2000:]
    assert 'data-status="drawn"' in dom
    # the module at fault is ringed in red from the violation's time on
    shot = _shot(html, "t=1", tmp_path, "bad")[100:-70]  # below the text
    red = np.all(np.abs(shot - (0xB0, 0x00, 0x20)) < 30, axis=-1).sum()
    before = _shot(html, "t=0", tmp_path, "before")[100:-70]
    assert red > 300 + np.all(np.abs(before - (0xB0, 0x00, 0x20)) < 30, axis=-1).sum()
