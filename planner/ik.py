"""Inverse kinematics as bounded nonlinear least squares, with several seeded starts.

The caller states the problem as a *batched* residual ``r(Q) -> (B, m)`` for states
``Q`` of shape (B, d): the Jacobian comes from forward differences evaluated in one
batch of ``d + 1`` states (a single forward-kinematics call), and a bounded
Levenberg-Marquardt iteration (:func:`_levenberg_marquardt`: damped Gauss-Newton steps
projected into the bounds, variables pushed against a bound held there) does the
rest for the perturbed starts. The first start keeps ``scipy.optimize.least_squares``
(trust-region reflective): the solution it finds from the current state is the nearest
one, and plans built on those needed fewer detours than on the damped iteration's
(measured on the random walks). scipy's method on every start was the planner's
solver before; its per-iteration overhead (an SVD and Python bookkeeping, about 3 ms
an iteration for 20 variables) was most of the planner's inverse-kinematics time. Constraints
enter the residual as penalties on their margins; ``accept`` decides, with the exact
predicates, whether a solution counts.

The first start is the given state (the solution nearest the current joint state is
found first); the others perturb it with growing, seeded noise.
"""

from __future__ import annotations

import math
from collections.abc import Callable
from dataclasses import dataclass

import numpy as np
import numpy.typing as npt

from kinematics._types import FloatArray
from planner.budget import Budget, RunStats

__all__ = ["IkOptions", "IkOutcome", "solve_ik"]


@dataclass(frozen=True, kw_only=True)
class IkOptions:
    """Effort of one inverse-kinematics call.

    Attributes:
        starts: number of starts (the first is the given state).
        max_nfev: residual evaluations per start.
        spread_rad: standard deviation of the widest start's perturbation; the
            starts grow linearly up to it over ``spread_starts`` starts, then stay.
        fd_step: forward-difference step of the Jacobian, in rad.
        give_up_after: starts after which a hopeless problem is abandoned ...
        give_up_score: ... when the best ``score`` so far is still above this.
        trust_region_only: every start on scipy's trust-region method, none on the
            damped iteration (for callers that report the best state found: a target
            out of reach is reported by its nearest state, which scipy's method
            approaches more closely from far starts).
    """

    starts: int = 14
    max_nfev: int = 40
    spread_rad: float = 0.6
    spread_starts: int = 5
    fd_step: float = 1e-6
    give_up_after: int = 5
    trust_region_only: bool = False
    give_up_score: float = 15.0


