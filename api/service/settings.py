"""Deployment settings of the planner service, built once at start-up (never at import).

A :class:`ServiceSettings` says where the database lives, where the server listens,
which token guards the routes that move the robot and which modules it drives.
:meth:`ServiceSettings.check` refuses what would be unsafe: listening beyond the
loopback interface without a token.
"""

from __future__ import annotations

import contextlib
import ipaddress
import math
import re
import socket
from dataclasses import dataclass, field, replace
from pathlib import Path

from topology.errors import InputError

__all__ = [
    "DEFAULT_DB_PATH",
    "DEFAULT_HOST",
    "DEFAULT_PORT",
    "LOOPBACK_NAMES",
    "ServiceSettings",
    "is_loopback",
    "parse_module_list",
]

DEFAULT_HOST = "127.0.0.1"
DEFAULT_PORT = 8000
DEFAULT_DB_PATH = Path("modur.sqlite3")
#: Host names every service answers to (the loopback interface's).
LOOPBACK_NAMES = ("localhost", "127.0.0.1", "::1")
_MODULE_ID = re.compile(r"^[A-Za-z0-9_.-]{1,64}$")
_HOST_NAME = re.compile(r"^(\[[0-9A-Fa-f:.]+\]|[A-Za-z0-9_.:-]{1,253})$")


def is_loopback(host: str) -> bool:
    """True when ``host`` names only the loopback interface (``localhost``, 127/8, ::1)."""
    if host == "localhost":
        return True
    try:
        return ipaddress.ip_address(host.strip("[]")).is_loopback
    except ValueError:
        return False


def parse_module_list(text: str, *, where: str = "--sim") -> tuple[str, ...]:
    """``"m1,m2"`` -> ``("m1", "m2")``; empty items, duplicates and odd characters are errors."""
    ids = tuple(part.strip() for part in text.split(","))
    for i, module_id in enumerate(ids):
        if not _MODULE_ID.match(module_id):
            raise InputError(
                f"{where}: item {i + 1} {module_id!r} is not a module id "
                "(1 to 64 letters, digits, '_', '.', '-')"
            )
    duplicates = sorted({m for m in ids if ids.count(m) > 1})
    if duplicates:
        raise InputError(f"{where}: module ids named twice: {', '.join(duplicates)}")
    return ids


@dataclass(frozen=True, kw_only=True)
class ServiceSettings:
    """What one service instance needs to run.

    Attributes:
        db_path: the SQLite file (created when missing; WAL mode, one file plus its
            ``-wal``/``-shm`` companions).
        host, port: where uvicorn listens (``port`` 0: any free port).
        token: the bearer token required by the routes that move or stop the robot;
            ``None`` leaves them open, which :meth:`check` allows on loopback only.
        sim_modules: module ids of simulated devices to serve; empty with no
            ``hardware`` means the paper's example modules.
        hardware: module id -> serial port of a real device.
        workers: planning processes (at least 1); with ``dask`` the jobs in flight at
            once on the cluster.
        dask: address of a Dask scheduler that runs every planning job instead of the
            local process pool (``modur serve --dask``); ``None``: the local pool.
        default_time_limit_s, max_time_limit_s: a plan request's time limit when it
            names none (``planner.PlanOptions``' default unless set), and the largest
            it may name.
        max_attempts: how often a plan interrupted by a restart is run before it is
            marked failed.
        start_tolerance_deg: how far a measured SLG angle may be from the plan's start
            state before an execution is refused.
        allowed_hosts: host names the ``Host`` header may name besides the loopback
            names and ``host`` (``--allowed-host``); see :meth:`host_allowlist`.
        calibration: the calibration file of the hardware modules (``--calibration``,
            as ``modur execute`` takes it; ``hw_bridge.calibration``); ``None``: their
            sensors' nominal calibration.
        foxglove_port: serve the recordings' channels live to Foxglove on this port
            (``--foxglove-port``; 0: any free port), on loopback unless a token is set.
    """

    db_path: Path = DEFAULT_DB_PATH
    host: str = DEFAULT_HOST
    port: int = DEFAULT_PORT
    token: str | None = None
    sim_modules: tuple[str, ...] = ()
    hardware: dict[str, str] = field(default_factory=dict)
    workers: int = 1
    dask: str | None = None
    default_time_limit_s: float = 60.0
    max_time_limit_s: float = 3600.0
    max_attempts: int = 2
    start_tolerance_deg: float = 3.0
    allowed_hosts: tuple[str, ...] = ()
    calibration: Path | None = None
    foxglove_port: int | None = None

    def host_allowlist(self) -> tuple[str, ...]:
        """Every name a request's ``Host`` may give: the loopback names, the listening
        address (for a wildcard address, this machine's name and addresses), and
        :attr:`allowed_hosts`."""
        names = [*LOOPBACK_NAMES, self.host.strip("[]"), *self.allowed_hosts]
        if self.host in ("0.0.0.0", "::", "[::]", ""):
            names += _this_machine()
        return tuple(dict.fromkeys(n.strip("[]").lower() for n in names if n))

    def check(self) -> ServiceSettings:
        """Return ``self`` when the settings are usable.

        Raises:
            InputError: beyond-loopback host without a token, a bad port, worker count,
                limit or module list.
        """
        if not is_loopback(self.host) and not self.token:
            raise InputError(
                f"--host {self.host}: refusing to listen beyond loopback without a token "
                "(set MODUR_TOKEN or --token-file, or listen on 127.0.0.1)"
            )
        if self.token is not None and len(self.token) < 8:
            raise InputError("token: at least 8 characters")
        if not 0 <= self.port <= 65535:
            raise InputError(f"--port {self.port}: must be in [0, 65535]")
        if self.foxglove_port is not None and not 0 <= self.foxglove_port <= 65535:
            raise InputError(f"--foxglove-port {self.foxglove_port}: must be in [0, 65535]")
        if self.workers < 1:
            raise InputError(f"workers {self.workers}: at least 1")
        if self.max_attempts < 1:
            raise InputError(f"max_attempts {self.max_attempts}: at least 1")
        for name in ("default_time_limit_s", "max_time_limit_s", "start_tolerance_deg"):
            value = getattr(self, name)
            if not math.isfinite(value) or value <= 0:
                raise InputError(f"{name} {value}: must be a positive number")
        if self.default_time_limit_s > self.max_time_limit_s:
            raise InputError("default_time_limit_s is larger than max_time_limit_s")
        for name in self.allowed_hosts:
            if not _HOST_NAME.match(name):
                raise InputError(f"--allowed-host {name!r}: not a host name or address")
        both = sorted(set(self.sim_modules) & set(self.hardware))
        if both:
            raise InputError(f"modules named both simulated and hardware: {', '.join(both)}")
        return self

    def with_(self, **changes: object) -> ServiceSettings:
        """A copy with ``changes`` applied (and checked)."""
        return replace(self, **changes).check()  # type: ignore[arg-type]


def _this_machine() -> list[str]:
    """This machine's host name and the addresses it resolves to (for ``0.0.0.0``)."""
    name = socket.gethostname()
    out = [name, socket.getfqdn()]
    with contextlib.suppress(OSError):
        out += [str(info[4][0]) for info in socket.getaddrinfo(name, None)]
    return out
