"""Connector sequences on the robot: lock (thrust, rotate-to-lock, hold) and release.

The phases are timed by the device and commanded, not sensed (docs/model.md). A
sequence on two mating connectors runs on both modules at once; the host polls the
phases, monitors every module it was given, and gives up at a time limit.
"""

from __future__ import annotations

import contextlib
from collections.abc import Callable, Mapping, Sequence
from dataclasses import dataclass
from typing import Literal

from kinematics.constants import CONNECTORS
from kinematics.motion import DEFAULT_MOTION, MotionModel
from topology.errors import BridgeError, DeviceFault, ExecutionError

from .client import ModuleClient
from .codes import ConnectorAction, ConnectorPhase, Fault
from .control import StopRequested, read_all
from .transport import Clock

__all__ = ["ConnectorTimes", "run_connector_sequence"]

_BACKSTOP = 3.0
"""The host gives up after this many times a sequence's limit on its own clock."""


@dataclass(frozen=True, kw_only=True)
class ConnectorTimes:
    """Phase times (s) and the slack allowed on top of them before giving up."""

    thrust_s: float = DEFAULT_MOTION.thrust_s
    rotate_s: float = DEFAULT_MOTION.rotate_lock_s
    hold_s: float = 0.5
    release_s: float = DEFAULT_MOTION.release_s
    slack_s: float = 1.0
    poll_s: float = 0.05

    @classmethod
    def from_motion(cls, motion: MotionModel) -> ConnectorTimes:
        return cls(
            thrust_s=motion.thrust_s, rotate_s=motion.rotate_lock_s, release_s=motion.release_s
        )

    def command_ms(self, action: Literal["lock", "release"]) -> tuple[int, int, int]:
        if action == "lock":
            return (
                round(self.thrust_s * 1000),
                round(self.rotate_s * 1000),
                round(self.hold_s * 1000),
            )
        return (round(self.release_s * 1000), 0, 0)

    def total_s(self, action: Literal["lock", "release"]) -> float:
        return sum(self.command_ms(action)) / 1000.0


def run_connector_sequence(
    clients: Mapping[str, ModuleClient],
    targets: Sequence[tuple[str, str]],
    action: Literal["lock", "release"],
    *,
    clock: Clock,
    times: ConnectorTimes = ConnectorTimes(),
    should_stop: Callable[[], str | None] = lambda: None,
) -> None:
    """Lock or release ``targets`` ((module id, connector name) pairs) together.

    Every module in ``clients`` is read each poll (monitoring and dead-man).

    Raises:
        DeviceFault: a sequence was refused or aborted, or a fault latched.
        ExecutionError: the phases did not finish within their time plus slack.
        StopRequested: ``should_stop`` gave a reason; the sequences are aborted.
    """
    done = ConnectorPhase.LOCKED if action == "lock" else ConnectorPhase.RELEASED
    command = ConnectorAction.LOCK if action == "lock" else ConnectorAction.RELEASE
    index = {(mid, name): CONNECTORS.index(name) for mid, name in targets}
    try:
        for (mid, _), c in index.items():
            clients[mid].connector(c, command, times.command_ms(action))
        limit_s = times.total_s(action) + times.slack_s
        # The phases are timed on each module's clock, and so is the limit: a module
        # whose clock stood still (a starved simulator) is not late for it. The host's
        # clock bounds the wait too, at three times the limit.
        backstop = clock.now() + _BACKSTOP * limit_s
        began_ms: dict[str, int] = {}
        while True:
            reason = should_stop()
            if reason is not None:
                raise StopRequested(reason)
            readings = read_all(clients)
            for mid, reading in readings.items():
                if reading.faults != Fault.NONE:
                    raise DeviceFault(
                        f"{mid}: fault latched during a connector {action}: {reading.faults!r}"
                    )
            phases = {key: readings[key[0]].phases[c] for key, c in index.items()}
            aborted = [k for k, p in phases.items() if p == ConnectorPhase.ABORTED]
            if aborted:
                raise DeviceFault(f"connector {action} aborted on {_names(aborted)}")
            if all(p == done for p in phases.values()):
                return
            for mid, _ in index:
                began_ms.setdefault(mid, readings[mid].uptime_ms)
            late = [
                k
                for k, p in phases.items()
                if p != done and readings[k[0]].uptime_ms - began_ms[k[0]] > 1000 * limit_s
            ]
            if late or clock.now() > backstop:
                late = late or [k for k, p in phases.items() if p != done]
                raise ExecutionError(
                    f"connector {action} on {_names(late)} did not finish within "
                    f"{limit_s:.1f} s of the module's clock"
                    + ("" if clock.now() <= backstop else f" ({_BACKSTOP * limit_s:.1f} s here)")
                )
            clock.sleep(times.poll_s)
    except BaseException:
        for (mid, _), c in index.items():
            with contextlib.suppress(BridgeError):
                clients[mid].connector(c, ConnectorAction.ABORT)
        raise


def _names(keys: Sequence[tuple[str, str]]) -> str:
    return ", ".join(f"{mid}.{name}" for mid, name in keys)
