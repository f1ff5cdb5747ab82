"""``python -m tests.service_server [modur serve flags]``: the service with the test
domain (the trivial planner), for the tests that run a real uvicorn process."""

from __future__ import annotations

import argparse
import sys

from api.cli import cmd_serve
from api.service import create_app
from tests.service_doubles import TRIVIAL_PLANNER


def main() -> int:
    parser = argparse.ArgumentParser(prog="service_server")
    sub = parser.add_subparsers(dest="command", required=True)
    cmd_serve.register(sub)
    args = parser.parse_args(["serve", *sys.argv[1:]])
    settings = cmd_serve.settings_from_args(args)
    return cmd_serve.serve(
        create_app(settings, planner=TRIVIAL_PLANNER), settings, log_level=args.log_level
    )


if __name__ == "__main__":
    sys.exit(main())
