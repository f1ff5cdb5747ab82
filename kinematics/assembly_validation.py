"""Geometric validation of configurations: every problem at once, each with its place.

Structure first (:func:`topology.structure.structure_problems`); when the structure is
sound, the geometry: each module's joint state (a consistent shape that keeps the four
module constraints), every loop's closure, overlapping modules, modules below the base
plane. Places are JSON paths into the configuration document (module and connection
order of the document is the configuration's).
"""

from __future__ import annotations

import math
from typing import Final

import numpy as np

from kinematics._types import BoolArray
from kinematics.alignment import DEFAULT_ALIGNMENT_TOLERANCES, AlignmentTolerances
from kinematics.assembly import AssemblyPose, forward_kinematics
from kinematics.collision import DEFAULT_BODY, BodyModel, collision_free, find_collisions
from kinematics.constants import SLG_NAMES
from kinematics.constraints import DEFAULT_LIMITS, ConstraintLimits, check_poses, valid_poses
from topology.configuration import Configuration
from topology.convert import configuration_from_document, missing_joint_state_problems
from topology.document import ConfigurationDocument
from topology.errors import GeometryError
from topology.problems import Problem
from topology.structure import structure_problems

__all__ = [
    "DEFAULT_SLG_RESIDUAL_TOL_RAD",
    "assembly_valid",
    "check_geometry",
    "document_problems",
    "geometry_problems",
]

#: Largest RMS misfit of six SLG angles to the nearest shape still read as that shape.
DEFAULT_SLG_RESIDUAL_TOL_RAD: Final = math.radians(0.5)

_DESCRIPTION: Final = {
    "clearance": "SLG arms at a connector too close or the centre outside the tetrahedron",
    "crossing": "opposite SLG arcs cross",
    "handedness": "mirror-image shape (eq. 5)",
}


def assembly_valid(
    pose: AssemblyPose,
    *,
    limits: ConstraintLimits = DEFAULT_LIMITS,
    tolerances: AlignmentTolerances = DEFAULT_ALIGNMENT_TOLERANCES,
    body: BodyModel = DEFAULT_BODY,
    slg_residual_tol_rad: float = DEFAULT_SLG_RESIDUAL_TOL_RAD,
) -> BoolArray:
    """True where a state has none of :func:`geometry_problems`; batch shape (...).

    The fast form for a search: every module's shape consistent and within its
    constraints, every connection closed, no overlap, nothing below the base plane.
    """
    ok: BoolArray = np.all(valid_poses(pose.poses_rad, limits), axis=-1)
    ok &= np.all(pose.pose_residual_rad <= slg_residual_tol_rad, axis=-1)
    ok &= np.all(pose.closure.within(tolerances), axis=-1)
    ok &= collision_free(pose, body=body)
    return ok


def geometry_problems(
    configuration: Configuration,
    *,
    limits: ConstraintLimits = DEFAULT_LIMITS,
    tolerances: AlignmentTolerances = DEFAULT_ALIGNMENT_TOLERANCES,
    body: BodyModel = DEFAULT_BODY,
    slg_residual_tol_rad: float = DEFAULT_SLG_RESIDUAL_TOL_RAD,
    pose: AssemblyPose | None = None,
) -> list[Problem]:
    """Every geometric problem of a structurally valid configuration.

    Codes: ``inconsistent_joint_state``, ``module_constraint``, ``open_loop``,
    ``overlap``, ``below_base_plane``.

    Args:
        pose: its forward kinematics if already computed (unbatched).

    Raises:
        StructureError: a module not linked to a dock (see the structure checks).
    """
    fk = forward_kinematics(configuration) if pose is None else pose
    problems = _joint_problems(configuration, fk, limits, slg_residual_tol_rad)
    problems += _loop_problems(configuration, fk, tolerances)
    for contact in find_collisions(fk, body=body):
        where = ("modules", configuration.topology.index_of(contact.module_a))
        code = "below_base_plane" if contact.module_b is None else "overlap"
        problems.append(Problem(where, str(contact), code))
    return problems


