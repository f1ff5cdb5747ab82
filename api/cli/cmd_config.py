"""``modur config``: write configurations: realise a topology, chains, trees, notation.

* ``modur config realize FILE -o OUT.json [--seed N]``: joint states for the topology
  in FILE (JSON, with or without joint states, or the notation); exit 1 naming the
  loop or the constraint that makes it impossible.
* ``modur config chain N`` and ``modur config tree SPEC`` (SPEC: children per level,
  e.g. ``3,2``): a topology-only document on a dock ``base`` at the origin; with
  ``--realize`` a full configuration.
* ``modur config notation FILE``: the topology of FILE in the compact notation;
  ``modur config topology FILE``: as a JSON document without joint states (a
  topology-only goal, e.g. for ``POST /plans``).

Documents go to ``-o FILE`` or, without it, to stdout.
"""

from __future__ import annotations

import argparse
import sys
from pathlib import Path
from typing import Any

from api.cli.configfile import read_document
from topology.builder import chain_document, tree_document
from topology.convert import configuration_to_document
from topology.document import ConfigurationDocument, dump_document
from topology.errors import InputError
from topology.notation import format_notation

__all__ = ["register", "run_chain", "run_notation", "run_realize", "run_topology", "run_tree"]


def register(sub: Any) -> None:
    parser = sub.add_parser(
        "config",
        help="write configurations: realise a topology, chains, trees, the notation",
        description="Write configuration files: find joint states for a topology "
        "(realize), make chains and trees, print a topology in the compact notation.",
    )
    verbs = parser.add_subparsers(dest="verb", metavar="VERB", required=True)
    realize = verbs.add_parser(
        "realize",
        help="find joint states that make a topology a valid configuration",
        description="Find joint states for the topology in FILE: loops closed, no "
        "overlaps, clear of the base plane, every module inside its workspace with "
        "margins. Joint states FILE gives are kept. Exit 0 with OUT written; 1 when no "
        "realisation is found (the loop or constraint is named); 2 unreadable input.",
    )
    realize.add_argument("file", metavar="FILE", help="a configuration or topology file")
    _output_and_seed(realize)
    realize.add_argument(
        "--time-limit", type=float, default=10.0, metavar="S", help="seconds (default 10)"
    )
    realize.set_defaults(func=run_realize)
    chain = verbs.add_parser("chain", help="a chain of N modules, each on its parent's C")
    chain.add_argument("n", type=int, metavar="N", help="number of modules")
    _generated(chain)
    chain.set_defaults(func=run_chain)
    tree = verbs.add_parser("tree", help="a tree by level, e.g. SPEC 3,2")
    tree.add_argument(
        "spec", metavar="SPEC", help="children per module on each level, 1 to 3, e.g. 3,2"
    )
    _generated(tree)
    tree.set_defaults(func=run_tree)
    notation = verbs.add_parser("notation", help="print a file's topology in the notation")
    notation.add_argument("file", metavar="FILE", help="a configuration or topology file")
    notation.set_defaults(func=run_notation)
    topology = verbs.add_parser(
        "topology", help="a file's topology as a JSON document without joint states"
    )
    topology.add_argument("file", metavar="FILE", help="a configuration or topology file")
    topology.add_argument("-o", "--output", metavar="OUT", help="file to write (default stdout)")
    topology.set_defaults(func=run_topology)


def _output_and_seed(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("-o", "--output", metavar="OUT", help="file to write (default stdout)")
    parser.add_argument("--seed", type=int, default=0, metavar="N", help="random seed (default 0)")


def _generated(parser: argparse.ArgumentParser) -> None:
    _output_and_seed(parser)
    parser.add_argument(
        "--realize", action="store_true", help="with joint states (a full configuration)"
    )
    parser.add_argument("--time-limit", type=float, default=10.0, help=argparse.SUPPRESS)


def _realized(document: ConfigurationDocument, seed: int, time_limit_s: float) -> str:
    from planner.realize import RealizeOptions, realize_document  # kinematics load here

    options = RealizeOptions(seed=seed, time_limit_s=time_limit_s)
    configuration = realize_document(document, options=options)
    return dump_document(configuration_to_document(configuration))


def _write(text: str, output: str | None) -> None:
    if output is None:
        sys.stdout.write(text)
        return
    try:
        Path(output).write_text(text, encoding="utf-8")
    except OSError as exc:
        raise InputError(f"{output}: cannot write ({exc.strerror or exc})") from exc
    print(f"wrote {output}", file=sys.stderr)


def run_realize(args: argparse.Namespace) -> int:
    if args.seed < 0:
        raise InputError(f"--seed must be >= 0, got {args.seed}")
    document = read_document(args.file)
    _write(_realized(document, args.seed, args.time_limit), args.output)
    return 0


def _emit(document: ConfigurationDocument, args: argparse.Namespace) -> int:
    if args.realize:
        _write(_realized(document, args.seed, args.time_limit), args.output)
    else:
        _write(dump_document(document), args.output)
    return 0


def run_chain(args: argparse.Namespace) -> int:
    if not 1 <= args.n <= 200:
        raise InputError(f"N must be 1 to 200 modules, got {args.n}")
    return _emit(chain_document(args.n), args)


def run_tree(args: argparse.Namespace) -> int:
    try:
        branching = [int(part) for part in args.spec.split(",")]
    except ValueError:
        raise InputError(f"SPEC {args.spec!r}: children per level, e.g. 3,2") from None
    if not branching or any(not 1 <= b <= 3 for b in branching) or len(branching) > 6:
        raise InputError(f"SPEC {args.spec!r}: 1 to 6 levels of 1 to 3 children each")
    return _emit(tree_document(branching), args)


def run_topology(args: argparse.Namespace) -> int:
    document = read_document(args.file)
    modules = [m.model_copy(update={"slg_deg": None}) for m in document.modules]
    _write(dump_document(document.model_copy(update={"modules": modules})), args.output)
    return 0


def run_notation(args: argparse.Namespace) -> int:
    sys.stdout.write(format_notation(read_document(args.file)))
    return 0
