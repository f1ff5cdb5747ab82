"""``modur pose check``: check poses read as JSON on stdin against the constraints."""

from __future__ import annotations

import argparse
import math
import sys
from typing import Any

import numpy as np

from api.cli._common import add_limit_flags, limits_from_args, print_json, read_json_text
from kinematics.constraints import violations
from topology.errors import InputError
from topology.units import deg_to_rad

__all__ = ["parse_poses_deg", "register", "run_check"]


def register(sub: Any) -> None:
    pose = sub.add_parser("pose", help="work with single-module poses")
    pose_sub = pose.add_subparsers(dest="pose_command", metavar="ACTION", required=True)
    check = pose_sub.add_parser(
        "check",
        help="check poses against the module constraints",
        description=(
            "Reads a JSON array of poses [phi_A, phi_B, theta_B, phi_C, theta_C] in degrees "
            'on stdin; prints one {"valid": bool, "violations": [names]} per pose.'
        ),
    )
    add_limit_flags(check)
    check.set_defaults(func=run_check)


def parse_poses_deg(doc: Any, *, where: str = "stdin") -> np.ndarray:
    """Validate a JSON array of 5-number poses (degrees) and return it as (N, 5) floats."""
    if not isinstance(doc, list):
        raise InputError(f"{where}: expected a JSON array of poses, got {type(doc).__name__}")
    rows = []
    for i, item in enumerate(doc):
        if not isinstance(item, list) or len(item) != 5:
            got = f"{len(item)} values" if isinstance(item, list) else type(item).__name__
            raise InputError(
                f"{where}[{i}]: expected [phi_A, phi_B, theta_B, phi_C, theta_C], got {got}"
            )
        for j, x in enumerate(item):
            if isinstance(x, bool) or not isinstance(x, int | float) or not math.isfinite(x):
                raise InputError(f"{where}[{i}][{j}]: {x!r} is not a finite number of degrees")
        rows.append([float(x) for x in item])
    return np.array(rows, dtype=np.float64).reshape(-1, 5)


def run_check(args: argparse.Namespace) -> int:
    limits = limits_from_args(args)
    poses_deg = parse_poses_deg(read_json_text(sys.stdin.read(), where="stdin"))
    names = violations(deg_to_rad(poses_deg), limits) if len(poses_deg) else []
    print_json([{"valid": not v, "violations": v} for v in names])
    return 0
