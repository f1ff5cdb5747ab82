"""Inverse kinematics as bounded nonlinear least squares, with several seeded starts.

The caller states the problem as a *batched* residual ``r(Q) -> (B, m)`` for states
``Q`` of shape (B, d): the Jacobian comes from forward differences evaluated in one
batch of ``d + 1`` states (a single forward-kinematics call), and
``scipy.optimize.least_squares`` (trust-region reflective, within the bounds) does
the rest. Constraints enter the residual as penalties on their margins; ``accept``
decides, with the exact predicates, whether a solution counts.

The first start is the given state (the solution nearest the current joint state is
found first); the others perturb it with growing, seeded noise.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass

import numpy as np
import numpy.typing as npt
from scipy.optimize import least_squares

from kinematics._types import FloatArray
from planner.budget import Budget, RunStats

__all__ = ["IkOptions", "solve_ik"]


@dataclass(frozen=True, kw_only=True)
class IkOptions:
    """Effort of one inverse-kinematics call.

    Attributes:
        starts: number of starts (the first is the given state).
        max_nfev: residual evaluations per start (each a Jacobian batch too).
        spread_rad: standard deviation of the last start's perturbation; the others
            grow linearly up to it.
        fd_step: forward-difference step of the Jacobian, in rad.
    """

    starts: int = 6
    max_nfev: int = 40
    spread_rad: float = 0.6
    fd_step: float = 1e-6


class _Stop(Exception):
    """The budget ran out inside the optimiser."""


def solve_ik(
    residual: Callable[[FloatArray], FloatArray],
    q0: npt.ArrayLike,
    *,
    lower: npt.ArrayLike,
    upper: npt.ArrayLike,
    accept: Callable[[FloatArray], bool],
    rng: np.random.Generator,
    options: IkOptions = IkOptions(),
    budget: Budget | None = None,
    stats: RunStats | None = None,
) -> FloatArray | None:
    """The first accepted minimiser of ``|r(q)|^2`` over the starts, or None.

    Args:
        residual: batched residual (B, d) -> (B, m).
        q0: (d,) the first start (clipped into the bounds).
        lower, upper: (d,) bounds.
        accept: the exact test of a candidate solution.
        rng: the source of the perturbed starts.
        options: the effort.
        budget, stats: the run's deadline and counters (one IK call is counted).

    Raises:
        PlanningTimeout, PlanningCancelled: from ``budget``, checked between starts and
            at every residual evaluation.
    """
    lo = np.asarray(lower, dtype=np.float64)
    hi = np.asarray(upper, dtype=np.float64)
    start = np.clip(np.asarray(q0, dtype=np.float64), lo, hi)
    stats = stats if stats is not None else RunStats()
    with stats.timing("ik"):
        try:
            return _multistart(residual, start, lo, hi, accept, rng, options, budget)
        except _Stop:
            pass
    assert budget is not None
    budget.check()
    return None  # pragma: no cover - check() raised


def _multistart(
    residual: Callable[[FloatArray], FloatArray],
    start: FloatArray,
    lo: FloatArray,
    hi: FloatArray,
    accept: Callable[[FloatArray], bool],
    rng: np.random.Generator,
    options: IkOptions,
    budget: Budget | None,
) -> FloatArray | None:
    d = len(start)
    eye = np.eye(d) * options.fd_step
    cache: dict[bytes, tuple[FloatArray, FloatArray]] = {}

    def both(q: FloatArray) -> tuple[FloatArray, FloatArray]:
        k = q.tobytes()
        hit = cache.get(k)
        if hit is None:
            if budget is not None and budget.expired():
                raise _Stop
            batch = np.vstack([q, q + eye])
            r = residual(batch)
            hit = (r[0], ((r[1:] - r[0]) / options.fd_step).T)
            cache.clear()
            cache[k] = hit
        return hit

    def value(q: FloatArray) -> FloatArray:
        return both(q)[0]

    def jacobian(q: FloatArray) -> FloatArray:
        return both(q)[1]

    for s in range(options.starts):
        if budget is not None:
            budget.check()
        if s == 0:
            x0 = start
        else:
            scale = options.spread_rad * s / max(1, options.starts - 1)
            x0 = np.clip(start + rng.normal(0.0, scale, d), lo, hi)
        hi_safe = np.maximum(hi, lo + 1e-12)
        result = least_squares(
            value,
            x0,
            jac=jacobian,
            bounds=(lo, hi_safe),
            method="trf",
            max_nfev=options.max_nfev,
            x_scale=1.0,
        )
        q = np.clip(result.x, lo, hi)
        if accept(q):
            return q
    return None
