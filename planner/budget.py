"""Budgets of a planning run: a deadline, a cancellation callable, and the statistics.

One :class:`Budget` travels through a run: the search checks it between expansions,
inverse kinematics between iterations and starts, OMPL through a termination
condition built from :meth:`Budget.expired`. :class:`RunStats` counts what the run
spent where.

>>> b = Budget(max_time_s=10.0)
>>> b.expired(), b.remaining_s() > 9.0
(False, True)
"""

from __future__ import annotations

import math
import time
from collections.abc import Callable, Iterator
from contextlib import contextmanager
from dataclasses import dataclass, field
from typing import Any

from topology.errors import PlanningCancelled, PlanningTimeout

__all__ = ["Budget", "RunStats"]


class Budget:
    """A deadline ``max_time_s`` after construction and an optional ``should_stop``.

    Args:
        max_time_s: wall-clock allowance in s (None: no limit).
        should_stop: called now and then; True cancels the run.
        clock: a monotonic clock in s (tests pass a fake one).
    """

    def __init__(
        self,
        *,
        max_time_s: float | None = None,
        should_stop: Callable[[], bool] | None = None,
        clock: Callable[[], float] = time.monotonic,
    ) -> None:
        if max_time_s is not None and not (math.isfinite(max_time_s) and max_time_s > 0):
            raise ValueError(f"max_time_s must be finite and > 0, got {max_time_s}")
        self._clock = clock
        self._start = clock()
        self.max_time_s = max_time_s
        self._should_stop = should_stop
        self._cancelled = False

    def elapsed_s(self) -> float:
        return self._clock() - self._start

    def remaining_s(self) -> float:
        """Seconds left (``inf`` without a limit, never below 0)."""
        if self.max_time_s is None:
            return math.inf
        return max(0.0, self.max_time_s - self.elapsed_s())

    def cancelled(self) -> bool:
        """Whether ``should_stop`` has asked to stop (sticky once True)."""
        if not self._cancelled and self._should_stop is not None and self._should_stop():
            self._cancelled = True
        return self._cancelled

    def expired(self) -> bool:
        """True once the time is up or the run is cancelled."""
        return self.cancelled() or self.remaining_s() <= 0.0

    def check(self) -> None:
        """Raise when the run must stop.

        Raises:
            PlanningCancelled: ``should_stop`` returned True.
            PlanningTimeout: the time limit ran out.
        """
        if self.cancelled():
            raise PlanningCancelled("planning was cancelled by the caller")
        if self.remaining_s() <= 0.0:
            raise PlanningTimeout(f"the time limit of {self.max_time_s:g} s ran out")


@dataclass
class RunStats:
    """Counters of one planning run (times in s)."""

    nodes_expanded: int = 0
    nodes_generated: int = 0
    nodes_rejected: int = 0
    ik_calls: int = 0
    ik_time_s: float = 0.0
    ompl_calls: int = 0
    ompl_time_s: float = 0.0
    extra: dict[str, float] = field(default_factory=dict)

    @contextmanager
    def timing(self, what: str) -> Iterator[None]:
        """Count one call of ``what`` ("ik" or "ompl") and add its time."""
        t0 = time.perf_counter()
        try:
            yield
        finally:
            dt = time.perf_counter() - t0
            setattr(self, f"{what}_calls", getattr(self, f"{what}_calls") + 1)
            setattr(self, f"{what}_time_s", getattr(self, f"{what}_time_s") + dt)

    def as_dict(self) -> dict[str, Any]:
        out: dict[str, Any] = {
            "nodes_expanded": self.nodes_expanded,
            "nodes_generated": self.nodes_generated,
            "nodes_rejected": self.nodes_rejected,
            "ik_calls": self.ik_calls,
            "ik_time_s": self.ik_time_s,
            "ompl_calls": self.ompl_calls,
            "ompl_time_s": self.ompl_time_s,
        }
        out.update(self.extra)
        return out
