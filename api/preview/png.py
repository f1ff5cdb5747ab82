"""PNG frames of a replayed plan, drawn with matplotlib's Agg backend.

Every frame keeps true proportions: the axes span the data (every module's body and
every dock, with room around it) and the 3-D box takes the ratios of those spans
(``set_box_aspect``), so a millimetre is as long along z as along x. Frames show the
SLG bands, the connector faces coloured A-D, the connections (locked solid, released
dashed) and the docks, with a legend; the first is labelled "start".
"""

from __future__ import annotations

from pathlib import Path
from typing import TYPE_CHECKING, Any, Final

import numpy as np

from kinematics.constants import SLG_PAIRS, TABLE_I
from kinematics.replay.preview_frames import PlanFrames

if TYPE_CHECKING:
    from matplotlib.figure import Figure

__all__ = ["frame_figure", "write_png_frames"]

COLOURS: Final = ("#d7263d", "#1b998b", "#2e86de", "#f4a259")
_BAND = "#59606e"
_LOCKED, _RELEASED, _DOCK = "#111111", "#999999", "#6b4f2a"
_TOUCH_MM: Final = 3.0
"""A released connection is drawn while its faces are this close (as in the HTML page)."""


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


def _limits(frames: PlanFrames, L_mm: float) -> tuple[np.ndarray, np.ndarray]:
    """Axis limits (lo, hi) holding every body and dock of every frame, and z = 0."""
    centres = frames.centres_mm[np.isfinite(frames.centres_mm[..., 0])].reshape(-1, 3)
    docks = [np.array([d.position_mm for d in t.docks]) for t in frames.topologies if t.docks]
    pts = np.concatenate([centres, *docks])
    lo, hi = pts.min(axis=0) - 1.2 * L_mm, pts.max(axis=0) + 1.2 * L_mm
    # down to the base plane, not below it unless a body or dock reaches under it
    lowest = min(float(centres[:, 2].min()) - L_mm, float(pts[:, 2].min()))
    lo[2] = max(lo[2], min(0.0, lowest))
    return lo, hi


def _pyplot() -> Any:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    return plt


def frame_figure(
    frames: PlanFrames, k: int, *, L_mm: float = TABLE_I.L_mm, kinds: tuple[str, ...] = ()
) -> Figure:
    """The figure of frame ``k`` (Agg; the caller saves and closes it)."""
    plt = _pyplot()
    from matplotlib.lines import Line2D

    lo, hi = _limits(frames, L_mm)
    fig = plt.figure(figsize=(6.4, 4.8), dpi=100)
    ax = fig.add_subplot(projection="3d")
    index = {m: i for i, m in enumerate(frames.module_ids)}
    for m, module_id in enumerate(frames.module_ids):
        c, p = frames.centres_mm[k, m], frames.connectors_mm[k, m]
        if not np.isfinite(c).all():
            continue
        for i, j in SLG_PAIRS:
            arc = _arc(c, p[i], p[j], 0.9 * L_mm)
            ax.plot(arc[:, 0], arc[:, 1], arc[:, 2], color=_BAND, linewidth=1.5)
        ax.scatter(p[:, 0], p[:, 1], p[:, 2], c=list(COLOURS), s=30, depthshade=False)
        ax.text(c[0], c[1], c[2], module_id, fontsize=8)
    topo = frames.topologies[frames.topology_index[k]]
    docks = {d.id: np.asarray(d.position_mm, dtype=float) for d in topo.docks}
    for conn in topo.connections:
        ends = []
        for port in conn.ports:
            if port.connector is None:
                ends.append(docks[port.node])
            else:
                ends.append(frames.connectors_mm[k, index[port.node], "ABCD".index(port.connector)])
        a, b = ends
        if not (np.isfinite(a).all() and np.isfinite(b).all()):
            continue
        if not conn.locked and np.linalg.norm(a - b) > _TOUCH_MM:
            continue  # a released connection whose faces have parted is gone
        mid = (a + b) / 2
        ax.scatter(
            [mid[0]],
            [mid[1]],
            [mid[2]],
            s=140,
            facecolors="none",
            edgecolors=_LOCKED if conn.locked else _RELEASED,
            linewidths=2.0,
            linestyle="-" if conn.locked else "--",
            depthshade=False,
            gid="connection-locked" if conn.locked else "connection-released",
        )
    for dock_id, pos in docks.items():
        ax.scatter([pos[0]], [pos[1]], [pos[2]], marker="s", s=60, c=_DOCK, gid="dock")
        ax.text(pos[0], pos[1], pos[2] - 0.25 * L_mm, dock_id, fontsize=7, color=_DOCK)
    ax.set_xlim(lo[0], hi[0])
    ax.set_ylim(lo[1], hi[1])
    ax.set_zlim(lo[2], hi[2])
    ax.set_box_aspect(tuple(hi - lo))  # true proportions: equal mm on every axis
    ax.set_xlabel("x (mm)")
    ax.set_ylabel("y (mm)")
    ax.set_zlabel("z (mm)")
    step = frames.steps[k]
    what = (
        "start" if step < 0 else f"step {step}" + (f" ({kinds[step]})" if step < len(kinds) else "")
    )
    phase = frames.phases[k]
    if phase in ("connect", "release"):
        what += f": {phase}ing"
    ax.set_title(f"t = {frames.times_s[k]:.2f} s, {what}")
    handles = [
        Line2D([], [], color=COLOURS[i], marker="o", linestyle="", label=f"connector {c}")
        for i, c in enumerate("ABCD")
    ]
    handles += [
        Line2D([], [], color=_BAND, label="SLG band"),
        Line2D([], [], color=_LOCKED, marker="o", mfc="none", linestyle="", label="locked"),
        Line2D([], [], color=_RELEASED, marker="o", mfc="none", linestyle="", label="released"),
        Line2D([], [], color=_DOCK, marker="s", linestyle="", label="dock"),
    ]
    ax.legend(handles=handles, loc="upper left", fontsize=7, framealpha=0.8)
    return fig


def write_png_frames(
    frames: PlanFrames,
    directory: Path,
    *,
    count: int = 12,
    L_mm: float = TABLE_I.L_mm,
    kinds: tuple[str, ...] = (),
) -> list[Path]:
    """Write ``count`` frames evenly spaced over the plan as PNG files; their paths.

    ``kinds``: the plan steps' kinds, for the titles.
    """
    plt = _pyplot()
    directory.mkdir(parents=True, exist_ok=True)
    total = len(frames.times_s)
    picks = np.unique(np.linspace(0, total - 1, max(1, min(count, total))).round().astype(int))
    paths: list[Path] = []
    for k in picks:
        fig = frame_figure(frames, int(k), L_mm=L_mm, kinds=kinds)
        path = directory / f"frame_{len(paths):03d}.png"
        fig.savefig(path)
        plt.close(fig)
        paths.append(path)
    return paths
