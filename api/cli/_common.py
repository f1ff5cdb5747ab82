"""Helpers shared by the sub-commands: limit flags, JSON input and output."""

from __future__ import annotations

import argparse
import json
import math
import sys
from typing import Any

from kinematics.constraints import DEFAULT_LIMITS, ConstraintLimits
from topology.errors import InputError
from topology.units import deg_to_rad, rad_to_deg

__all__ = ["add_limit_flags", "limits_from_args", "print_json", "read_json_text"]


def add_limit_flags(parser: argparse.ArgumentParser) -> None:
    """The constraint-limit flags common to ``workspace`` and ``pose check``."""
    d = DEFAULT_LIMITS
    parser.add_argument(
        "--delta-min",
        type=float,
        metavar="DEG",
        default=rad_to_deg(d.delta_min_rad),
        help="smallest SLG angle (default %(default).4g)",
    )
    parser.add_argument(
        "--delta-max",
        type=float,
        metavar="DEG",
        default=rad_to_deg(d.delta_max_rad),
        help="largest SLG angle (default %(default).4g)",
    )
    parser.add_argument(
        "--gap-min",
        type=float,
        metavar="DEG",
        default=rad_to_deg(d.gap_min_rad),
        help="smallest gap between SLG arms at a connector (default w/L = %(default).3f)",
    )
    parser.add_argument(
        "--no-centre-inside",
        dest="centre_inside",
        action="store_false",
        help="do not require the centre strictly inside the tetrahedron",
    )


def limits_from_args(args: argparse.Namespace) -> ConstraintLimits:
    """Build the limits from the flags; a flag out of range is an :class:`InputError`."""
    for flag, value, lo, hi in (
        ("--delta-min", args.delta_min, 0.0, 180.0),
        ("--delta-max", args.delta_max, 0.0, 180.0),
        ("--gap-min", args.gap_min, 0.0, 119.999),
    ):
        if not math.isfinite(value) or not lo <= value <= hi:
            raise InputError(f"{flag} {value:g}: must be a number of degrees in [{lo:g}, {hi:g}]")
    if args.delta_min > args.delta_max:
        raise InputError(
            f"--delta-min {args.delta_min:g} is larger than --delta-max {args.delta_max:g}"
        )
    return ConstraintLimits(
        delta_min_rad=deg_to_rad(args.delta_min),
        delta_max_rad=deg_to_rad(args.delta_max),
        gap_min_rad=deg_to_rad(args.gap_min),
        require_centre_inside=args.centre_inside,
    )


def read_json_text(text: str, *, where: str) -> Any:
    """Parse JSON, rejecting NaN and Infinity; errors name ``where`` and the position."""

    def reject(token: str) -> float:
        raise InputError(f"{where}: {token} is not allowed in JSON input")

    try:
        return json.loads(text, parse_constant=reject)
    except json.JSONDecodeError as exc:
        raise InputError(
            f"{where}: not valid JSON ({exc.msg} at line {exc.lineno} column {exc.colno})"
        ) from exc


def print_json(value: Any) -> None:
    """One JSON document on stdout."""
    json.dump(value, sys.stdout, allow_nan=False)
    sys.stdout.write("\n")


def save_plot(fig: Any, path: Any) -> None:
    """Write a matplotlib figure to ``path`` (a ``--plot`` argument) and close it.

    Raises:
        InputError: the file cannot be written.
    """
    import matplotlib.pyplot as plt

    try:
        fig.savefig(path, dpi=120)
    except OSError as exc:
        raise InputError(f"--plot {path}: cannot write: {exc}") from exc
    finally:
        plt.close(fig)
