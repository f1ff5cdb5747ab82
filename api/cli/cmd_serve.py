"""``modur serve``: the planner service (HTTP API) on uvicorn.

With no hardware named it serves simulated modules of the paper's transition
experiment, so the whole system runs at once: plan, preview, execute, watch.
The database (``--db``, default ``./modur.sqlite3``) keeps configurations, plans,
executions and journals across restarts. The routes that move or stop the robot
need ``Authorization: Bearer <token>`` when a token is set (``MODUR_TOKEN`` or
``--token-file``); without one the service listens on loopback only.
"""

from __future__ import annotations

import argparse
import gc
import os
import signal
import socket
import stat
import sys
import threading
import time
from pathlib import Path
from typing import Any

from api.cli.cmd_execute import parse_ports
from topology.errors import InputError

__all__ = ["register", "run", "serve", "settings_from_args"]

TOKEN_ENV = "MODUR_TOKEN"


def register(sub: Any) -> None:
    p = sub.add_parser(
        "serve",
        help="run the planner service (HTTP API; simulated modules unless hardware is named)",
        description=__doc__.split("\n\n")[1] if __doc__ else None,
    )
    p.add_argument("--sim", metavar="M1,M2,..", help="simulate these module ids")
    p.add_argument("--ports", metavar="M=PORT,..", help="real modules on these serial ports")
    p.add_argument(
        "--calibration", type=Path, help="calibration file of the real modules (--ports)"
    )
    p.add_argument("--db", type=Path, default=Path("modur.sqlite3"), help="SQLite file")
    p.add_argument("--host", default="127.0.0.1", help="address to listen on (%(default)s)")
    p.add_argument("--port", type=int, default=8000, help="TCP port, 0 for any (%(default)s)")
    p.add_argument("--token-file", type=Path, help=f"bearer token file (else ${TOKEN_ENV})")
    p.add_argument(
        "--allowed-host",
        action="append",
        default=[],
        metavar="H",
        help="a host name clients may use besides loopback and --host (repeatable)",
    )
    p.add_argument(
        "--workers",
        type=int,
        default=1,
        help="planning processes, or jobs at once on --dask (%(default)s)",
    )
    p.add_argument(
        "--dask",
        metavar="ADDRESS",
        help="run every planning job on this Dask scheduler (tcp://host:8786) instead of "
        "local processes (docs/scaling.md)",
    )
    p.add_argument(
        "--time-limit",
        type=float,
        metavar="S",
        help="a plan request's time limit when it names none (default: the planner's, 60)",
    )
    p.add_argument(
        "--foxglove-port",
        type=int,
        metavar="P",
        help="serve every execution's recording live to Foxglove (WebSocket) on this port; "
        "loopback only unless a token is set (docs/recordings.md)",
    )
    p.add_argument("--log-level", default="warning", choices=["debug", "info", "warning", "error"])
    p.set_defaults(func=run)


def _token(args: argparse.Namespace) -> str | None:
    if args.token_file is not None:
        try:
            token = args.token_file.read_text(encoding="utf-8").strip()
        except OSError as exc:
            raise InputError(f"--token-file {args.token_file}: {exc.strerror}") from exc
        if not token:
            raise InputError(f"--token-file {args.token_file}: the file is empty")
        _warn_if_readable(args.token_file)
        return token
    return os.environ.get(TOKEN_ENV) or None


def _warn_if_readable(path: Path) -> None:
    """A token file other users can read gives them the robot: say so at start."""
    try:
        mode = path.stat().st_mode
    except OSError:
        return
    if mode & (stat.S_IRWXG | stat.S_IRWXO):
        print(
            f"modur serve: warning: --token-file {path} can be read by other users "
            f"(mode {stat.S_IMODE(mode):03o}); make it private: chmod 600 {path}",
            file=sys.stderr,
        )


def settings_from_args(args: argparse.Namespace) -> Any:
    """The service settings the flags describe (checked)."""
    from api.service.settings import ServiceSettings, parse_module_list
    from hw_bridge.calibration import load_calibrations

    if args.calibration is not None:
        load_calibrations(args.calibration)  # unreadable: said now, not by the bridge
    return ServiceSettings(
        db_path=args.db,
        host=args.host,
        port=args.port,
        token=_token(args),
        sim_modules=parse_module_list(args.sim) if args.sim else (),
        hardware=parse_ports(args.ports) if args.ports else {},
        workers=args.workers,
        dask=args.dask,
        **({} if args.time_limit is None else {"default_time_limit_s": args.time_limit}),
        max_time_limit_s=max(3600.0, args.time_limit or 0.0),
        allowed_hosts=tuple(args.allowed_host),
        calibration=args.calibration,
        foxglove_port=args.foxglove_port,
    ).check()


