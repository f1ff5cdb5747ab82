"""``modur report``: how an execution tracked its plan, as PNG plots and a summary.

The source is a recording (``.mcap``, :mod:`api.recording.reader`) or a journal: a
JSON list of entries, JSON lines (``modur execute --journal``), or an execution
resource (``GET /executions/{id}``, its ``journal``). A recording holds every poll;
a journal only the measured angles at the start check and at the end of each motion,
which are compared with the plan's waypoints when the plan is given.

Tracking error: measured minus planned angle, at the times both are known. The
summary gives per module and SLG its RMSE and peak (deg), the RMSE against the
commanded setpoint where the recording has one, and the time spent in each phase,
from the journal: the time up to an entry counts for what that entry completes
(``motion_done``: motion, ``connected``/``locked``: locking, ``released``:
releasing, ``start_checked``: start check; any other kind: other).
"""

from __future__ import annotations

import json
import math
from dataclasses import dataclass, field
from itertools import pairwise
from pathlib import Path
from typing import Any

import numpy as np
from matplotlib.backends.backend_agg import FigureCanvasAgg
from matplotlib.figure import Figure

from api.recording.reader import AngleSeries, read_recording
from kinematics.constants import SLG_NAMES
from topology.errors import InputError
from topology.plan import PlanDocument

__all__ = ["RunData", "load_run", "phase_times", "summarize", "write_report"]

_PHASE_OF = {
    "start_checked": "start check",
    "motion_done": "motion",
    "connected": "locking",
    "locked": "locking",
    "released": "releasing",
}
_TIME_MATCH_S = 1e-6


@dataclass
class RunData:
    """Angle series per module and kind, and the journal."""

    source: str
    kind: str
    angles: dict[str, dict[str, AngleSeries]] = field(default_factory=dict)
    journal: list[dict[str, Any]] = field(default_factory=list)


def load_run(path: Path, plan: PlanDocument | None = None) -> RunData:
    """A recording or a journal file; ``plan`` adds planned angles to a journal's.

    Raises:
        InputError: the file cannot be read, or is neither.
    """
    if path.suffix == ".mcap":
        rec = read_recording(path)
        return RunData(path.name, rec.kind, rec.angles, rec.journal)
    try:
        text = path.read_text(encoding="utf-8")
    except OSError as exc:
        raise InputError(f"cannot read {path}: {exc}") from exc
    journal = _journal(text, path)
    return RunData(path.name, "journal", _journal_angles(journal, plan), journal)


def _journal(text: str, path: Path) -> list[dict[str, Any]]:
    try:
        data: Any = json.loads(text)
    except json.JSONDecodeError:
        try:
            data = [json.loads(line) for line in text.splitlines() if line.strip()]
        except json.JSONDecodeError as exc:
            raise InputError(f"{path}: line {exc.lineno}: not JSON: {exc.msg}") from exc
    if isinstance(data, dict):
        data = data.get("journal")
    if not isinstance(data, list) or not all(
        isinstance(e, dict) and "event" in e and "t_s" in e for e in data
    ):
        raise InputError(
            f"{path}: neither a recording nor a journal (a list of entries with 'event' and "
            "'t_s', or an execution with a 'journal')"
        )
    return data


def _journal_angles(
    journal: list[dict[str, Any]], plan: PlanDocument | None
) -> dict[str, dict[str, AngleSeries]]:
    rows: dict[tuple[str, str], list[tuple[float, list[float], int]]] = {}
    state: dict[str, list[float]] = {}
    if plan is not None:
        state = {m["id"]: list(m["slg_deg"]) for m in plan.start.get("modules", [])}
    for e in journal:
        measured = e.get("slg_deg")
        if not isinstance(measured, dict):
            continue
        step = e.get("step")
        if plan is not None and isinstance(step, int) and 0 <= step < len(plan.steps):
            state.update(plan.steps[step].waypoints[-1].slg_deg)
        for mid, angles in measured.items():
            values = [math.nan if a is None else float(a) for a in angles]
            index = -1 if step is None else int(step)
            rows.setdefault((mid, "measured"), []).append((float(e["t_s"]), values, index))
            if mid in state:
                rows.setdefault((mid, "planned"), []).append((float(e["t_s"]), state[mid], index))
    out: dict[str, dict[str, AngleSeries]] = {}
    for (mid, kind), samples in rows.items():
        out.setdefault(mid, {})[kind] = AngleSeries(
            np.array([s[0] for s in samples]),
            np.array([s[1] for s in samples], dtype=float).reshape(-1, 6),
            np.array([s[2] for s in samples], dtype=np.int64),
        )
    return out


def phase_times(journal: list[dict[str, Any]]) -> dict[str, float]:
    """Seconds per phase (see the module's doc)."""
    out: dict[str, float] = {}
    for before, entry in pairwise(journal):
        phase = _PHASE_OF.get(str(entry.get("event")), "other")
        out[phase] = out.get(phase, 0.0) + float(entry["t_s"]) - float(before["t_s"])
    return {k: round(v, 4) for k, v in sorted(out.items())}


def _paired(a: AngleSeries, b: AngleSeries) -> tuple[np.ndarray, np.ndarray]:
    """Times and a - b at the samples both series have."""
    if b.t_s.size == 0:
        return np.zeros(0), np.zeros((0, 6))
    ia = np.clip(np.searchsorted(b.t_s, a.t_s - _TIME_MATCH_S), 0, b.t_s.size - 1)
    same = np.abs(b.t_s[ia] - a.t_s) <= _TIME_MATCH_S
    return a.t_s[same], a.deg[same] - b.deg[ia[same]]


