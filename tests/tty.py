"""Run a command with its stderr on a real pseudo-terminal and its stdout on a pipe:
what a user at a terminal sees of progress, beside what a script reads from stdout."""

from __future__ import annotations

import os
import select
import subprocess
import time
from dataclasses import dataclass
from pathlib import Path


@dataclass(frozen=True)
class TtyRun:
    returncode: int
    stdout: str
    terminal: str
    """Everything written to the terminal (stderr), escape sequences included."""


def run_with_terminal(
    args: list[str],
    *,
    cwd: Path | None = None,
    env: dict[str, str] | None = None,
    timeout: float = 300,
) -> TtyRun:
    """Run ``args`` with stderr on a pty (TERM=xterm, 120 columns), stdout piped."""
    master, slave = os.openpty()
    os.set_blocking(master, False)
    child_env = {**(env if env is not None else os.environ), "TERM": "xterm", "COLUMNS": "120"}
    proc = subprocess.Popen(
        args, cwd=cwd, env=child_env, stdout=subprocess.PIPE, stderr=slave, stdin=subprocess.DEVNULL
    )
    os.close(slave)
    seen = bytearray()
    deadline = time.monotonic() + timeout
    assert proc.stdout is not None
    out = bytearray()
    os.set_blocking(proc.stdout.fileno(), False)
    open_fds = {master, proc.stdout.fileno()}
    try:
        while open_fds:
            ready, _, _ = select.select(list(open_fds), [], [], 0.2)
            for fd in ready:
                try:
                    chunk = os.read(fd, 65536)
                except BlockingIOError:
                    continue
                except OSError:  # EIO: every writer of the terminal has closed it
                    chunk = b""
                if not chunk:
                    open_fds.discard(fd)
                (seen if fd == master else out).extend(chunk)
            if proc.poll() is not None and not ready:
                break
            if time.monotonic() > deadline:
                raise TimeoutError(f"{args} did not finish in {timeout} s")
    finally:
        if proc.poll() is None:
            proc.kill()
        proc.wait()
        os.close(master)
        proc.stdout.close()
    return TtyRun(proc.returncode, out.decode(), seen.decode(errors="replace"))
