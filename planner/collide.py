"""Collision tests of the planner: the project's body model, with a planning margin.

The planner tests bodies with :mod:`kinematics.collision` (connector pucks and SLG
band capsules), the model the simulator replays every plan against, fed with the
planner's own forward kinematics. It plans with a clearance the replay does not need:
:data:`PLANNING_BODY` counts bodies nearer than ``PLANNING_CLEARANCE_MM`` (and
elements that near the base plane) as colliding, where the simulator allows contact
up to 0.1 mm of overlap.

Exempt faces: every connection of the topology, released faces that still touch, and
the faces about to be mated (``extra`` connections).
"""

from __future__ import annotations

from collections.abc import Iterable
from dataclasses import replace
from typing import Final

from kinematics._types import BoolArray, Frames
from kinematics.collision import DEFAULT_BODY, BodyModel, collision_free_frames, mated_codes
from topology.configuration import Topology
from topology.errors import StructureError
from topology.parts import Connection

__all__ = ["PLANNING_BODY", "PLANNING_CLEARANCE_MM", "Collider"]

PLANNING_CLEARANCE_MM: Final = 1.0
PLANNING_BODY: Final = replace(DEFAULT_BODY, tolerance_mm=-PLANNING_CLEARANCE_MM)


class Collider:
    """Collision-free test of joint states of one topology.

    Args:
        topology: the assembly's topology.
        extra: further mated faces (released but touching, about to be made).
        body: the body model (default with the planning clearance).

    Raises:
        StructureError: an extra connection uses a connector twice or joins two
            modules already joined (no such state can be planned).
    """

    def __init__(
        self,
        topology: Topology,
        extra: Iterable[Connection] = (),
        body: BodyModel = PLANNING_BODY,
    ) -> None:
        conns = list(topology.connections)
        for conn in extra:
            if conn not in conns:
                conns.append(conn)
        # the topology with the extra faces mated (its constructor refuses impossible ones)
        exempt = Topology(topology.module_ids, topology.docks, tuple(conns))
        self.body = body
        # which faces are exempt, once for every state tested
        self._mated, self._docked = mated_codes(exempt)

    def free(self, centre_T: Frames, conn_T: Frames) -> BoolArray:
        """True where nothing collides; frames (..., N, 4, 4) and (..., N, 4, 4, 4)."""
        return collision_free_frames(centre_T, conn_T, self._mated, self._docked, self.body)


def collider_or_none(
    topology: Topology, extra: Iterable[Connection], body: BodyModel = PLANNING_BODY
) -> Collider | None:
    """A :class:`Collider`, or None when the extra faces cannot all be mated at once."""
    try:
        return Collider(topology, extra, body)
    except StructureError:
        return None


__all__ += ["collider_or_none"]
