"""The control loop: HAPID on several modules at once, one tick for all.

Every tick reads every module (one READ_STATE in flight on each link at once: this
also feeds the dead-man and monitors the idle ones), lets each unfinished
:class:`~hw_bridge.hapid.HapidRun` decide its relays, and sends the DRIVE commands
that changed or keep a motor running. Any error switches every motor off (best
effort) before it propagates.
"""

from __future__ import annotations

import contextlib
from collections.abc import Callable, Mapping
from dataclasses import dataclass, field

import numpy as np
import numpy.typing as npt

from topology.errors import BridgeError

from .client import DriveEntry, ModuleClient, Reading
from .codes import Direction
from .hapid import HapidRun
from .transport import Clock

__all__ = ["LoopStats", "StopRequested", "all_off", "read_all", "run_loop"]

_OFF: DriveEntry = (Direction.OFF, 0)


class StopRequested(Exception):
    """Raised inside the loop when the caller asked to stop; ``reason`` says why."""

    def __init__(self, reason: str) -> None:
        super().__init__(reason)
        self.reason = reason


@dataclass
class LoopStats:
    ticks: int = 0
    elapsed_s: float = 0.0
    commands: int = 0
    busy_s: list[float] = field(default_factory=list)
    """Per tick: the time from its start to its last reply (reads, decisions, drives)."""
    last_readings: dict[str, Reading] = field(default_factory=dict)

    @property
    def rate_hz(self) -> float:
        return self.ticks / self.elapsed_s if self.elapsed_s > 0 else 0.0


def read_all(clients: Mapping[str, ModuleClient]) -> dict[str, Reading]:
    """Read every module with the READ_STATEs in flight together.

    Every reply is collected even when one fails, so no link is left with a command
    outstanding; then the first error is raised.
    """
    started = []
    try:
        for mid, client in clients.items():
            client.begin_read()
            started.append(mid)
    finally:
        readings: dict[str, Reading] = {}
        error: BaseException | None = None
        for mid in started:
            try:
                readings[mid] = clients[mid].finish_read()
            except BaseException as exc:
                error = error or exc
        if error is not None:
            raise error
    return readings


def all_off(clients: Mapping[str, ModuleClient]) -> list[str]:
    """Best effort: every SLG motor off on every module; returns the ones that failed."""
    failed = []
    for mid, client in clients.items():
        try:
            client.all_off()
        except BridgeError:
            failed.append(mid)
    return failed


def run_loop(
    clients: Mapping[str, ModuleClient],
    runs: Mapping[str, HapidRun],
    *,
    clock: Clock,
    tick_s: float = 0.02,
    should_stop: Callable[[], str | None] = lambda: None,
    on_tick: Callable[[dict[str, Reading]], None] | None = None,
    stats: LoopStats | None = None,
) -> dict[str, npt.NDArray[np.float64]]:
    """Tick until every run is done; returns the final SLG readings (rad) per module.

    ``clients`` may hold more modules than ``runs``: they are read (monitored) but
    not driven. Raises whatever stopped it, after switching every motor off;
    :class:`StopRequested` when ``should_stop`` returned a reason.
    """
    stats = stats if stats is not None else LoopStats()
    sent: dict[str, list[DriveEntry]] = {mid: [_OFF] * 6 for mid in runs}
    start = clock.now()
    next_tick = start
    try:
        while True:
            tick_start = clock.now()
            reason = should_stop()
            if reason is not None:
                raise StopRequested(reason)
            readings = read_all(clients)
            stats.last_readings = readings
            if on_tick is not None:
                on_tick(readings)
            pending = []
            for mid, run in runs.items():
                entries = run.update(readings[mid])
                if entries != sent[mid] or any(d != Direction.OFF for d, _ in entries):
                    pending.append((mid, clients[mid].begin_drive(entries)))
                    sent[mid] = entries
            errors = []
            for mid, seq in pending:  # collect them all before raising any
                try:
                    clients[mid].finish_drive(seq)
                except BridgeError as exc:
                    errors.append(exc)
            if errors:
                raise errors[0]
            stats.commands += len(pending)
            stats.ticks += 1
            stats.busy_s.append(clock.now() - tick_start)
            if all(run.done for run in runs.values()):
                break
            # A fixed schedule, so sleep overshoot and an occasional slow tick do not
            # lower the rate; more than 10 ticks behind, it restarts from now instead
            # of bursting to catch up.
            next_tick += tick_s
            now = clock.now()
            if next_tick < now - 10 * tick_s:
                next_tick = now
            clock.sleep(next_tick - now)
    except BaseException:
        with contextlib.suppress(BaseException):
            all_off(clients)
        raise
    finally:
        stats.elapsed_s = clock.now() - start
    return {mid: r.slg_rad for mid, r in stats.last_readings.items()}