def _bind(host: str, port: int) -> socket.socket:
    family = socket.AF_INET6 if ":" in host else socket.AF_INET
    # proto given explicitly: asyncio sets TCP_NODELAY on accepted connections only when
    # the listening socket says IPPROTO_TCP (else Nagle and delayed ACKs add ~40 ms).
    sock = socket.socket(family, socket.SOCK_STREAM, socket.IPPROTO_TCP)
    sock.setsockopt(socket.SOL_SOCKET, socket.SO_REUSEADDR, 1)
    try:
        sock.bind((host.strip("[]"), port))
    except OSError as exc:
        sock.close()
        raise InputError(f"--host {host} --port {port}: cannot listen: {exc.strerror}") from exc
    sock.listen(2048)
    sock.set_inheritable(True)
    return sock


def _freeze_startup_heap() -> None:
    """Keep what start-up loaded (the planner's and the kinematics' libraries, about
    180 000 objects) out of the garbage collector's full passes: each one walked them
    all and held the event loop for 30-270 ms (more the busier the machine), the
    service's own largest share of its slowest answers. What start-up made lives as
    long as the process; what requests make is collected as before."""
    gc.collect()
    gc.freeze()


def _announce(server: Any, app: Any, url: str, settings: Any) -> None:
    while not server.started:
        if server.should_exit:
            return
        time.sleep(0.05)
    _freeze_startup_heap()
    service = app.state.service
    kind = service.robot.kind if service is not None else "?"
    modules = ", ".join(service.robot.module_ids) if service is not None else "?"
    print(f"modur serve: listening on {url}  (API docs {url}/docs, OpenAPI {url}/openapi.json)")
    print(f"  database {settings.db_path.resolve()}; modules ({kind}): {modules or 'none'}")
    if settings.token is None:
        print("  no token: execution, abort and estop are open to anyone on this machine")
    if settings.foxglove_port is not None:
        host = settings.host if settings.token else "127.0.0.1"
        print(f"  Foxglove live view: ws://{host}:{settings.foxglove_port}")
    sys.stdout.flush()


def _server_class() -> Any:
    import uvicorn

    class Server(uvicorn.Server):
        """uvicorn's server; a stop request also ends the open event streams, which
        would otherwise hold the graceful shutdown until their clients leave."""

        def handle_exit(self, sig: int, frame: Any) -> None:
            app: Any = self.config.app
            service = getattr(app.state, "service", None)
            if service is not None:
                service.hub.close()
            super().handle_exit(sig, frame)

    return Server


def serve(app: Any, settings: Any, *, log_level: str = "warning") -> int:
    """Run ``app`` on uvicorn at the settings' host and port until SIGINT or SIGTERM.

    Prints where it listens once the service has started. Returns the exit code.

    Raises:
        InputError: the address cannot be bound.
    """
    import uvicorn

    sock = _bind(settings.host, settings.port)
    host, port = sock.getsockname()[:2]
    url = f"http://{f'[{host}]' if ':' in host else host}:{port}"
    config = uvicorn.Config(
        app,
        log_level=log_level,
        access_log=log_level in ("debug", "info"),
        timeout_graceful_shutdown=10,
    )
    server = _server_class()(config)
    threading.Thread(target=_announce, args=(server, app, url, settings), daemon=True).start()
    # uvicorn shuts down gracefully on SIGTERM, then raises the signal again for the
    # previous handler: this one, so that a requested stop exits 0.
    previous = signal.signal(signal.SIGTERM, lambda *_: None)
    try:
        server.run(sockets=[sock])
    except SystemExit:  # uvicorn's way to end when the start-up failed
        pass
    finally:
        signal.signal(signal.SIGTERM, previous)
        sock.close()
    if not server.started:
        error = getattr(app.state, "startup_error", None)
        print("modur serve: the service did not start (see above)", file=sys.stderr)
        return 2 if isinstance(error, InputError) else 1
    return 0


def run(args: argparse.Namespace) -> int:
    settings = settings_from_args(args)
    from api.service import create_app

    return serve(create_app(settings), settings, log_level=args.log_level)