@dataclass(frozen=True)
class IkOutcome:
    """The accepted solution (or None), and the best state seen by ``score``."""

    q: FloatArray | None
    best_q: FloatArray
    best_score: float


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
    score: Callable[[FloatArray], float] | None = None,
    options: IkOptions = IkOptions(),
    budget: Budget | None = None,
    stats: RunStats | None = None,
) -> IkOutcome:
    """Minimise ``|r(q)|^2`` from several starts until ``accept`` takes a solution.

    Args:
        residual: batched residual (B, d) -> (B, m).
        q0: (d,) the first start (clipped into the bounds).
        lower, upper: (d,) bounds.
        accept: the exact test of a candidate solution.
        rng: the source of the perturbed starts.
        score: how far a solution is from the target (smaller is better; default the
            residual norm); decides ``best_q`` and giving up.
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
            return _multistart(residual, start, (lo, hi), accept, score, rng, options, budget)
        except _Stop:
            pass
    assert budget is not None
    budget.check()
    raise AssertionError("unreachable")  # pragma: no cover - check() raised


def _multistart(
    residual: Callable[[FloatArray], FloatArray],
    start: FloatArray,
    box: tuple[FloatArray, FloatArray],
    accept: Callable[[FloatArray], bool],
    score: Callable[[FloatArray], float] | None,
    rng: np.random.Generator,
    options: IkOptions,
    budget: Budget | None,
) -> IkOutcome:
    # scipy.optimize takes about 0.45 s to import: a plan that the checks before the
    # search refuse (``modur plan`` of an impossible goal) does not wait for it
    from scipy.optimize import least_squares

    lo, hi = box
    d = len(start)
    eye = np.eye(d) * options.fd_step
    last: dict[bytes, FloatArray] = {}

    def value(q: FloatArray) -> FloatArray:
        k = q.tobytes()
        if k not in last:
            if budget is not None and budget.expired():
                raise _Stop
            last.clear()
            last[k] = residual(q[None])[0]
        return last[k]

    def jacobian(q: FloatArray) -> FloatArray:
        r0 = value(q)
        r = residual(q + eye)
        jac: FloatArray = ((r - r0) / options.fd_step).T
        return jac

    def scored(q: FloatArray) -> float:
        return score(q) if score is not None else float(np.linalg.norm(value(q)))

    best_q, best = start, math.inf
    hi_safe = np.maximum(hi, lo + 1e-12)
    for s in range(options.starts):
        if budget is not None:
            budget.check()
        if s >= options.give_up_after and best > options.give_up_score:
            break
        if s == 0:
            x0 = start
        else:
            scale = options.spread_rad * min(1.0, s / max(1, options.spread_starts))
            x0 = np.clip(start + rng.normal(0.0, scale, d), lo, hi)
        if s == 0 or options.trust_region_only:  # the trust-region method
            x = least_squares(
                value,
                x0,
                jac=jacobian,
                bounds=(lo, hi_safe),
                method="trf",
                max_nfev=options.max_nfev,
                x_scale=1.0,
            ).x
        else:  # the perturbed starts: the cheaper damped iteration
            x = _levenberg_marquardt(value, jacobian, x0, lo, hi_safe, options.max_nfev)
        q = np.clip(x, lo, hi)
        if accept(q):
            return IkOutcome(q, q, scored(q))
        sc = scored(q)
        if sc < best:
            best_q, best = q, sc
    return IkOutcome(None, best_q, best)


def _levenberg_marquardt(
    value: Callable[[FloatArray], FloatArray],
    jacobian: Callable[[FloatArray], FloatArray],
    x0: FloatArray,
    lo: FloatArray,
    hi: FloatArray,
    max_nfev: int,
) -> FloatArray:
    """Minimise ``|value(x)|^2`` within the bounds from ``x0``; at most ``max_nfev``
    residual evaluations (the Jacobian's not counted, as scipy counts them).

    Each iteration solves ``(J^T J + lam s I) dx = -J^T r`` (``s`` the mean of the
    diagonal of ``J^T J``: Levenberg's damping, which found more solutions here than
    Marquardt's per-variable scaling), clips the step into the bounds and keeps it when
    the cost falls (then ``lam`` shrinks fivefold), else grows ``lam`` threefold and
    tries again. Stops when the cost, the step or the relative
    decrease becomes negligible (scipy's default tolerances, 1e-8).
    """
    x = x0.copy()
    r = value(x)
    cost = float(r @ r)
    nfev, lam = 1, 1e-5
    while nfev < max_nfev and cost > 1e-16:
        jac = jacobian(x)
        grad = jac.T @ r
        normal = jac.T @ jac
        damping = np.eye(len(x)) * max(float(np.trace(normal)) / len(x), 1e-9)
        improved = False
        # variables held at a bound that the descent pushes against stay there (an
        # active set): the others take the damped step
        blocked = ((x <= lo) & (grad > 0.0)) | ((x >= hi) & (grad < 0.0))
        free = ~blocked
        while nfev < max_nfev:
            step = np.zeros_like(x)
            try:
                sub = normal[np.ix_(free, free)] + lam * damping[np.ix_(free, free)]
                step[free] = np.linalg.solve(sub, -grad[free])
            except np.linalg.LinAlgError:
                lam *= 10.0
                continue
            x_new = np.clip(x + step, lo, hi)
            moved = x_new - x
            if float(np.linalg.norm(moved)) <= 1e-8 * (1e-8 + float(np.linalg.norm(x))):
                return x  # the step vanished: a minimum (or a corner of the bounds)
            r_new = value(x_new)
            nfev += 1
            cost_new = float(r_new @ r_new)
            if cost_new < cost:
                decrease = (cost - cost_new) / cost
                x, r, cost = x_new, r_new, cost_new
                lam = max(lam / 5.0, 1e-12)
                improved = True
                if decrease < 1e-8:
                    return x
                break
            lam *= 3.0
            if lam > 1e12:
                return x
        if not improved:
            break
    return x