def _stats(errors: np.ndarray) -> tuple[float | None, float | None, int]:
    finite = errors[np.isfinite(errors)]
    if finite.size == 0:
        return None, None, 0
    return float(np.sqrt(np.mean(finite**2))), float(np.max(np.abs(finite))), int(finite.size)


def summarize(run: RunData) -> dict[str, Any]:
    """The summary table as JSON-ready data (degrees, seconds)."""
    modules: dict[str, Any] = {}
    for mid, kinds in sorted(run.angles.items()):
        measured, planned = kinds.get("measured"), kinds.get("planned")
        commanded = kinds.get("commanded")
        if measured is None or planned is None:
            continue
        t, err = _paired(measured, planned)
        setpoint = _paired(measured, commanded)[1] if commanded is not None else None
        row: dict[str, Any] = {}
        for j, name in enumerate(SLG_NAMES):
            rmse, peak, n = _stats(err[:, j])
            at = None
            if n:
                k = int(np.nanargmax(np.where(np.isfinite(err[:, j]), np.abs(err[:, j]), -1)))
                at = round(float(t[k]), 4)
            cell = {"rmse_deg": _r(rmse), "peak_deg": _r(peak), "peak_t_s": at, "samples": n}
            if setpoint is not None:
                cell["setpoint_rmse_deg"] = _r(_stats(setpoint[:, j])[0])
            row[name] = cell
        modules[mid] = row
    finished = next((e for e in reversed(run.journal) if e.get("event") == "finished"), None)
    times = [float(e["t_s"]) for e in run.journal]
    return {
        "source": run.source,
        "kind": run.kind,
        "status": None if finished is None else finished.get("status"),
        "duration_s": round(max(times), 4) if times else None,
        "modules": modules,
        "phases_s": phase_times(run.journal),
    }


def _r(x: float | None) -> float | None:
    return None if x is None else round(x, 4)


def _markdown(summary: dict[str, Any], figures: dict[str, str]) -> str:
    lines = [f"# Execution report: {Path(summary['source']).name}", ""]
    lines.append(f"Status: {summary['status'] or 'unknown'}; duration {summary['duration_s']} s.")
    lines += ["", "Tracking error (measured - planned), deg:", ""]
    lines += ["| module | SLG | RMSE | peak | at (s) | RMSE to setpoint | samples |"]
    lines += ["|---|---|---|---|---|---|---|"]
    for mid, row in summary["modules"].items():
        for name, c in row.items():
            lines.append(
                f"| {mid} | {name} | {_cell(c['rmse_deg'])} | {_cell(c['peak_deg'])} | "
                f"{_cell(c['peak_t_s'])} | {_cell(c.get('setpoint_rmse_deg'))} | {c['samples']} |"
            )
    lines += ["", "Time in each phase:", "", "| phase | s |", "|---|---|"]
    lines += [f"| {p} | {s:.2f} |" for p, s in summary["phases_s"].items()]
    if figures:
        lines += ["", *[f"![{mid}]({name})" for mid, name in figures.items()]]
    return "\n".join(lines) + "\n"


def _cell(x: Any) -> str:
    return "-" if x is None else f"{x:.3f}" if isinstance(x, float) else str(x)


def _figure(mid: str, kinds: dict[str, AngleSeries], path: Path) -> None:
    fig = Figure(figsize=(11, 13), dpi=80, layout="constrained")
    FigureCanvasAgg(fig)
    axes = fig.subplots(6, 2, sharex=True, gridspec_kw={"width_ratios": (3, 2)})
    styles = {
        "planned": ("k", "--"),
        "commanded": ("tab:orange", "-"),
        "measured": ("tab:blue", "-"),
    }
    measured, planned = kinds.get("measured"), kinds.get("planned")
    paired = _paired(measured, planned) if measured is not None and planned is not None else None
    for j, name in enumerate(SLG_NAMES):
        ax, ax_err = axes[j]
        for kind, (colour, line) in styles.items():
            series = kinds.get(kind)
            if series is None or series.t_s.size == 0:
                continue
            marker = "o" if series.t_s.size < 20 else None
            ax.plot(series.t_s, series.deg[:, j], line, color=colour, label=kind, marker=marker,
                    drawstyle="steps-post" if kind == "commanded" else "default")  # fmt: skip
        ax.set_ylabel(f"SLG_{name} (deg)")
        if paired is not None and paired[0].size:
            few = paired[0].size < 20
            ax_err.plot(paired[0], paired[1][:, j], color="tab:red", marker="." if few else None)
        ax_err.axhline(0.0, color="0.6", linewidth=0.8)
        ax_err.set_ylabel("measured - planned (deg)")
    axes[0][0].legend(loc="best", fontsize="small")
    axes[0][0].set_title(f"{mid}: planned, commanded and measured angles")
    axes[0][1].set_title("tracking error")
    axes[-1][0].set_xlabel("time (s)")
    axes[-1][1].set_xlabel("time (s)")
    fig.savefig(path)


def write_report(run: RunData, out_dir: Path) -> dict[str, Any]:
    """Write ``summary.json``, ``summary.md`` and one PNG per module into ``out_dir``;
    returns the summary (with ``figures``: module -> file name).

    Raises:
        InputError: ``out_dir`` cannot be written.
    """
    summary = summarize(run)
    try:
        out_dir.mkdir(parents=True, exist_ok=True)
        figures: dict[str, str] = {}
        for mid, kinds in sorted(run.angles.items()):
            name = f"{mid}.png"
            _figure(mid, kinds, out_dir / name)
            figures[mid] = name
        summary["figures"] = figures
        (out_dir / "summary.json").write_text(json.dumps(summary, indent=2) + "\n")
        (out_dir / "summary.md").write_text(_markdown(summary, figures))
    except OSError as exc:
        raise InputError(f"cannot write the report into {out_dir}: {exc}") from exc
    return summary
