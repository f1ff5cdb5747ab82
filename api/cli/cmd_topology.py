"""``modur topology key FILE`` and ``modur topology same FILE1 FILE2``."""

from __future__ import annotations

import argparse
from typing import Any

from api.cli._common import print_json
from api.cli.configfile import read_topology
from topology.canonical import canonical_key, module_mapping

__all__ = ["register", "run_key", "run_same"]


def register(sub: Any) -> None:
    parser = sub.add_parser(
        "topology",
        help="compare configurations up to renaming modules",
        description="Canonical keys and comparisons of topologies (joint states ignored).",
    )
    actions = parser.add_subparsers(dest="topology_command", metavar="ACTION", required=True)
    key = actions.add_parser(
        "key",
        help="print the canonical key",
        description="Prints the canonical key: equal for two files exactly when their "
        "topologies are the same up to renaming modules.",
    )
    key.add_argument("file", metavar="FILE")
    key.set_defaults(func=run_key)
    same = actions.add_parser(
        "same",
        help="exit 0 when two files have the same topology up to renaming modules, else 1",
    )
    same.add_argument("file1", metavar="FILE1")
    same.add_argument("file2", metavar="FILE2")
    same.add_argument(
        "--json", action="store_true", help='print {"same": bool, "mapping": {id1: id2}}'
    )
    same.set_defaults(func=run_same)


def run_key(args: argparse.Namespace) -> int:
    print(canonical_key(read_topology(args.file)))
    return 0


def run_same(args: argparse.Namespace) -> int:
    mapping = module_mapping(read_topology(args.file1), read_topology(args.file2))
    if args.json:
        print_json({"same": mapping is not None, "mapping": mapping})
    elif mapping is None:
        print(f"different: {args.file1} and {args.file2}")
    else:
        renamed = ", ".join(f"{a} -> {b}" for a, b in sorted(mapping.items()) if a != b)
        print(f"same up to renaming modules{': ' + renamed if renamed else ''}")
    return 0 if mapping is not None else 1
