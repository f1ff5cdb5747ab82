"""A transition's connector changes, as the simulator checks and performs them.

After the step's last waypoint (time ``t``) the connection is made (``connect_s``),
then the old one released (``release_s``). Checked before making it: both ports free
(a released connection between exactly these two faces may be locked again), faces
aligned, the rotation about the axis the deflection the plan claims. Checked before
releasing: the connection exists between the two named ports, is locked, and has the
claimed deflection. After both, every module must still hang from a dock.

A released connection keeps its faces together until a later motion parts them; the
simulator removes it at the end of that motion (:meth:`ConnectionEvents.part_released`),
before the motion's own connection is made, so a face a motion took away from a
released partner may mate another face at its end.
"""

from __future__ import annotations

import numpy as np

from kinematics._types import FloatArray
from kinematics.alignment import measure_alignment
from kinematics.assembly import AssemblyPose, forward_kinematics
from kinematics.constants import TABLE_I, ModuleGeometry
from kinematics.motion import MotionModel
from kinematics.replay.checks import Found
from kinematics.replay.report import ReplayTolerances, TraceSegment, Violation
from topology.configuration import Configuration, Topology
from topology.errors import StructureError
from topology.parts import Port
from topology.plan import ConnectionChange, PlanStep
from topology.units import deg_to_rad

__all__ = ["ConnectionEvents"]


