"""Render a replayed plan: one self-contained HTML file (inline script and style, no
network fetches, a small canvas 3-D renderer with orbit, play and a time slider), and
PNG frames drawn with matplotlib's Agg backend."""

from __future__ import annotations

import json
from importlib import resources
from pathlib import Path
from typing import Any

import numpy as np

from kinematics.constants import SLG_PAIRS, TABLE_I
from kinematics.replay.preview_frames import PlanFrames

__all__ = ["render_html", "write_png_frames"]

_PLACEHOLDER = "/*__PLAN_DATA__*/"
_COLOURS = ("#d7263d", "#1b998b", "#2e86de", "#f4a259")


def render_html(frames_json: dict[str, Any], *, title: str = "MODUR plan preview") -> str:
    """The preview page with ``frames_json`` (:meth:`PlanFrames.to_json`) embedded."""
    template = resources.files("api.preview").joinpath("template.html").read_text("utf-8")
    payload = json.dumps(frames_json, allow_nan=False, separators=(",", ":"))
    # inside <script> a "</" could end the element early; JSON allows "<\/" for it
    payload = payload.replace("</", "<\\/")
    page = template.replace(_PLACEHOLDER, payload, 1)
    return page.replace("<title>MODUR plan preview</title>", f"<title>{_escape(title)}</title>", 1)


def _escape(text: str) -> str:
    return text.replace("&", "&amp;").replace("<", "&lt;").replace(">", "&gt;")


def _arc(c: np.ndarray, a: np.ndarray, b: np.ndarray, radius: float, n: int = 12) -> np.ndarray:
    u, v = (a - c) / np.linalg.norm(a - c), (b - c) / np.linalg.norm(b - c)
    w = float(np.arccos(np.clip(u @ v, -1.0, 1.0)))
    s = np.linspace(0.0, 1.0, n)[:, None]
    if w < 1e-6:
        p = (1 - s) * u + s * v
    else:
        p = (np.sin((1 - s) * w) * u + np.sin(s * w) * v) / np.sin(w)
    p /= np.linalg.norm(p, axis=-1, keepdims=True)
    return c + radius * p


def write_png_frames(
    frames: PlanFrames, directory: Path, *, count: int = 12, L_mm: float = TABLE_I.L_mm
) -> list[Path]:
    """Write ``count`` frames evenly spaced over the plan as PNG files; their paths."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    directory.mkdir(parents=True, exist_ok=True)
    total = len(frames.times_s)
    picks = np.unique(np.linspace(0, total - 1, max(1, min(count, total))).round().astype(int))
    centres = frames.centres_mm[np.isfinite(frames.centres_mm[..., 0])]
    lo, hi = centres.min(axis=0) - 1.5 * L_mm, centres.max(axis=0) + 1.5 * L_mm
    span = float(np.max(hi - lo)) / 2
    mid = (lo + hi) / 2
    paths: list[Path] = []
    for k in picks:
        fig = plt.figure(figsize=(6.4, 4.8), dpi=100)
        ax = fig.add_subplot(projection="3d")
        for m, module_id in enumerate(frames.module_ids):
            c, p = frames.centres_mm[k, m], frames.connectors_mm[k, m]
            if not np.isfinite(c).all():
                continue
            for i, j in SLG_PAIRS:
                arc = _arc(c, p[i], p[j], 0.9 * L_mm)
                ax.plot(arc[:, 0], arc[:, 1], arc[:, 2], color="#59606e", linewidth=1.5)
            ax.scatter(p[:, 0], p[:, 1], p[:, 2], c=list(_COLOURS), s=30, depthshade=False)
            ax.text(c[0], c[1], c[2], module_id, fontsize=8)
        ax.set_xlim(mid[0] - span, mid[0] + span)
        ax.set_ylim(mid[1] - span, mid[1] + span)
        ax.set_zlim(max(0.0, mid[2] - span), max(0.0, mid[2] - span) + 2 * span)
        ax.set_xlabel("x (mm)")
        ax.set_ylabel("y (mm)")
        ax.set_zlabel("z (mm)")
        ax.set_title(f"t = {frames.times_s[k]:.2f} s, step {frames.steps[k]}")
        path = directory / f"frame_{len(paths):03d}.png"
        fig.savefig(path)
        plt.close(fig)
        paths.append(path)
    return paths
