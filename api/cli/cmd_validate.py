"""``modur validate FILE``: check a configuration file, structure and geometry."""

from __future__ import annotations

import argparse
from collections.abc import Sequence
from typing import Any

from api.cli._common import add_limit_flags, limits_from_args, print_json
from api.cli.configfile import read_document
from kinematics.assembly_validation import document_problems
from topology.errors import ConfigurationError, ConfigurationFormatError
from topology.problems import Problem

__all__ = ["register", "run"]


def register(sub: Any) -> None:
    parser = sub.add_parser(
        "validate",
        help="check a configuration file",
        description=(
            "Checks a configuration file: its structure (ids, connectors, deflections, "
            "every module linked to a dock) and, when that is sound, its geometry (joint "
            "states and the module constraints, loop closure, overlaps, the base plane). "
            "Exit 0 valid, 1 invalid (every problem is listed), 2 unreadable. With --json, "
            "every problem is an object: pointer (RFC 6901), path, code, message."
        ),
    )
    parser.add_argument("file", metavar="FILE", help="configuration JSON file")
    parser.add_argument(
        "--structure-only", action="store_true", help="check the structure, not the geometry"
    )
    parser.add_argument("--json", action="store_true", help="print the result as JSON")
    add_limit_flags(parser)
    parser.set_defaults(func=run)


def _print_problems(problems: Sequence[Problem]) -> None:
    print_json({"valid": not problems, "problems": [p.to_json() for p in problems]})


def run(args: argparse.Namespace) -> int:
    limits = limits_from_args(args)
    try:
        document = read_document(args.file)
    except ConfigurationFormatError as exc:
        if not (args.json and exc.records):
            raise
        _print_problems(exc.records)  # a file that is not the format, place by place
        return 2
    problems = document_problems(document, geometry=not args.structure_only, limits=limits)
    if args.json:
        _print_problems(problems)
        return 1 if problems else 0
    if problems:
        n = len(problems)
        raise ConfigurationError(
            f"{args.file}: invalid configuration, {n} problem{'s' if n > 1 else ''}",
            problems,
        )
    what = "structure" if args.structure_only else "configuration"
    counts = ", ".join(
        f"{n} {noun}{'' if n == 1 else 's'}"
        for n, noun in (
            (len(document.modules), "module"),
            (len(document.docks), "dock"),
            (len(document.connections), "connection"),
        )
    )
    print(f"{args.file}: valid {what} ({counts})")
    return 0
