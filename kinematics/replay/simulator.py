"""The plan replay simulator: a plan is trusted only once this has found nothing wrong.

:func:`replay` steps through a :class:`~topology.plan.PlanDocument` with its own
geometry (it shares no code with the planner's search and ignores the plan's own
flags and statistics). Between consecutive waypoints every module's SLG angles become
pose parameters for its current input connector (:func:`slg_to_pose`), are
interpolated in pose space (:func:`interpolate_poses`) so finely that no SLG moves
more than ``max_step_rad`` between samples, and the SLG angles are derived again at
every sample. At every sample it checks:

* every module constraint (``edge_range``, ``clearance``, ``crossing``,
  ``handedness``) and, at each waypoint, that the six angles form a shape
  (``consistency``);
* collisions between modules and with the base plane (``collision``, ``base``);
* that every locked loop stays closed (``closure``);
* SLG speeds within the motion model (``slg_rate``).

Before a transition's connection is made: both connectors free (``connector_busy``),
the faces aligned (``alignment``) at the deflection the plan claims
(``deflection``); the connection it releases must exist and be locked
(``not_connected``, ``not_locked``), and every module must still hang from a dock
afterwards (``unlinked``). The next step may not start before ``connect_s +
release_s`` have passed (``timing``). At the end the state must match the goal
(``goal``, up to renaming modules by default).

Times count from the plan start; between waypoints the samples are spread evenly in
time. Waypoint times are the moments the listed SLG angles are reached. A step's
report holds its first violation in time, except that a waypoint whose six angles
form no shape is reported in place of what the motion into it does (it is the cause).

Raises ConfigurationFormatError or StructureError when the plan's start or goal is
not a configuration at all (naming which); a plan that is merely wrong is reported.
"""

from __future__ import annotations

import math
from collections.abc import Mapping
from typing import Any, Final

import numpy as np

from kinematics._types import FloatArray
from kinematics.assembly import forward_kinematics
from kinematics.collision_body import DEFAULT_BODY, BodyModel
from kinematics.constants import SLG_NAMES, TABLE_I, ModuleGeometry
from kinematics.constraints import DEFAULT_LIMITS, ConstraintLimits
from kinematics.module import pose_to_slg, slg_to_pose
from kinematics.motion import DEFAULT_MOTION, SAMPLE_STEP_RAD, MotionModel
from kinematics.replay.checks import (
    Found,
    check_closure,
    check_collisions,
    check_constraints,
    check_rates,
    earliest,
    with_pending,
)
from kinematics.replay.events import ConnectionEvents
from kinematics.replay.goal import goal_violation
from kinematics.replay.margins import StepMargins, step_margins
from kinematics.replay.report import (
    DEFAULT_TOLERANCES,
    CheckResult,
    ReplayReport,
    ReplayTolerances,
    StepReport,
    TraceSegment,
    Violation,
)
from topology.configuration import Configuration
from topology.convert import configuration_from_document
from topology.document import document_from_data
from topology.errors import ConfigurationFormatError, InputError, StructureError
from topology.plan import PlanDocument, PlanStep, Waypoint
from topology.units import deg_to_rad

__all__ = ["DEFAULT_MAX_STEP_RAD", "load_configuration", "replay"]

DEFAULT_MAX_STEP_RAD: Final = SAMPLE_STEP_RAD
"""Largest change of any SLG between two samples (0.5 deg: under 1 mm at a face)."""
_MAX_SAMPLES: Final = 100_000


def load_configuration(data: Mapping[str, Any], *, where: str) -> Configuration:
    """A plan's start or goal as a configuration; errors name ``where``.

    Raises:
        ConfigurationFormatError: not a configuration document.
        StructureError: structural problems (listed, with ``where`` in each path).
    """
    try:
        return configuration_from_document(document_from_data(dict(data)))
    except ConfigurationFormatError as exc:
        raise ConfigurationFormatError(f"plan {where}: {exc}") from exc
    except StructureError as exc:
        problems = [f"{where}.{p}" if p.startswith("$") else p for p in exc.problems]
        raise StructureError(f"plan {where}: {exc}", problems) from exc


