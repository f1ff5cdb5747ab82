"""A problem found by validation: what is wrong and where, as data.

A problem's place is the sequence of keys and indices from the document's root
(``("connections", 3, "b")``), kept as such: its JSON pointer (RFC 6901) and JSONPath
are spellings of it, made here and never parsed back. Edges render problems from
these records (``modur validate --json``, the service's problem items) and may nest a
document's problems under a key of their own (:meth:`Problem.under`).
"""

from __future__ import annotations

import json
from collections.abc import Sequence
from dataclasses import dataclass
from typing import Any

__all__ = ["Location", "Problem", "json_path", "json_pointer", "problem_lines"]

#: Keys and indices from a document's root; ``()`` is the whole document.
Location = tuple[str | int, ...]


def json_pointer(location: Sequence[str | int]) -> str:
    """The RFC 6901 JSON pointer of ``location``: ``"/connections/3/b"`` (``""`` for
    the whole document); ``~`` and ``/`` in a key are escaped as ``~0`` and ``~1``."""
    return "".join("/" + str(p).replace("~", "~0").replace("/", "~1") for p in location)


def json_path(location: Sequence[str | int]) -> str:
    """The JSONPath of ``location``: ``"$.connections[3].b"`` (``"$"`` for the whole
    document); a key that is not an identifier is quoted, ``$["a b"]``."""
    return "$" + "".join(
        f"[{p}]" if isinstance(p, int) else f".{p}" if p.isidentifier() else f"[{json.dumps(p)}]"
        for p in location
    )


@dataclass(frozen=True, slots=True)
class Problem:
    """One validation finding.

    Attributes:
        location: where, as keys and indices from the document's root
            (``("connections", 3, "b")``); ``()`` for the whole document.
        message: what is wrong, naming module ids, connectors and constraints.
        code: a stable machine-readable kind, e.g. ``"unknown_module"``.
    """

    location: Location
    message: str
    code: str

    @property
    def pointer(self) -> str:
        """The place as an RFC 6901 JSON pointer (``"/connections/3/b"``)."""
        return json_pointer(self.location)

    @property
    def path(self) -> str:
        """The place as a JSONPath (``"$.connections[3].b"``)."""
        return json_path(self.location)

    def under(self, *prefix: str | int) -> Problem:
        """The same problem in a document nested at ``prefix`` (a request's ``start``)."""
        return Problem((*prefix, *self.location), self.message, self.code)

    def to_json(self) -> dict[str, Any]:
        """``{"pointer", "path", "code", "message"}``, as ``modur validate --json`` prints."""
        return {
            "pointer": self.pointer,
            "path": self.path,
            "code": self.code,
            "message": self.message,
        }

    def __str__(self) -> str:
        return f"{self.path}: {self.message}"


def problem_lines(problems: Sequence[Problem]) -> list[str]:
    """The problems as the strings a :class:`~topology.errors.ConfigurationError` holds."""
    return [str(p) for p in problems]
