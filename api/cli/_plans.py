"""Reading plan documents at the command line, and the rich step table."""

from __future__ import annotations

import json
import sys
from pathlib import Path

from pydantic import ValidationError
from rich.console import Console
from rich.table import Table
from rich.text import Text

from api.cli._common import read_json_text
from kinematics.replay.margins import StepMargins
from kinematics.replay.report import ReplayReport, Violation
from topology.errors import InputError
from topology.plan import ConnectionChange, PlanDocument
from topology.units import rad_to_deg

__all__ = ["console", "print_report", "read_plan", "step_table", "write_plan"]


def console() -> Console:
    """A console for tables: the terminal's width, or 140 columns into a pipe or file."""
    return Console(highlight=False, width=None if sys.stdout.isatty() else 140)


def print_report(out: Console, plan: PlanDocument, report: ReplayReport, *, title: str) -> None:
    """The step table, then every violation in full."""
    out.print(step_table(plan, report, title=title))
    found: list[tuple[str, Violation | None]] = [("start", report.start.violation)]
    found += [(f"step {s.index}", s.violation) for s in report.steps]
    found.append(("goal", report.goal.violation))
    for label, violation in found:
        if violation is not None:
            out.print(Text(f"{label}: {violation.summary()}", style="red"), soft_wrap=True)


def read_plan(path: str) -> PlanDocument:
    """Read and validate a plan file.

    Raises:
        InputError: the file cannot be read, is not JSON, or does not match the plan
            schema (every problem with its JSON path).
    """
    try:
        text = Path(path).read_text(encoding="utf-8")
    except (OSError, UnicodeDecodeError) as exc:
        raise InputError(f"{path}: cannot read the plan ({exc})") from exc
    data = read_json_text(text, where=path)
    try:
        return PlanDocument.model_validate(data)
    except ValidationError as exc:
        lines = []
        for e in exc.errors():
            where = "$" + "".join(f"[{p}]" if isinstance(p, int) else f".{p}" for p in e["loc"])
            lines.append(f"{where}: {e['msg']}")
        raise InputError(f"{path}: not a plan document:\n  " + "\n  ".join(lines)) from exc


def _change(change: ConnectionChange | None) -> str:
    if change is None:
        return ""
    (m1, m2), (c1, c2) = change.modules, change.connectors
    return f"{m1}.{c1}-{m2}.{c2} @{change.deflection_deg}"


def step_table(plan: PlanDocument, report: ReplayReport, *, title: str = "") -> Table:
    """One row per plan step: times, what moves (from the waypoints), connector
    changes, samples checked, the margins (nearest bodies and which pair, edge range
    and clearance, peak SLG rate against its limit) and the replay's verdict."""
    table = Table(title=title or None, show_lines=False)
    for name, justify in (
        ("#", "right"),
        ("kind", "left"),
        ("t (s)", "right"),
        ("moves", "left"),
        ("connect", "left"),
        ("release", "left"),
        ("samples", "right"),
        ("gap mm", "left"),
        ("edge deg", "right"),
        ("clear deg", "right"),
        ("rate deg/s", "right"),
        ("replay", "left"),
    ):
        wrap = name not in ("gap mm", "edge deg", "clear deg", "rate deg/s")
        table.add_column(name, justify=justify, no_wrap=not wrap)  # type: ignore[arg-type]
    for step, result in zip(plan.steps, report.steps, strict=True):
        moving = sorted({m for w in step.waypoints for m in w.slg_deg})
        verdict = (
            Text("ok", style="green")
            if result.violation is None
            else Text(result.violation.constraint, style="red")
        )
        table.add_row(
            str(result.index),
            step.kind,
            f"{result.t_start_s:.2f}-{result.t_end_s:.2f}",
            ", ".join(moving),
            _change(step.connect),
            _change(step.release),
            str(result.samples),
            *_margin_cells(result.margins),
            verdict,
        )
    return table


def _margin_cells(margins: StepMargins | None) -> tuple[str, str, str, str]:
    """The smallest body gap (which pair), edge and clearance margins, peak rate/limit."""
    if margins is None:
        return "", "", "", ""
    bodies = ""
    if margins.bodies is not None:
        b = margins.bodies
        bodies = f"{b.value:.1f} {b.module}/{b.other}"
    angles = []
    for name in ("edge_range", "clearance"):
        m = margins.constraint(name)
        # + 0.0: a margin of -0.001 deg reads 0.00, not -0.00
        angles.append("" if m is None else f"{round(rad_to_deg(m.value), 2) + 0.0:.2f} {m.module}")
    rate = ""
    r = margins.slg_rate
    if r is not None and r.limit is not None:
        rate = f"{rad_to_deg(r.value):.1f}/{rad_to_deg(r.limit):.0f}"
    return bodies, angles[0], angles[1], rate


def write_plan(path: str, document: PlanDocument) -> None:
    """Write a plan document as JSON.

    Raises:
        InputError: the file cannot be written.
    """
    text = json.dumps(document.model_dump(mode="json"), indent=1, allow_nan=False) + "\n"
    try:
        Path(path).write_text(text, encoding="utf-8")
    except OSError as exc:
        raise InputError(f"plan {path}: cannot write ({exc.strerror or exc})") from exc
