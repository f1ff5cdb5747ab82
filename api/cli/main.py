"""The ``modur`` command line: one sub-command module each, registered here.

Exit codes: 0 success; 1 the input was read but is invalid or the task failed (the
reason is printed); 2 the input could not be read or the arguments are wrong.
"""

from __future__ import annotations

import argparse
import sys
from collections.abc import Sequence
from types import ModuleType

from topology.errors import InputError, ModurError

__all__ = ["build_parser", "main"]


def _command_modules() -> list[ModuleType]:
    # Imported lazily so that ``modur --help`` stays fast and a command's heavy
    # dependencies (OMPL, FastAPI) load only when that command runs.
    from api.cli import (
        cmd_batch,
        cmd_config,
        cmd_demo,
        cmd_execute,
        cmd_experiment,
        cmd_fk,
        cmd_hw,
        cmd_plan,
        cmd_pose,
        cmd_preview,
        cmd_reach,
        cmd_replay,
        cmd_report,
        cmd_serve,
        cmd_topology,
        cmd_validate,
        cmd_workspace,
    )

    return [
        cmd_pose,
        cmd_validate,
        cmd_fk,
        cmd_topology,
        cmd_config,
        cmd_workspace,
        cmd_plan,
        cmd_reach,
        cmd_batch,
        cmd_replay,
        cmd_preview,
        cmd_demo,
        cmd_hw,
        cmd_execute,
        cmd_report,
        cmd_experiment,
        cmd_serve,
    ]


def build_parser() -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(
        prog="modur",
        description="MODUR modular robot: kinematics, planning, simulation and execution.",
    )
    sub = parser.add_subparsers(dest="command", metavar="COMMAND", required=True)
    for module in _command_modules():
        module.register(sub)
    return parser


def main(argv: Sequence[str] | None = None) -> int:
    parser = build_parser()
    args = parser.parse_args(argv)
    try:
        code: int = args.func(args)
    except InputError as exc:
        print(f"modur {args.command}: error: {exc}", file=sys.stderr)
        return 2
    except ModurError as exc:
        print(f"modur {args.command}: {exc}", file=sys.stderr)
        for problem in getattr(exc, "problems", []):
            print(f"  - {problem}", file=sys.stderr)
        return 1
    except KeyboardInterrupt:
        return 130
    return code


if __name__ == "__main__":
    sys.exit(main())
