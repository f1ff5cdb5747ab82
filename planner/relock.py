"""Locking again a released connection whose faces still touch: the cheapest transition.

A transition leaves the faces it released touching (M_P's and M_C's), exempt from
collision tests until a later motion parts them. Mating them again is the transition
that undoes it: the mover's connector and the target's are the released pair, and
while the faces still sit aligned it needs no motion at all (the replay allows a
released connection between exactly these faces to be locked again). When a motion
has since moved them a little, the transition is solved as any other, from where the
faces stand.
"""

from __future__ import annotations

import math

from kinematics.alignment import AlignmentTolerances, measure_alignment
from planner.candidates import TransitionSpec
from planner.context import PlanState
from topology.parts import Connection, Port

__all__ = ["RELOCK_TOLERANCES", "faces_aligned", "touching_face"]

#: Touching faces closer than this are locked again where they stand (far inside the
#: simulator's alignment check of 3 mm, 2 deg axis and 5 deg deflection).
RELOCK_TOLERANCES = AlignmentTolerances(
    position_mm=0.5, axis_rad=math.radians(0.2), deflection_rad=math.radians(0.2)
)


def touching_face(state: PlanState, spec: TransitionSpec) -> Connection | None:
    """The released, touching connection between the two faces ``spec`` mates, if any."""
    made = {Port(spec.mover, spec.mover_connector), Port(spec.target, spec.target_connector)}
    for conn in state.touching:
        if set(conn.ports) == made:
            return conn
    return None


def faces_aligned(state: PlanState, spec: TransitionSpec) -> bool:
    """Whether the faces ``spec`` mates sit mated at its deflection, within the tolerances."""
    model = state.model
    _, conn_T = model.frames(state.poses)
    mover = model.port_frame(conn_T, Port(spec.mover, spec.mover_connector))
    target = model.port_frame(conn_T, Port(spec.target, spec.target_connector))
    err = measure_alignment(target, mover, expected_quarters=spec.deflection_quarters)
    return bool(err.within(RELOCK_TOLERANCES))