def replay(
    plan: PlanDocument,
    *,
    motion: MotionModel = DEFAULT_MOTION,
    limits: ConstraintLimits = DEFAULT_LIMITS,
    max_step_rad: float = DEFAULT_MAX_STEP_RAD,
    tolerances: ReplayTolerances = DEFAULT_TOLERANCES,
    body: BodyModel = DEFAULT_BODY,
    up_to_renaming: bool | None = None,
    goal_joint_states: tuple[str, ...] | None = None,
    geometry: ModuleGeometry = TABLE_I,
) -> ReplayReport:
    """Replay ``plan`` and report, per step, ok or the first violation.

    Args:
        plan: the plan document (start, goal, steps).
        motion: the SLG rate and the connector times the plan must respect.
        limits: the module constraints.
        max_step_rad: largest SLG change between two samples (> 0).
        tolerances: closure, alignment, rate slack, goal tolerances.
        body: the collision body model (:mod:`kinematics.collision`).
        up_to_renaming: compare the final state with the goal up to renaming modules;
            ``None`` (the default): as the plan's ``goal_match`` claims, else True.
        goal_joint_states: goal module ids whose joint states the final state must
            have; ``("*",)`` all, ``()`` none (the topology alone); ``None`` (the
            default): as the plan's ``goal_match`` claims, else all.

    Returns:
        A :class:`ReplayReport`; ``report.ok`` is True when nothing is wrong.

    Raises:
        ValueError: ``max_step_rad`` not positive.
        InputError: ``goal_joint_states`` names modules the goal does not have.
        ConfigurationFormatError, StructureError: see :func:`load_configuration`.
    """
    if not (math.isfinite(max_step_rad) and max_step_rad > 0):
        raise ValueError(f"max_step_rad must be > 0, got {max_step_rad}")
    sim = _Simulator(
        load_configuration(plan.start, where="start"),
        motion=motion,
        limits=limits,
        max_step_rad=max_step_rad,
        tolerances=tolerances,
        body=body,
        geometry=geometry,
    )
    claim = plan.goal_match
    if up_to_renaming is None:
        up_to_renaming = claim is None or claim.match == "renaming"
    if goal_joint_states is None:
        goal_joint_states = ("*",) if claim is None else tuple(claim.joint_states)
    goal = load_configuration(plan.goal, where="goal")
    unknown = sorted(set(goal_joint_states) - {"*"} - set(goal.module_ids))
    if unknown:
        raise InputError(f"goal_joint_states: the goal has no modules {unknown}")
    start = CheckResult(*sim.check_start())
    steps = [sim.run_step(i, step) for i, step in enumerate(plan.steps)]
    reached = goal_violation(
        sim.state,
        goal,
        t_s=sim.t_free,
        tol_rad=tolerances.goal_rad,
        up_to_renaming=up_to_renaming,
        joint_states=tuple(goal_joint_states),
    )
    if reached is not None and steps and steps[-1].ok:
        last = steps[-1]
        steps[-1] = StepReport(
            last.index, last.kind, last.t_start_s, last.t_end_s, last.samples, reached, last.margins
        )
    return ReplayReport(
        start,
        tuple(steps),
        CheckResult(reached),
        sim.state.module_ids,
        tuple(sim.trace),
        goal_match="renaming" if up_to_renaming else "exact",
        goal_joint_states=tuple(goal_joint_states),
    )


