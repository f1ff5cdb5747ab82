"""Shared helpers of the benchmarks: one core, medians of repeated runs."""

from __future__ import annotations

import os

# One core: set before numba is imported anywhere.
os.environ["NUMBA_NUM_THREADS"] = "1"

import statistics
import time
from collections.abc import Callable
from typing import TypeVar

T = TypeVar("T")

__all__ = ["median_time", "timed"]


def timed(fn: Callable[[], T]) -> tuple[float, T]:
    """(seconds, result) of one call."""
    t0 = time.perf_counter()
    out = fn()
    return time.perf_counter() - t0, out


def median_time(fn: Callable[[], object], runs: int) -> float:
    """Median wall time of ``runs`` calls, after one warm-up call."""
    fn()
    return statistics.median(timed(fn)[0] for _ in range(runs))
