"""Is a configuration something the robot can be in? Every problem, with its place.

The planner checks its start and goal before it searches, first as ``modur validate``
does (:func:`kinematics.assembly_validation.geometry_problems`: every joint state a
valid shape, every loop closed, no overlap, nothing below the base), then with the
simulator's body model that every plan is replayed against (the planner plans with
that model, so a start it calls overlapping cannot be planned from).
"""

from __future__ import annotations

import math

from kinematics.assembly_validation import geometry_problems
from kinematics.constraints import DEFAULT_LIMITS, ConstraintLimits, violations
from planner.assembly import AssemblyModel
from planner.bodies import SIMULATOR_BODY, BodyModel, CollisionQuery
from planner.space import closure_errors, model_faces
from topology.configuration import Configuration
from topology.errors import StructureError

__all__ = [
    "CLOSURE_ANGLE_TOL_RAD",
    "CLOSURE_TOL_MM",
    "SHAPE_TOL_RAD",
    "configuration_problems",
    "released_faces",
]

#: Largest misfit of six SLG angles to any valid shape (the unfold error is larger
#: on the robot; files written by the software fit to 1e-9).
SHAPE_TOL_RAD = math.radians(0.5)
#: A loop counts as closed within the alignment tolerances of a connection.
CLOSURE_TOL_MM = 3.0
CLOSURE_ANGLE_TOL_RAD = math.radians(2.0)


def released_faces(configuration: Configuration) -> list[tuple[int, int, int, int]]:
    """Faces of released module-module connections (still touching): index quadruples."""
    topo = configuration.topology
    out = []
    for conn in topo.connections:
        if conn.locked or conn.a.is_dock or conn.b.is_dock:
            continue
        out.append(
            (
                topo.index_of(conn.a.node),
                "ABCD".index(str(conn.a.connector)),
                topo.index_of(conn.b.node),
                "ABCD".index(str(conn.b.connector)),
            )
        )
    return out


def configuration_problems(
    configuration: Configuration,
    *,
    limits: ConstraintLimits = DEFAULT_LIMITS,
    body: BodyModel = SIMULATOR_BODY,
) -> list[str]:
    """Every problem of ``configuration`` as a sentence naming the module or connection."""
    topo = configuration.topology
    try:
        model = AssemblyModel.of(topo)
    except StructureError:
        return [
            f"module {m!r} is not linked to any dock by locked connections"
            for m in topo.unlinked_modules
        ]
    general = [str(p) for p in geometry_problems(configuration, limits=limits)]
    if general:
        return general
    poses, residual = model.poses_of(configuration)
    problems: list[str] = []
    for i, module_id in enumerate(topo.module_ids):
        if residual[i] > SHAPE_TOL_RAD:
            problems.append(
                f"module {module_id!r}: the six SLG angles fit no shape "
                f"(misfit {math.degrees(residual[i]):.2f} deg)"
            )
            continue
        broken = violations(poses[i], limits)[0]
        if broken:
            problems.append(f"module {module_id!r} breaks constraint(s) {', '.join(broken)}")
    if problems:
        return problems
    centres, conn_T = model.frames(poses)
    for loop, (pos, axis, twist) in zip(model.off_tree, closure_errors(model, conn_T), strict=True):
        if pos > CLOSURE_TOL_MM or max(axis, twist) > CLOSURE_ANGLE_TOL_RAD:
            a = f"{topo.module_ids[loop.module_a]}.{'ABCD'[loop.connector_a]}"
            b = (
                "its dock"
                if loop.module_b < 0
                else f"{topo.module_ids[loop.module_b]}.{'ABCD'[loop.connector_b]}"
            )
            problems.append(
                f"the loop through {a} - {b} does not close ({pos:.2f} mm, "
                f"{math.degrees(max(axis, twist)):.2f} deg)"
            )
    faces = [*model_faces(model), *released_faces(configuration)]
    query = CollisionQuery.all_pairs(model.n_modules, faces, body)
    hit = query.first_hit(centres, conn_T)
    if hit is not None:
        i, j = hit
        if j < 0:
            problems.append(
                f"module {topo.module_ids[i]!r} reaches below the base plane "
                "(the simulator's body model)"
            )
        else:
            problems.append(
                f"modules {topo.module_ids[i]!r} and {topo.module_ids[j]!r} come closer "
                f"than {body.contact_mm:g} mm (the simulator's body model)"
            )
    return problems
