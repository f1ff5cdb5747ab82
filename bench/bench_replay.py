"""Speed of the plan replay simulator and the preview (medians of several runs).

    .venv/bin/python bench/bench_replay.py [--runs 7]

Plans: the hand-built golden plan of the paper's transition (tests/data) and the
planner's plan of the same experiment (planned once, not timed). Prints, per plan, the
median CPU and wall time of a replay, the samples checked per second, the same at half
the step (twice the samples: the ratio shows the cost is per sample), and the frames
and HTML of a preview.
"""

from __future__ import annotations

import argparse
import json
import math
import platform
import statistics
import time
from collections.abc import Callable
from pathlib import Path
from typing import Any

from api.preview import render_html
from kinematics.replay import DEFAULT_MAX_STEP_RAD, replay
from kinematics.replay.preview_frames import plan_frames
from topology.convert import parse_configuration
from topology.plan import PlanDocument

ROOT = Path(__file__).resolve().parents[1]


def _median(fn: Callable[[], Any], runs: int) -> tuple[float, float, Any]:
    cpu, wall, out = [], [], None
    for _ in range(runs):
        c0, w0 = time.process_time(), time.perf_counter()
        out = fn()
        cpu.append(time.process_time() - c0)
        wall.append(time.perf_counter() - w0)
    return statistics.median(cpu), statistics.median(wall), out


def _plans() -> dict[str, PlanDocument]:
    golden = json.loads((ROOT / "tests/data/paper_transition_plan.json").read_text())
    from planner import ALL_MODULES, PlanOptions, plan

    example = ROOT / "examples/paper_transition"
    start = parse_configuration((example / "start.json").read_text())
    goal = parse_configuration((example / "goal.json").read_text())
    planned = plan(start, goal, PlanOptions(seed=0, goal_joint_states=ALL_MODULES))
    return {"golden (hand-built)": PlanDocument.model_validate(golden), "planner's": planned}


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__)
    parser.add_argument("--runs", type=int, default=7)
    args = parser.parse_args()
    print(f"python {platform.python_version()}, {platform.processor() or platform.machine()}")
    for name, doc in _plans().items():
        replay(doc)  # warm up (numba caches, imports)
        cpu, wall, report = _median(lambda d=doc: replay(d), args.runs)
        samples = sum(s.samples for s in report.steps)
        fine_step = DEFAULT_MAX_STEP_RAD / 2
        cpu2, wall2, fine = _median(lambda d=doc, h=fine_step: replay(d, max_step_rad=h), args.runs)
        samples2 = sum(s.samples for s in fine.steps)
        fcpu, _, frames = _median(lambda r=report: plan_frames(r), args.runs)
        hcpu, _, page = _median(lambda f=frames, r=report: render_html(f.to_json(r)), args.runs)
        print(
            f"\n{name} plan: {len(doc.steps)} steps, {report.duration_s:.2f} s of motion, "
            f"ok={report.ok}"
        )
        print(
            f"  replay at {math.degrees(DEFAULT_MAX_STEP_RAD):g} deg: {samples} samples, "
            f"CPU {cpu * 1e3:.0f} ms, wall {wall * 1e3:.0f} ms, {samples / cpu:.0f} samples/s"
        )
        print(
            f"  replay at {math.degrees(fine_step):g} deg: {samples2} samples, "
            f"CPU {cpu2 * 1e3:.0f} ms ({cpu2 / cpu:.2f}x), wall {wall2 * 1e3:.0f} ms, "
            f"{samples2 / cpu2:.0f} samples/s"
        )
        print(
            f"  preview: {len(frames.times_s)} frames in CPU {fcpu * 1e3:.0f} ms, HTML "
            f"{len(page) / 1024:.0f} KiB in {hcpu * 1e3:.0f} ms"
        )


if __name__ == "__main__":
    main()
