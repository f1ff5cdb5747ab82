"""The robot as the service sees it: measured joint states, plan execution, stop.

:class:`RobotBackend` is what :mod:`api.service.executions` drives; the bridge
adapter (:mod:`api.service.bridge_robot`) implements it over the hardware bridge,
for real devices and for the simulated ones alike.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass
from typing import Any, Literal, Protocol

__all__ = ["ExecutionOutcome", "ModuleReading", "OutcomeStatus", "RobotBackend", "RobotKind"]

RobotKind = Literal["simulated", "hardware", "mixed", "none"]
OutcomeStatus = Literal["succeeded", "failed", "aborted", "interrupted"]


@dataclass(frozen=True)
class ModuleReading:
    """One module's six measured SLG angles (deg, AB..CD); ``None`` where unreadable."""

    slg_deg: tuple[float | None, ...] | None
    ok: bool
    detail: str | None = None
    faults: tuple[str, ...] = ()
    """The faults the module has latched (``ESTOP``, ``DEADMAN``, ``STALL``, ``SENSOR``)."""


@dataclass(frozen=True)
class ExecutionOutcome:
    """How a plan execution ended, and why (``interrupted``: a link was lost or a device
    reset, so what the robot did after the last journal entry is unknown)."""

    status: OutcomeStatus
    error: dict[str, Any] | None = None


class RobotBackend(Protocol):
    """The modules the service drives."""

    @property
    def kind(self) -> RobotKind:
        """Simulated devices, hardware, or both."""

    @property
    def module_ids(self) -> tuple[str, ...]:
        """Every module the backend reaches."""

    def read(self) -> dict[str, ModuleReading]:
        """Measure every module's SLG angles now (a failed module reads ``ok=False``)."""

    def execute(
        self,
        plan: dict[str, Any],
        *,
        on_step: Callable[[dict[str, Any]], None],
        should_abort: Callable[[], bool],
        record_to: str | None = None,
        resume: dict[str, Any] | None = None,
    ) -> ExecutionOutcome:
        """Run ``plan`` to its end (blocking), calling ``on_step`` with each confirmed
        step's journal entry (``"step"``: its index, plus what the bridge records) and
        stopping every motor soon after ``should_abort`` turns true; with ``record_to``
        the execution is recorded into that MCAP file (:mod:`api.recording`). ``resume``
        (a :meth:`hw_bridge.resume.ResumePoint.to_json`) runs only the rest of the plan."""

    def clear_faults(self, modules: list[str] | None = None) -> dict[str, dict[str, Any]]:
        """CLEAR_FAULTS to ``modules`` (all when None): module id -> ``{"cleared":
        [...], "remaining": [...], "error": None | why}``."""

    def estop(self) -> dict[str, str | None]:
        """Every relay of every module off now; module id -> ``None`` or why it failed."""

    def close(self) -> None:
        """Release ports and stop simulated devices."""
