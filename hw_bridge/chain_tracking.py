"""Several simulated modules driven together through a sequence of joint-state goals.

The multi-module form of the tracking loop of :mod:`hw_bridge.helix`: in-process
simulated modules on a virtual clock, each calibrated at its start angles; for every
goal, HAPID with global control drives all of them at once (one ``run_loop``), then
the mechanisms' actual SLG angles (the paper's IMU: the equilibrium pose of the
simulated compliance) and the sensors' readings are recorded.
"""

from __future__ import annotations

from collections.abc import Callable, Mapping, Sequence
from dataclasses import dataclass

import numpy as np
import numpy.typing as npt

from .control import run_loop
from .hapid import DEFAULT_HAPID, HapidRun, HapidSettings
from .sim.fleet import SimModuleSpec, virtual_clients
from .sim.mechanics import ModuleMechanics
from .transport import VirtualClock

__all__ = ["TrackingRun", "track_goals"]

FloatArray = npt.NDArray[np.float64]


@dataclass(frozen=True)
class TrackingRun:
    """Per goal and module (in ``module_ids`` order): actual and sensed SLG angles (rad)."""

    module_ids: tuple[str, ...]
    actual_slg_rad: FloatArray  # (goals, M, 6)
    sensed_slg_rad: FloatArray  # (goals, M, 6)
    duration_s: float


def track_goals(
    start_slg_rad: Mapping[str, npt.ArrayLike],
    goals: Sequence[Mapping[str, npt.ArrayLike]],
    *,
    seed: int = 0,
    settings: HapidSettings = DEFAULT_HAPID,
    on_goal: Callable[[int], None] | None = None,
) -> TrackingRun:
    """Drive the modules of ``start_slg_rad`` through ``goals`` (module id -> six SLG
    angles in rad; a module missing from a goal holds)."""
    ids = tuple(start_slg_rad)
    start = {m: np.asarray(start_slg_rad[m], dtype=float) for m in ids}
    clock = VirtualClock()
    specs = [SimModuleSpec(m, start[m]) for m in ids]
    clients, engines = virtual_clients(specs, clock, seed=seed, reference=start)
    actual, sensed = [], []
    t0 = clock.now()
    for k, goal in enumerate(goals):
        runs = {}
        for m, target in goal.items():
            reading = clients[m].read()
            runs[m] = HapidRun(
                m,
                reading.slg_rad,
                np.asarray(target, dtype=float),
                fitted=clients[m].fitted[:6],
                settings=settings,
            )
        final = run_loop(clients, runs, clock=clock, tick_s=settings.tick_s)
        row_a, row_s = [], []
        for m in ids:
            mechanics = engines[m].mechanics
            assert isinstance(mechanics, ModuleMechanics)
            row_a.append(mechanics.slg())
            row_s.append(final[m] if m in final else clients[m].read().slg_rad)
        actual.append(row_a)
        sensed.append(row_s)
        if on_goal is not None:
            on_goal(k)
    return TrackingRun(ids, np.asarray(actual), np.asarray(sensed), clock.now() - t0)