class _Simulator:
    """The replay state: the configuration reached so far and the time."""

    def __init__(
        self,
        start: Configuration,
        *,
        motion: MotionModel,
        limits: ConstraintLimits,
        max_step_rad: float,
        tolerances: ReplayTolerances,
        body: BodyModel,
        geometry: ModuleGeometry,
    ) -> None:
        self.state = start
        self.motion, self.limits, self.max_step = motion, limits, max_step_rad
        self.tol, self.body, self.geometry = tolerances, body, geometry
        self.t_last = 0.0
        self.t_free = 0.0
        self.trace: list[TraceSegment] = []

    # --- the start ---------------------------------------------------------------------
    def check_start(self) -> tuple[Violation | None, StepMargins]:
        times = np.zeros(1)
        slg = np.asarray(self.state.slg_rad)[None]
        world = forward_kinematics(
            self.state.topology, slg_rad=slg, geometry=self.geometry, unlinked="nan"
        )
        found = self._waypoint_problems(
            0.0,
            {m: slg[0, i] for i, m in enumerate(self.state.module_ids)},
            world.pose_residual_rad[0],
        )
        found = None if found is None else (0, found[1])
        self.trace.append(TraceSegment(-1, self.state.topology, times, world.poses_rad, "start"))
        geo, margins = self._geometry_checks(times, world.poses_rad, slg, pending=())
        best = earliest([found, geo])
        return (None if best is None else best[1]), margins

    # --- one step ----------------------------------------------------------------------
    def run_step(self, index: int, step: PlanStep) -> StepReport:
        findings: list[Found | None] = []
        t0 = step.waypoints[0].t_s
        if t0 < self.t_free - self.tol.time_s:
            findings.append(
                (
                    0,
                    Violation(
                        t_s=t0,
                        constraint="timing",
                        measured=self.t_free - t0,
                        limit=0.0,
                        unit="s",
                        detail=f"step starts {self.t_free - t0:.3f} s before the previous step's "
                        "connector changes are done",
                    ),
                )
            )
        events = ConnectionEvents(index, self.state.topology, step, self.tol)
        t_start = min(self.t_free, t0)
        motion, samples, margins = self._motion(index, step, t_start, events.pending)
        findings.append(None if motion is None else (0, motion))
        t_end = step.waypoints[-1].t_s
        # faces that this motion parted are free again before its connection is made
        self.state = events.part_released(self.state, self.geometry)
        if step.kind == "transition":
            new_state, changes, trace = events.apply(self.state, t_end, self.motion, self.geometry)
            findings += changes
            self.trace += trace
            self.state = new_state
            self.t_free = t_end + self.motion.connect_s + self.motion.release_s
        else:
            self.t_free = t_end
        self.state = events.part_released(self.state, self.geometry)
        self.t_last = t_end
        best = _first_in_time(findings)
        return StepReport(index, step.kind, t_start, t_end, samples, best, margins)

    def _motion(
        self, index: int, step: PlanStep, t_start: float, pending: tuple[Any, ...]
    ) -> tuple[Violation | None, int, StepMargins]:
        """Move through the step's waypoints; the first violation, the sample count and
        the margins.

        All segments of a step share one topology, so their samples are checked in one
        batch. Order of findings: by segment; within a segment a waypoint whose angles
        form no shape (or that names an unknown module) first, then the samples, then
        the waypoint's other problems (at its time, the segment's end).
        """
        topo = self.state.topology
        parts: list[tuple[FloatArray, FloatArray, FloatArray]] = []
        ranked: list[tuple[int, int, Violation]] = []  # (segment, rank, violation)
        states = [np.asarray(self.state.slg_rad)]
        listed_per_wp: list[dict[str, FloatArray]] = []
        for k, wp in enumerate(step.waypoints):
            target, listed, unknown = self._target(wp, states[-1])
            if unknown is not None:
                ranked.append((k, -1, unknown))
            states.append(target)
            listed_per_wp.append(listed)
        all_slg = np.stack(states)  # (K + 1, N, 6)
        fit, residual = self._fit(all_slg)
        t_prev = t_start
        for k, wp in enumerate(step.waypoints):
            found = self._waypoint_problems(wp.t_s, listed_per_wp[k], residual[k + 1])
            if found is not None:
                ranked.append((k, -1 if found[0] < 0 else 1, found[1]))
            parts.append(
                self._sample(fit[k], fit[k + 1], all_slg[k], all_slg[k + 1], t_prev, wp.t_s)
            )
            t_prev = wp.t_s
        self.state = self.state.with_joint_states(all_slg[-1])
        times, poses, slg = (np.concatenate([p[j] for p in parts]) for j in range(3))
        self.trace.append(TraceSegment(index, topo, times, poses))
        geo, margins = self._geometry_checks(times, poses, slg, pending)
        if geo is not None:
            ends = np.cumsum([len(p[0]) for p in parts])
            ranked.append((int(np.searchsorted(ends, geo[0], side="right")), 0, geo[1]))
        best = min(ranked, key=lambda r: (r[0], r[1]), default=None)
        return (None if best is None else best[2]), len(times), margins

    def _target(
        self, wp: Waypoint, start: FloatArray
    ) -> tuple[FloatArray, dict[str, FloatArray], Violation | None]:
        """The joint states a waypoint asks for (rad), its listed modules, and the first
        module it names that does not exist."""
        topo = self.state.topology
        target = start.copy()
        listed: dict[str, FloatArray] = {}
        unknown: Violation | None = None
        for module, angles in wp.slg_deg.items():
            try:
                i = topo.index_of(module)
            except StructureError:
                unknown = unknown or Violation(
                    t_s=wp.t_s,
                    constraint="unknown_module",
                    module=module,
                    detail="a waypoint names a module the configuration does not have",
                )
                continue
            target[i] = deg_to_rad(np.asarray(angles, dtype=np.float64))
            listed[module] = target[i]
        return target, listed, unknown

    def _fit(self, slg: FloatArray) -> tuple[FloatArray, FloatArray]:
        """Poses (..., N, 5) and RMS misfits (..., N) of joint states (..., N, 6), each
        module relative to its input connector."""
        topo = self.state.topology
        poses = np.empty((*slg.shape[:-1], 5))
        residual = np.empty(slg.shape[:-1])
        for i, m in enumerate(topo.module_ids):
            poses[..., i, :], residual[..., i] = slg_to_pose(
                slg[..., i, :], topo.input_connector(m) or "D"
            )
        return poses, residual

    def _sample(
        self,
        p0: FloatArray,
        p1: FloatArray,
        start: FloatArray,
        target: FloatArray,
        t0: float,
        t1: float,
    ) -> tuple[FloatArray, FloatArray, FloatArray]:
        """Samples (S,), poses (S, N, 5) and SLG angles (S, N, 6) of one motion from
        poses ``p0`` (joint states ``start``) to ``p1`` (``target``), each (N, ...)."""
        topo = self.state.topology
        inputs = [topo.input_connector(m) or "D" for m in topo.module_ids]
        diff = p1 - p0
        diff[:, [2, 4]] = (diff[:, [2, 4]] + np.pi) % (2 * np.pi) - np.pi
        n = max(
            2, math.ceil(float(np.max(np.abs(target - start), initial=0.0)) / self.max_step) + 1
        )
        while True:
            s = np.linspace(0.0, 1.0, n)[:, None, None]
            poses = p0[None] + s * diff[None]
            slg = np.stack([pose_to_slg(poses[:, i], c) for i, c in enumerate(inputs)], axis=1)
            step = float(np.max(np.abs(np.diff(slg, axis=0)), initial=0.0))
            if step <= self.max_step * (1 + 1e-9) or n >= _MAX_SAMPLES:
                break
            n = min(_MAX_SAMPLES, math.ceil(n * step / self.max_step * 1.1) + 1)
        unreached = list(topo.tree.unreached)
        poses[:, unreached] = np.nan
        return np.linspace(t0, t1, n), poses, slg

    def _waypoint_problems(
        self, t_s: float, listed: Mapping[str, FloatArray], residual: FloatArray
    ) -> Found | None:
        """Listed angles out of range, or six angles that form no shape.

        The sample index of the finding is -1 when the angles form no shape: then the
        waypoint itself is wrong and its finding replaces the motion's into it.
        """
        lo = self.limits.delta_min_rad - self.limits.tol_rad
        hi = self.limits.delta_max_rad + self.limits.tol_rad
        topo = self.state.topology
        for module, slg in listed.items():
            misfit = float(residual[topo.index_of(module)])
            shapeless = misfit > self.tol.consistency_rad
            k = int(np.argmax(np.maximum(lo - slg, slg - hi)))
            if not lo <= slg[k] <= hi:
                limit = self.limits.delta_min_rad if slg[k] < lo else self.limits.delta_max_rad
                return -1 if shapeless else 0, Violation(
                    t_s=t_s,
                    constraint="edge_range",
                    module=module,
                    slg=SLG_NAMES[k],
                    measured=float(slg[k]),
                    limit=limit,
                    unit="rad",
                    detail="waypoint angle out of the SLG range",
                )
            if shapeless:
                return -1, Violation(
                    t_s=t_s,
                    constraint="consistency",
                    module=module,
                    measured=misfit,
                    limit=self.tol.consistency_rad,
                    unit="rad",
                    detail="the six SLG angles form no shape (RMS misfit of the least-squares fit)",
                )
        return None

    def _geometry_checks(
        self, times: FloatArray, poses: FloatArray, slg: FloatArray, pending: tuple[Any, ...]
    ) -> tuple[Found | None, StepMargins]:
        topo = self.state.topology
        world = forward_kinematics(topo, poses_rad=poses, geometry=self.geometry, unlinked="nan")
        found = earliest(
            [
                check_constraints(topo, times, poses, self.limits),
                check_rates(topo, times, slg, self.motion, self.tol),
                check_closure(topo, times, world, self.tol),
                check_collisions(topo, times, poses, self.body, pending),
            ]
        )
        margins = step_margins(
            topo,
            times,
            poses,
            slg,
            limits=self.limits,
            motion=self.motion,
            body=self.body,
            collision_topology=with_pending(topo, pending),
        )
        return found, margins


def _first_in_time(findings: list[Found | None]) -> Violation | None:
    best: Violation | None = None
    for f in findings:
        if f is not None and (best is None or f[1].t_s < best.t_s):
            best = f[1]
    return best
