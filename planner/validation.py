"""Is a configuration something the robot can be in? Every problem, with its place.

The planner checks its start and goal as ``modur validate`` does
(:func:`kinematics.assembly_validation.geometry_problems`: every module linked to a
dock, every joint state a valid shape within the four constraints, every loop closed,
no overlap and nothing below the base plane, with the body model the simulator
replays plans against).
"""

from __future__ import annotations

from kinematics.assembly_validation import geometry_problems
from kinematics.constraints import DEFAULT_LIMITS, ConstraintLimits
from topology.configuration import Configuration
from topology.problems import Problem

__all__ = ["configuration_problems"]


def configuration_problems(
    configuration: Configuration, *, limits: ConstraintLimits = DEFAULT_LIMITS
) -> list[Problem]:
    """Every problem of ``configuration``, located in its configuration document."""
    topo = configuration.topology
    if topo.unlinked_modules:
        return [
            Problem(
                ("modules", topo.index_of(m)),
                f"module {m!r} is not linked to any dock by locked connections",
                "unlinked_module",
            )
            for m in topo.unlinked_modules
        ]
    return geometry_problems(configuration, limits=limits)
