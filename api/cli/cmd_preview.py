"""``modur preview PLAN``: the step table, an offline HTML animation, PNG frames."""

from __future__ import annotations

import argparse
from pathlib import Path
from typing import Any

from api.cli._plans import console, print_report, read_plan
from api.cli.cmd_replay import add_replay_flags, replay_from_args
from api.preview import render_html, write_png_frames
from kinematics.replay.preview_frames import plan_frames
from kinematics.replay.report import ReplayReport
from topology.errors import InputError
from topology.plan import PlanDocument

__all__ = ["register", "run", "write_preview"]


def register(sub: Any) -> None:
    parser = sub.add_parser(
        "preview",
        help="show a plan: step table, offline HTML animation, PNG frames",
        description="Replay PLAN, print its steps as a table and write a standalone HTML "
        "animation (works offline: drag to orbit, play, time slider; open FILE.html#t=5 "
        "to show t = 5 s). Exit 0 when the plan is valid, 1 when it is violated (the "
        "preview is written either way), 2 when it cannot be read.",
    )
    parser.add_argument("plan", metavar="PLAN", help="plan document (JSON)")
    parser.add_argument(
        "-o", "--output", metavar="FILE.html", help="HTML file (default: PLAN with .html)"
    )
    parser.add_argument("--png", metavar="DIR", help="also write PNG frames into DIR")
    parser.add_argument(
        "--png-frames", type=int, default=12, metavar="N", help="PNG frames (default 12)"
    )
    parser.add_argument(
        "--fps", type=float, default=20.0, help="animation frames per second (default 20)"
    )
    parser.add_argument(
        "--mcap",
        metavar="FILE.mcap",
        help="also write the plan as an MCAP recording (the topics of an execution's; "
        "docs/recordings.md)",
    )
    add_replay_flags(parser)
    parser.set_defaults(func=run)


def write_preview(
    plan: PlanDocument,
    report: ReplayReport,
    html_path: Path,
    *,
    fps: float = 20.0,
    png_dir: Path | None = None,
    png_frames: int = 12,
    title: str = "MODUR plan preview",
) -> list[Path]:
    """Write the HTML preview (and PNG frames); the paths written."""
    if not fps > 0 or png_frames < 1:
        raise InputError("--fps must be > 0 and --png-frames at least 1")
    frames = plan_frames(report, fps=fps)
    html_path.parent.mkdir(parents=True, exist_ok=True)
    data = frames.to_json(report)
    data["kinds"] = [step.kind for step in plan.steps]
    html_path.write_text(render_html(data, title=title), encoding="utf-8")
    written = [html_path]
    if png_dir is not None:
        kinds = tuple(step.kind for step in plan.steps)
        written += write_png_frames(frames, png_dir, count=png_frames, kinds=kinds)
    return written


def _export_mcap(plan: PlanDocument, report: ReplayReport, path: Path, fps: float) -> Path:
    from api.recording.plan_export import export_plan

    if path.suffix != ".mcap":
        raise InputError(f"--mcap: {path} must end in .mcap")
    try:
        return export_plan(plan, report, path, fps=fps)
    except OSError as exc:
        raise InputError(f"--mcap: cannot write {path}: {exc}") from exc


def run(args: argparse.Namespace) -> int:
    plan = read_plan(args.plan)
    report = replay_from_args(plan, args)
    html_out = Path(args.output) if args.output else Path(args.plan).with_suffix(".html")
    try:
        written = write_preview(
            plan,
            report,
            html_out,
            fps=args.fps,
            png_dir=Path(args.png) if args.png else None,
            png_frames=args.png_frames,
            title=f"MODUR preview: {Path(args.plan).name}",
        )
    except OSError as exc:
        raise InputError(f"cannot write the preview: {exc}") from exc
    if args.mcap:
        written.append(_export_mcap(plan, report, Path(args.mcap), args.fps))
    out = console()
    print_report(out, plan, report, title=f"plan {args.plan}")
    verdict = "[green]valid[/green]" if report.ok else "[red]violated[/red]"
    out.print(f"plan {verdict}; preview: {written[0]}", soft_wrap=True)
    pngs = [p for p in written[1:] if p.suffix == ".png"]
    if pngs:
        out.print(f"{len(pngs)} PNG frames in {args.png}", soft_wrap=True)
    if args.mcap:
        out.print(f"recording: {written[-1]}", soft_wrap=True)
    return 0 if report.ok else 1