class ConnectionEvents:
    """The connect and release of one step (nothing for a rotation)."""

    def __init__(
        self, index: int, topology: Topology, step: PlanStep, tolerances: ReplayTolerances
    ) -> None:
        self.index = index
        self.step = step
        self.tol = tolerances
        self.problems: list[Violation] = []
        self.connect = self._ports(topology, step.connect, "connect")
        self.release = self._ports(topology, step.release, "release")

    @property
    def pending(self) -> tuple[tuple[Port, Port], ...]:
        """The faces about to be mated: exempt from the collision test while they meet."""
        return () if self.connect is None else (self.connect,)

    def _ports(
        self, topology: Topology, change: ConnectionChange | None, what: str
    ) -> tuple[Port, Port] | None:
        if change is None:
            return None
        ports = tuple(Port(m, c) for m, c in zip(change.modules, change.connectors, strict=True))
        for p in ports:
            if p.node not in topology.module_ids:
                self.problems.append(
                    Violation(
                        t_s=self.step.waypoints[-1].t_s,
                        constraint="unknown_module",
                        module=p.node,
                        connector=p.connector,
                        detail=f"the step's {what} names an unknown module",
                    )
                )
                return None
        return ports[0], ports[1]

    def apply(
        self,
        state: Configuration,
        t_s: float,
        motion: MotionModel,
        geometry: ModuleGeometry = TABLE_I,
    ) -> tuple[Configuration, list[Found | None], list[TraceSegment]]:
        """Make the connection at ``t_s``, release the old one ``connect_s`` later."""
        found: list[Found | None] = [(0, v) for v in self.problems]
        trace: list[TraceSegment] = []
        t_release = t_s + motion.connect_s
        t_done = t_release + motion.release_s
        if self.connect is not None and self.step.connect is not None:
            state, problem = self._make(state, t_s, self.step.connect, geometry)
            found.append(None if problem is None else (0, problem))
            trace.append(_static(self.index, state, t_s, t_release, geometry, "connect"))
        if self.release is not None and self.step.release is not None:
            state, problem = self._release(state, t_release, self.step.release)
            found.append(None if problem is None else (0, problem))
        unlinked = state.topology.unlinked_modules
        if unlinked:
            found.append(
                (
                    0,
                    Violation(
                        t_s=t_release,
                        constraint="unlinked",
                        module=unlinked[0],
                        detail="no longer linked to a dock by locked connections: "
                        + ", ".join(unlinked),
                    ),
                )
            )
        trace.append(_static(self.index, state, t_release, t_done, geometry, "release"))
        return state, found, trace

    def _make(
        self, state: Configuration, t_s: float, change: ConnectionChange, geometry: ModuleGeometry
    ) -> tuple[Configuration, Violation | None]:
        assert self.connect is not None
        a, b = self.connect
        topo = state.topology
        for p, q in ((a, b), (b, a)):
            conn = topo.connection_at(p)
            if conn is not None and (conn.locked or conn.other(p) != q):
                return state, Violation(
                    t_s=t_s,
                    constraint="connector_busy",
                    module=p.node,
                    connector=p.connector,
                    other=str(conn.other(p)),
                    detail=f"cannot connect {a} - {b}: {p} is already connected "
                    f"({'locked' if conn.locked else 'released'})",
                )
        world = _world(topo, np.asarray(state.slg_rad)[None], geometry)
        err = measure_alignment(world.port_frame(a), world.port_frame(b))
        claimed = deg_to_rad(float(change.deflection_deg))
        twist = float(err.twist_from_rad(claimed)[0])
        problem = None
        for value, limit, unit, name, what in (
            (
                float(err.position_error_mm[0]),
                self.tol.align_position_mm,
                "mm",
                "alignment",
                "face centres apart",
            ),
            (
                float(err.axis_error_rad[0]),
                self.tol.align_axis_rad,
                "rad",
                "alignment",
                "axes not opposed",
            ),
            (
                twist,
                self.tol.align_deflection_rad,
                "rad",
                "deflection",
                f"nearest deflection {90 * int(err.quarters[0])} deg, the plan claims "
                f"{change.deflection_deg} deg",
            ),
        ):
            if not value <= limit:
                problem = Violation(
                    t_s=t_s,
                    constraint=name,
                    module=a.node,
                    connector=a.connector,
                    other=str(b),
                    measured=value,
                    limit=limit,
                    unit=unit,
                    detail=f"before connecting: {what}",
                )
                break
        quarters = change.deflection_deg // 90
        if topo.connection_at(a) is not None:  # a released one between a and b: lock again
            return state.set_locked(a, True), problem
        try:
            return state.connect(a, b, deflection_quarters=quarters), problem
        except StructureError as exc:  # e.g. a second connection between two modules
            return state, Violation(
                t_s=t_s,
                constraint="structure",
                module=a.node,
                connector=a.connector,
                other=str(b),
                detail=f"cannot connect {a} - {b}: " + "; ".join(exc.problems),
            )

    def _release(
        self, state: Configuration, t_s: float, change: ConnectionChange
    ) -> tuple[Configuration, Violation | None]:
        assert self.release is not None
        a, b = self.release
        conn = state.topology.connection_at(a)
        if conn is None or conn.other(a) != b:
            return state, Violation(
                t_s=t_s,
                constraint="not_connected",
                module=a.node,
                connector=a.connector,
                other=str(b),
                detail=f"cannot release {a} - {b}: no such connection",
            )
        problem = None
        if not conn.locked:
            problem = Violation(
                t_s=t_s,
                constraint="not_locked",
                module=a.node,
                connector=a.connector,
                other=str(b),
                detail=f"cannot release {a} - {b}: it is not locked",
            )
        elif conn.deflection_quarters * 90 != change.deflection_deg:
            problem = Violation(
                t_s=t_s,
                constraint="deflection",
                module=a.node,
                connector=a.connector,
                other=str(b),
                measured=conn.deflection_rad,
                limit=deg_to_rad(float(change.deflection_deg)),
                unit="rad",
                detail="the released connection has another deflection than the plan claims",
            )
        return state.set_locked(a, False), problem

    def part_released(
        self, state: Configuration, geometry: ModuleGeometry = TABLE_I
    ) -> Configuration:
        """Remove released connections whose faces a motion has parted."""
        topo = state.topology
        released = [c for c in topo.connections if not c.locked]
        if not released:
            return state
        world = _world(topo, np.asarray(state.slg_rad)[None], geometry)
        for conn in released:
            try:
                err = measure_alignment(world.port_frame(conn.a), world.port_frame(conn.b))
            except StructureError:
                continue
            apart = float(err.position_error_mm[0])
            if not apart <= self.tol.closure_mm:  # NaN (unlinked) also parts
                state = state.disconnect(conn.a)
        return state


def _static(
    index: int,
    state: Configuration,
    t0: float,
    t1: float,
    geometry: ModuleGeometry,
    phase: str,
) -> TraceSegment:
    slg = np.repeat(np.asarray(state.slg_rad)[None], 2, axis=0)
    world = _world(state.topology, slg, geometry)
    return TraceSegment(index, state.topology, np.array([t0, t1]), world.poses_rad, phase)


def _world(topology: Topology, slg_rad: FloatArray, geometry: ModuleGeometry) -> AssemblyPose:
    """World frames of joint-state samples (S, N, 6); NaN for modules on no dock."""
    return forward_kinematics(topology, slg_rad=slg_rad, geometry=geometry, unlinked="nan")
