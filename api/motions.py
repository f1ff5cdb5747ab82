"""Motion requests at the edges (command line, service): targets in degrees and mm.

A target as JSON data (``modur reach --targets FILE``, ``POST /motions``)::

    {"position_mm": [x, y, z], "axis": [x, y, z], "x_axis": [x, y, z] | null,
     "position_tol_mm": 1.0, "axis_tol_deg": 1.0, "x_tol_deg": 1.0}

``axis`` (null: any direction, the position alone), ``x_axis`` (null: any turn
about the axis) and the tolerances are optional (defaults:
:data:`planner.reach_target.DEFAULT_POSITION_TOL_MM` and ``DEFAULT_ANGLE_TOL_RAD``,
1 mm and 1 deg). :func:`run_reach` is the one call both edges make.
"""

from __future__ import annotations

from collections.abc import Callable, Sequence
from typing import Any

import numpy as np

from topology.configuration import Configuration
from topology.errors import InputError
from topology.plan import PlanDocument
from topology.units import deg_to_rad

__all__ = ["TARGET_KEYS", "parse_end", "run_reach", "target_from_data", "targets_from_data"]

TARGET_KEYS = frozenset(
    {"position_mm", "axis", "x_axis", "position_tol_mm", "axis_tol_deg", "x_tol_deg"}
)


def parse_end(text: str) -> tuple[str, str]:
    """``"m4.C"`` -> ``("m4", "C")``.

    Raises:
        InputError: not MODULE.CONNECTOR with a connector A..D.
    """
    module, dot, connector = text.rpartition(".")
    if not dot or not module or connector not in ("A", "B", "C", "D"):
        raise InputError(
            f"{text!r}: a connector is MODULE.CONNECTOR, the connector one of A, B, C, D "
            "(e.g. m4.C)"
        )
    return module, connector


def _vector(value: Any, where: str) -> list[float]:
    if (
        not isinstance(value, list | tuple)
        or len(value) != 3
        or not all(isinstance(x, int | float) and not isinstance(x, bool) for x in value)
    ):
        raise InputError(f"{where}: three numbers expected, got {value!r}")
    return [float(x) for x in value]


def target_from_data(data: Any, where: str = "target") -> Any:
    """A :class:`planner.reach_target.ReachTarget` from JSON data (degrees, mm).

    Raises:
        InputError: a missing or unknown key, a value of the wrong shape (naming
            ``where`` and the key).
    """
    from planner.reach_target import DEFAULT_ANGLE_TOL_RAD, DEFAULT_POSITION_TOL_MM, ReachTarget

    if not isinstance(data, dict):
        raise InputError(f"{where}: an object expected, got {type(data).__name__}")
    unknown = sorted(set(data) - TARGET_KEYS)
    if unknown:
        raise InputError(f"{where}: unknown key(s) {unknown}; known: {sorted(TARGET_KEYS)}")
    if "position_mm" not in data:
        raise InputError(f"{where}.position_mm: missing")
    axis, x_axis = data.get("axis"), data.get("x_axis")
    tols: dict[str, float] = {}
    for key, name, default in (
        ("position_tol_mm", "position_tol_mm", DEFAULT_POSITION_TOL_MM),
        ("axis_tol_deg", "axis_tol_rad", DEFAULT_ANGLE_TOL_RAD),
        ("x_tol_deg", "x_tol_rad", DEFAULT_ANGLE_TOL_RAD),
    ):
        value = data.get(key)
        if value is None:
            tols[name] = default
            continue
        if not isinstance(value, int | float) or isinstance(value, bool):
            raise InputError(f"{where}.{key}: a number expected, got {value!r}")
        tols[name] = float(value) if key.endswith("_mm") else deg_to_rad(float(value))
    try:
        return ReachTarget(
            np.array(_vector(data["position_mm"], f"{where}.position_mm")),
            None if axis is None else np.array(_vector(axis, f"{where}.axis")),
            None if x_axis is None else np.array(_vector(x_axis, f"{where}.x_axis")),
            **tols,
        )
    except InputError as exc:
        raise InputError(f"{where}: {exc}") from exc


def targets_from_data(data: Any, where: str = "targets") -> list[Any]:
    """A list of targets (a trajectory) from a JSON array, or one object."""
    if isinstance(data, dict):
        return [target_from_data(data, where)]
    if not isinstance(data, list) or not data:
        raise InputError(f"{where}: a non-empty array of targets expected")
    return [target_from_data(t, f"{where}[{i}]") for i, t in enumerate(data)]


def run_reach(
    start: Configuration,
    end: str,
    targets: Sequence[Any],
    options: dict[str, Any],
    *,
    should_stop: Callable[[], bool] | None = None,
    progress: Callable[[dict[str, Any]], None] | None = None,
) -> PlanDocument:
    """:func:`planner.reach.reach` with options as plain data (``seed``,
    ``time_limit_s``, ``max_modules``, ``ompl_planner``; missing ones default)."""
    from planner.reach import ReachOptions, reach

    module, connector = parse_end(end)
    given = {k: options.get(k) for k in ("seed", "time_limit_s", "max_modules", "ompl_planner")}
    reach_options = ReachOptions(**{k: v for k, v in given.items() if v is not None})
    return reach(
        start,
        module,
        connector,
        targets,
        reach_options,
        should_stop=should_stop,
        progress=progress,
    )
