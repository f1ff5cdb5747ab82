"""Comparing computed documents: structure exactly, computed numbers within stated tolerances.

Iterative numerics (least squares, inverse kinematics, sampling) land on the same answer to
within their convergence tolerance, but the last digits differ between CPUs and library
builds (SIMD paths of numpy, OpenBLAS and the compiled kernels). A test that compares such a
result with a committed file therefore compares

- structure exactly: keys, list lengths, strings, booleans, integers and ``None``;
- floats within a tolerance chosen by the unit their key names (``_deg``, ``_mm``, ``_s``).

The tolerances are far below anything physical (the AS5600 resolves 0.088 deg; the contact
tolerance is 0.5 mm) and far above the solvers' spread between machines (about 4e-7 deg seen
between an Intel and an AMD machine for the examples' inverse kinematics).
"""

from __future__ import annotations

import math
from collections.abc import Mapping
from dataclasses import dataclass
from typing import Any


@dataclass(frozen=True)
class Tolerances:
    """Absolute tolerances per unit, for floats found in a JSON-like document."""

    angle_deg: float = 1e-4
    length_mm: float = 1e-4
    time_s: float = 1e-6
    other: float = 1e-9  # unitless figures (shares, ratios): relative and absolute

    def for_key(self, key: str) -> tuple[float, float]:
        """``(abs, rel)`` tolerance for a float under ``key`` (the nearest named key)."""
        if key.endswith("_deg"):
            return self.angle_deg, 0.0
        if key.endswith("_mm"):
            return self.length_mm, 0.0
        if key.endswith("_s"):
            return self.time_s, 0.0
        return self.other, self.other


GEOMETRY = Tolerances()
_UNITS = ("_deg", "_mm", "_s")


def _has_unit(key: str) -> bool:
    return key.endswith(_UNITS)


def differences(
    actual: Any, expected: Any, tol: Tolerances = GEOMETRY, *, path: str = "", key: str = ""
) -> list[str]:
    """Every place where ``actual`` differs from ``expected``, as JSON pointers with values.

    Floats (and ints compared with floats) are compared with the tolerance of the nearest
    enclosing key; everything else exactly. ``bool`` is never a number here.
    """
    where = path or "/"
    if isinstance(expected, Mapping):
        if not isinstance(actual, Mapping):
            return [f"{where}: expected an object, got {type(actual).__name__}"]
        out = (
            [f"{where}: keys {sorted(set(actual) ^ set(expected))} differ"]
            if set(actual) != set(expected)
            else []
        )
        for k in sorted(set(actual) & set(expected)):
            # {"slg_deg": {"M_P": [...]}}: ids under a key with a unit keep its unit
            child = key if _has_unit(key) and not _has_unit(str(k)) else str(k)
            out += differences(actual[k], expected[k], tol, path=f"{path}/{k}", key=child)
        return out
    if isinstance(expected, list | tuple):
        if not isinstance(actual, list | tuple) or len(actual) != len(expected):
            return [f"{where}: expected a list of {len(expected)}, got {actual!r:.80}"]
        out = []
        for i, (a, e) in enumerate(zip(actual, expected, strict=True)):
            out += differences(a, e, tol, path=f"{path}/{i}", key=key)
        return out
    numbers = (isinstance(actual, float) or isinstance(expected, float)) and not (
        isinstance(actual, bool) or isinstance(expected, bool)
    )
    if numbers and isinstance(actual, int | float) and isinstance(expected, int | float):
        abs_tol, rel_tol = tol.for_key(key)
        if math.isclose(actual, expected, abs_tol=abs_tol, rel_tol=rel_tol):
            return []
        return [f"{where}: {actual!r} != {expected!r} (tolerance {abs_tol:g})"]
    if type(actual) is not type(expected) or actual != expected:
        return [f"{where}: {actual!r:.80} != {expected!r:.80}"]
    return []


def assert_close_documents(actual: Any, expected: Any, tol: Tolerances = GEOMETRY) -> None:
    """Assert :func:`differences` is empty, listing the first places that differ."""
    diff = differences(actual, expected, tol)
    assert not diff, "documents differ:\n  " + "\n  ".join(diff[:20])
