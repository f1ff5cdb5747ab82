"""Animation frames of a replayed plan: world positions of every module and connector.

Pure computation for the preview (``modur preview``): from a :class:`ReplayReport`'s
trace, frames evenly spaced in time, each holding module centres and connector face
centres in the world (mm), and which connections exist (locked or released). The
renderer draws SLG bands itself from those points (great-circle arcs about the centre).

>>> frames = plan_frames(report, fps=10.0)            # doctest: +SKIP
>>> frames.centres_mm.shape                           # doctest: +SKIP
(85, 3, 3)
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Any

import numpy as np

from kinematics._types import FloatArray
from kinematics.assembly import forward_kinematics
from kinematics.constants import TABLE_I, ModuleGeometry
from kinematics.replay.report import ReplayReport, TraceSegment
from topology.configuration import Configuration, Topology

__all__ = ["PlanFrames", "plan_frames", "state_frames"]


@dataclass(frozen=True)
class PlanFrames:
    """F frames of N modules."""

    module_ids: tuple[str, ...]
    times_s: FloatArray
    """(F,) frame times."""
    steps: tuple[int, ...]
    """(F,) the plan step each frame belongs to (-1: the start)."""
    phases: tuple[str, ...]
    """(F,) what happens: ``start``, ``motion``, ``connect`` or ``release``."""
    centres_mm: FloatArray
    """(F, N, 3) module centres (NaN for a module hanging from no dock)."""
    connectors_mm: FloatArray
    """(F, N, 4, 3) face centres of the physical connectors A, B, C, D."""
    topologies: tuple[Topology, ...]
    topology_index: tuple[int, ...]
    """(F,) index into ``topologies`` of each frame's connections."""

    def to_json(self, report: ReplayReport | None = None) -> dict[str, Any]:
        """JSON-ready data for the renderer (mm rounded to 0.01)."""

        def rounded(a: FloatArray) -> Any:
            out = np.round(a, 2).astype(object)
            out[~np.isfinite(a)] = None  # JSON has no NaN: a module hanging from no dock
            return out.tolist()

        index = {m: i for i, m in enumerate(self.module_ids)}
        topologies = []
        docks: dict[str, Any] = {}
        for topo in self.topologies:
            links = []
            for c in topo.connections:
                ends: list[dict[str, Any]] = []
                for p in c.ports:
                    if p.connector is None:
                        ends.append({"dock": p.node})
                    else:
                        ends.append(
                            {"module": index[p.node], "connector": "ABCD".index(p.connector)}
                        )
                links.append(
                    {"ends": ends, "locked": c.locked, "deflection": 90 * c.deflection_quarters}
                )
            topologies.append(links)
            for d in topo.docks:
                docks[d.id] = {
                    "position": list(d.position_mm),
                    "z": list(d.z_axis),
                    "x": list(d.x_axis),
                }
        out: dict[str, Any] = {
            "modules": list(self.module_ids),
            "times": np.round(self.times_s, 4).tolist(),
            "steps": list(self.steps),
            "phases": list(self.phases),
            "centres": rounded(self.centres_mm),
            "connectors": rounded(self.connectors_mm),
            "topologies": topologies,
            "topology_index": list(self.topology_index),
            "docks": docks,
            "L_mm": TABLE_I.L_mm,
        }
        if report is not None:
            out["ok"] = report.ok
            # margins[k + 1] of step k, margins[0] of the start: one line each
            margins = [report.start.margins, *(s.margins for s in report.steps)]
            out["margins"] = [m.summary() if m is not None else "" for m in margins]
            out["events"] = [
                {"t": v.t_s, "step": i, "text": v.summary(), "module": index.get(v.module or "")}
                for i, v in _violations(report)
            ]
        return out


