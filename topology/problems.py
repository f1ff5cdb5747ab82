"""A problem found by validation: what is wrong and where."""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass

__all__ = ["Problem", "problem_lines"]


@dataclass(frozen=True, slots=True)
class Problem:
    """One validation finding.

    Attributes:
        path: where, as a JSON path into the configuration document
            (``"$.connections[3].b"``), or ``"$"`` for the whole file.
        message: what is wrong, naming module ids, connectors and constraints.
        code: a stable machine-readable kind, e.g. ``"unknown_module"``.
    """

    path: str
    message: str
    code: str

    def __str__(self) -> str:
        return f"{self.path}: {self.message}"


def problem_lines(problems: Sequence[Problem]) -> list[str]:
    """The problems as the strings a :class:`~topology.errors.ConfigurationError` holds."""
    return [str(p) for p in problems]
