"""PNG frames of ``modur preview --png``: true proportions, the start labelled, a
legend, connections and docks. Read from the figures' axes, not from pixels."""

from __future__ import annotations

import json
from pathlib import Path

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt
import numpy as np
import pytest
from matplotlib.figure import Figure
from mpl_toolkits.mplot3d.axes3d import Axes3D  # type: ignore[import-untyped]

from api.preview import frame_figure, write_png_frames
from kinematics.constants import TABLE_I
from kinematics.replay.preview_frames import PlanFrames, plan_frames
from tests.test_replay import golden, run


@pytest.fixture(scope="module")
def frames() -> PlanFrames:
    return plan_frames(run(golden()), fps=2.0)


def _axes(fig: Figure) -> Axes3D:
    (ax,) = fig.axes
    assert isinstance(ax, Axes3D)
    return ax


@pytest.mark.parametrize("k", [0, -1])
def test_box_keeps_true_proportions_and_holds_every_body(frames: PlanFrames, k: int) -> None:
    fig = frame_figure(frames, k % len(frames.times_s))
    try:
        ax = _axes(fig)
        spans = np.array([np.ptp(ax.get_xlim()), np.ptp(ax.get_ylim()), np.ptp(ax.get_zlim())])
        box = np.asarray(ax.get_box_aspect())
        # a mm is as long on every axis: the box's sides are in the ratios of the spans
        np.testing.assert_allclose(box / box[0], spans / spans[0], rtol=1e-9)
        # the paper's arrangement is longer than high: not matplotlib's default 4:4:3 cube
        assert not np.allclose(box / box[0], [1.0, 1.0, 0.75])
        centres = frames.centres_mm.reshape(-1, 3)
        lo = np.array([ax.get_xlim()[0], ax.get_ylim()[0], ax.get_zlim()[0]])
        hi = np.array([ax.get_xlim()[1], ax.get_ylim()[1], ax.get_zlim()[1]])
        L = TABLE_I.L_mm
        assert np.all(centres - L >= lo - 1e-6) and np.all(centres + L <= hi + 1e-6)
        assert lo[2] == pytest.approx(0.0)  # the base plane is the floor of the box
    finally:
        plt.close(fig)


def test_start_is_labelled_start_and_steps_by_index_and_kind(frames: PlanFrames) -> None:
    first = frame_figure(frames, 0, kinds=("transition",))
    last = frame_figure(frames, len(frames.times_s) - 1, kinds=("transition",))
    try:
        assert frames.steps[0] == -1
        assert _axes(first).get_title() == "t = 0.00 s, start"
        assert "step -1" not in _axes(first).get_title()
        assert "step 0 (transition)" in _axes(last).get_title()
    finally:
        plt.close(first)
        plt.close(last)


def test_legend_connections_and_docks_are_drawn(frames: PlanFrames) -> None:
    fig = frame_figure(frames, 0)
    try:
        ax = _axes(fig)
        legend = ax.get_legend()
        assert legend is not None
        labels = [t.get_text() for t in legend.get_texts()]
        assert labels[:4] == ["connector A", "connector B", "connector C", "connector D"]
        assert {"SLG band", "locked", "released", "dock"} <= set(labels)
        gids = [c.get_gid() for c in ax.collections]
        topo = frames.topologies[frames.topology_index[0]]
        # the start: every connection locked (two docks and two module-module ones)
        assert gids.count("connection-locked") == len(topo.connections) == 4
        assert gids.count("dock") == len(topo.docks) == 2
        texts = {t.get_text() for t in ax.texts}
        assert {d.id for d in topo.docks} | set(frames.module_ids) <= texts
    finally:
        plt.close(fig)


def test_released_connection_is_drawn_until_its_faces_part(frames: PlanFrames) -> None:
    released = [k for k, p in enumerate(frames.phases) if p == "release"]
    assert released, "the paper's transition releases M_P.C-M_C.D"
    fig = frame_figure(frames, released[-1])
    try:
        gids = [c.get_gid() for c in _axes(fig).collections]
        assert gids.count("connection-released") == 1
    finally:
        plt.close(fig)


def test_write_png_frames_writes_pngs(frames: PlanFrames, tmp_path: Path) -> None:
    paths = write_png_frames(frames, tmp_path, count=2, kinds=("transition",))
    assert [p.name for p in paths] == ["frame_000.png", "frame_001.png"]
    assert all(p.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n" for p in paths)
    json.dumps([str(p) for p in paths])
