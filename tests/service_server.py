"""``python -m tests.service_server [modur serve flags]``: the service with the trivial
planner, for the tests that run a real uvicorn process; :class:`Server` starts one."""

from __future__ import annotations

import argparse
import os
import signal
import subprocess
import sys
from pathlib import Path

import httpx

from api.cli import cmd_serve
from api.service import create_app
from tests.service_doubles import TRIVIAL_PLANNER

ROOT = Path(__file__).resolve().parent.parent


class Server:
    """``python -m tests.service_server`` (the service with the trivial planner)."""

    def __init__(self, db: Path, *args: str, env: dict[str, str] | None = None) -> None:
        self.proc = subprocess.Popen(
            [sys.executable, "-m", "tests.service_server", "--db", str(db), "--port", "0", *args],
            cwd=ROOT,
            stdout=subprocess.PIPE,
            stderr=subprocess.PIPE,
            text=True,
            env={**os.environ, **(env or {})},
        )
        assert self.proc.stdout is not None
        line = self.proc.stdout.readline()
        if "listening on" not in line:
            self.proc.kill()
            raise AssertionError(f"no listening line: {line!r} {self.proc.stderr.read()!r}")  # type: ignore[union-attr]
        self.url = line.split("listening on ", 1)[1].split()[0]
        assert self.url.startswith("http://127.0.0.1:")
        self.http = httpx.Client(base_url=self.url, timeout=10.0)
        self.port = int(self.url.rsplit(":", 1)[1])

    def stop(self, sig: int = signal.SIGTERM, timeout_s: float = 15.0) -> tuple[int, str]:
        self.http.close()
        if self.proc.poll() is None:
            self.proc.send_signal(sig)
        try:
            _, err = self.proc.communicate(timeout=timeout_s)
        except subprocess.TimeoutExpired:
            self.proc.kill()
            _, err = self.proc.communicate()
            raise
        return self.proc.returncode, err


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