def _violations(report: ReplayReport) -> list[tuple[int, Any]]:
    found = []
    if report.start.violation is not None:
        found.append((-1, report.start.violation))
    found += [(s.index, s.violation) for s in report.steps if s.violation is not None]
    if report.goal.violation is not None and all(v is not report.goal.violation for _, v in found):
        found.append((len(report.steps), report.goal.violation))
    return found


def plan_frames(
    report: ReplayReport,
    *,
    fps: float = 20.0,
    max_frames: int = 1200,
    geometry: ModuleGeometry = TABLE_I,
) -> PlanFrames:
    """Frames every ``1 / fps`` seconds over the whole replay (at most ``max_frames``;
    at least one per trace segment, so short connector events are not skipped).

    Each frame shows the latest sample at or before its time.

    Raises:
        ValueError: ``fps`` not positive, or a report without a trace.
    """
    if not (math.isfinite(fps) and fps > 0) or max_frames < 2:
        raise ValueError("plan_frames needs fps > 0 and max_frames >= 2")
    trace = [s for s in report.trace if s.times_s.size]
    if not trace:
        raise ValueError("the report has no trace to animate")
    duration = report.duration_s
    count = int(min(max_frames, max(2, math.ceil(duration * fps) + 1)))
    grid = np.linspace(0.0, duration, count) if duration > 0 else np.zeros(1)
    starts = np.array([float(s.times_s[0]) for s in trace])
    # each frame belongs to the last segment that has started by its time
    owner = np.clip(np.searchsorted(starts, grid, side="right") - 1, 0, len(trace) - 1)
    picks: list[tuple[float, int, int]] = []  # time, segment, sample
    for seg_index, seg in enumerate(trace):
        times = grid[owner == seg_index]
        if times.size == 0:
            times = seg.times_s[:1]
        sample = np.clip(np.searchsorted(seg.times_s, times, side="right") - 1, 0, None)
        picks += [(float(t), seg_index, int(k)) for t, k in zip(times, sample, strict=True)]
    picks.sort(key=lambda p: (p[0], p[1]))
    return _frames(report.module_ids, trace, picks, geometry)


def _frames(
    module_ids: tuple[str, ...],
    trace: list[TraceSegment],
    picks: list[tuple[float, int, int]],
    geometry: ModuleGeometry,
) -> PlanFrames:
    n = len(module_ids)
    f = len(picks)
    centres = np.full((f, n, 3), np.nan)
    connectors = np.full((f, n, 4, 3), np.nan)
    topologies: list[Topology] = []
    topo_index: list[int] = []
    for seg_index in sorted({p[1] for p in picks}):
        rows = [k for k, p in enumerate(picks) if p[1] == seg_index]
        seg = trace[seg_index]
        poses = seg.poses[[picks[k][2] for k in rows]]
        world = forward_kinematics(seg.topology, poses_rad=poses, geometry=geometry, unlinked="nan")
        centres[rows] = world.centers_mm
        connectors[rows] = world.connector_frames[..., :3, 3]
    for _, seg_index, _ in picks:
        topo = trace[seg_index].topology
        found = next((i for i, t in enumerate(topologies) if t is topo or t == topo), None)
        if found is None:
            topologies.append(topo)
            found = len(topologies) - 1
        topo_index.append(found)
    return PlanFrames(
        module_ids,
        np.array([p[0] for p in picks]),
        tuple(trace[p[1]].step for p in picks),
        tuple(trace[p[1]].phase for p in picks),
        centres,
        connectors,
        tuple(topologies),
        tuple(topo_index),
    )


def state_frames(configuration: Configuration, *, geometry: ModuleGeometry = TABLE_I) -> PlanFrames:
    """One frame of a configuration as it stands (the robot's measured state)."""
    world = forward_kinematics(configuration, geometry=geometry, unlinked="nan")
    return PlanFrames(
        configuration.module_ids,
        np.zeros(1),
        (-1,),
        ("start",),
        world.centers_mm[None],
        world.connector_frames[None, ..., :3, 3],
        (configuration.topology,),
        (0,),
    )