def _joint_problems(
    cfg: Configuration, fk: AssemblyPose, limits: ConstraintLimits, residual_tol: float
) -> list[Problem]:
    problems: list[Problem] = []
    failed = check_poses(fk.poses_rad, limits)
    lo, hi = limits.delta_min_rad - limits.tol_rad, limits.delta_max_rad + limits.tol_rad
    for i, module in enumerate(cfg.module_ids):
        where = ("modules", i, "slg_deg")
        if fk.pose_residual_rad[i] > residual_tol:
            problems.append(
                Problem(
                    where,
                    f"module {module!r}: the six SLG angles are not one shape (they miss "
                    f"the nearest by {math.degrees(fk.pose_residual_rad[i]):.2f} deg RMS)",
                    "inconsistent_joint_state",
                )
            )
            continue
        for name, mask in failed.items():
            if not mask[i]:
                continue
            if name == "edge_range":
                slg = cfg.slg_rad[i]
                bad = [
                    f"SLG_{s} = {math.degrees(v):.2f}"
                    for s, v in zip(SLG_NAMES, slg, strict=True)
                    if not lo <= v <= hi
                ]
                detail = (
                    f"{', '.join(bad)} deg outside [{math.degrees(limits.delta_min_rad):g}, "
                    f"{math.degrees(limits.delta_max_rad):g}]"
                )
            else:
                detail = _DESCRIPTION[name]
            problems.append(
                Problem(
                    where,
                    f"module {module!r} breaks constraint {name}: {detail}",
                    "module_constraint",
                )
            )
    return problems


def _loop_problems(
    cfg: Configuration, fk: AssemblyPose, tolerances: AlignmentTolerances
) -> list[Problem]:
    problems: list[Problem] = []
    closed = fk.closure.within(tolerances)
    for k in cfg.tree.off_tree:
        if closed[k]:
            continue
        conn = cfg.connections[k]
        c = fk.closure
        problems.append(
            Problem(
                ("connections", k),
                f"loop {conn.a} - {conn.b} does not close: faces "
                f"{float(c.position_error_mm[k]):.2f} mm apart, axes "
                f"{math.degrees(float(c.axis_error_rad[k])):.2f} deg apart, twist "
                f"{math.degrees(float(c.deflection_error_rad[k])):.2f} deg off "
                f"{90 * conn.deflection_quarters} deg (tolerances {tolerances.position_mm:g} mm, "
                f"{math.degrees(tolerances.axis_rad):g} deg, "
                f"{math.degrees(tolerances.deflection_rad):g} deg)",
                "open_loop",
            )
        )
    return problems


def check_geometry(
    configuration: Configuration,
    *,
    limits: ConstraintLimits = DEFAULT_LIMITS,
    tolerances: AlignmentTolerances = DEFAULT_ALIGNMENT_TOLERANCES,
    body: BodyModel = DEFAULT_BODY,
    slg_residual_tol_rad: float = DEFAULT_SLG_RESIDUAL_TOL_RAD,
) -> None:
    """Raise :class:`GeometryError` listing every geometric problem, if there is any.

    The options are those of :func:`geometry_problems`.
    """
    problems = geometry_problems(
        configuration,
        limits=limits,
        tolerances=tolerances,
        body=body,
        slg_residual_tol_rad=slg_residual_tol_rad,
    )
    if problems:
        n = len(problems)
        raise GeometryError(
            f"configuration has {n} geometric problem{'s' if n > 1 else ''}",
            problems,
        )


def document_problems(
    document: ConfigurationDocument,
    *,
    geometry: bool = True,
    limits: ConstraintLimits = DEFAULT_LIMITS,
    tolerances: AlignmentTolerances = DEFAULT_ALIGNMENT_TOLERANCES,
    body: BodyModel = DEFAULT_BODY,
) -> list[Problem]:
    """All problems of a document: structural ones, or (when there are none and
    ``geometry``) geometric ones. Geometry needs a sound structure, so it is not
    checked while structural problems remain; a topology-only document (modules
    without joint states) has a ``missing_joint_state`` problem for each."""
    problems = structure_problems(document)
    if problems or not geometry:
        return problems
    if document.topology_only:
        return missing_joint_state_problems(document)
    cfg = configuration_from_document(document)
    return geometry_problems(cfg, limits=limits, tolerances=tolerances, body=body)
