"""A compact text notation for a topology: one connection per token.

::

    base>A.D  A.B>B.D@90  A.C>C.D  C.A>D.D@180~

is a dock ``base`` (at the origin) holding module ``A`` by its connector D, ``B`` on
``A``'s B at a deflection of 90 deg, ``C`` on ``A``'s C, and ``D`` on ``C``'s A at 180
deg, released. The grammar (whitespace separates tokens, ``#`` starts a comment that
runs to the end of the line)::

    notation   = { token }
    token      = connection | dock | module
    connection = end ">" end [ "@" deflection ] [ "~" ]
    end        = dock-id | module-id "." connector
    connector  = "A" | "B" | "C" | "D"
    deflection = integer                      (degrees, a multiple of 90; default 0)
    dock       = dock-id "=" vector [ "z" vector ] [ "x" vector ]
    vector     = "(" number "," number "," number ")"      (mm; axes need not be unit)
    module     = module-id                    (a module, listed before its connections)

``~`` marks a released connection (default locked). An end without a connector is a
dock; a dock used without being declared sits at the origin with the default axes
(``z`` up, ``x`` along the world x), which only one dock can. Ids are those of the
file format (letters, digits and ``_ . : -``) and must not end in ``.A`` .. ``.D``.
Modules and docks come in the order of their first appearance. The notation holds a
topology only: the document it gives has no joint states (a topology-only goal, or
the input of realisation).

:func:`parse_notation` reports every error at once, each with its line and column;
:func:`format_notation` writes a document back (``parse_notation(format_notation(d))``
has the same topology as ``d``).
"""

from __future__ import annotations

import math
import re
from dataclasses import dataclass

from topology.document import (
    FORMAT_NAME,
    FORMAT_VERSION,
    ConfigurationDocument,
    ConnectionSpec,
    DockEnd,
    DockSpec,
    ModuleEnd,
    ModuleSpec,
)
from topology.errors import ConfigurationFormatError, StructureError
from topology.problems import Problem
from topology.structure import structure_problems

__all__ = ["NotationError", "format_notation", "looks_like_notation", "parse_notation"]

_ID = r"[A-Za-z0-9_.:-]+"
_NUM = r"[-+]?(?:\d+\.?\d*|\.\d+)(?:[eE][-+]?\d+)?"
_VEC = rf"\(\s*({_NUM})\s*,\s*({_NUM})\s*,\s*({_NUM})\s*\)"
_CONNECTION = re.compile(rf"^({_ID})>({_ID})(?:@([-+]?\d+))?(~?)$")
_DOCK = re.compile(rf"^({_ID})={_VEC}(?:z{_VEC})?(?:x{_VEC})?$")
_MODULE = re.compile(rf"^{_ID}$")
_END = re.compile(rf"^({_ID})\.([ABCD])$")
_BAD_END = re.compile(rf"^{_ID}\.[A-Za-z]$")
_TOKEN = re.compile(r"\S+")


class NotationError(ConfigurationFormatError):
    """Text that is not the notation; ``problems`` lists every error with its place."""

    def __init__(self, message: str, problems: list[str]) -> None:
        super().__init__(message + ":\n  " + "\n  ".join(problems))
        self.problems = problems


@dataclass
class _Reader:
    """What the tokens declared so far, in order of first appearance."""

    docks: dict[str, DockSpec]
    declared: set[str]
    modules: dict[str, str]  # id -> place of first appearance
    connections: list[ConnectionSpec]
    places: list[str]  # place of each connection token
    errors: list[str]


def looks_like_notation(text: str | bytes) -> bool:
    """True when ``text`` is not JSON (its first non-blank character is not ``{``)."""
    if isinstance(text, bytes):
        text = text.decode("utf-8", errors="replace")
    return not text.lstrip().startswith(("{", "["))


def _tokens(text: str) -> list[tuple[str, str]]:
    out = []
    for lineno, line in enumerate(text.splitlines(), start=1):
        line = line.split("#", 1)[0]
        for m in _TOKEN.finditer(line):
            out.append((m.group(0), f"line {lineno} column {m.start() + 1}"))
    return out


def _vector(groups: tuple[str | None, ...], default: list[float]) -> list[float]:
    if groups[0] is None:
        return list(default)
    return [float(g) for g in groups if g is not None]


def _end(reader: _Reader, text: str, place: str) -> ModuleEnd | DockEnd:
    m = _END.match(text)
    if m is None and _BAD_END.match(text):
        reader.errors.append(f"{place}: {text!r}: unknown connector (A, B, C or D)")
        return DockEnd(dock=text)
    if m is None:
        if text not in reader.docks:
            reader.docks[text] = DockSpec(id=text, position_mm=[0.0, 0.0, 0.0])
        return DockEnd(dock=text)
    reader.modules.setdefault(m.group(1), place)
    return ModuleEnd(module=m.group(1), connector=m.group(2))


def _read(reader: _Reader, token: str, place: str) -> None:
    if m := _CONNECTION.match(token):
        deflection = int(m.group(3) or 0)
        if deflection % 90:
            reader.errors.append(
                f"{place}: {token!r}: deflection {deflection} is not a multiple of 90"
            )
        a, b = _end(reader, m.group(1), place), _end(reader, m.group(2), place)
        reader.connections.append(
            ConnectionSpec(a=a, b=b, deflection_deg=deflection % 360, locked=m.group(4) != "~")
        )
        reader.places.append(place)
    elif m := _DOCK.match(token):
        dock_id, groups = m.group(1), m.groups()[1:]
        if dock_id in reader.declared or dock_id in reader.docks:
            reader.errors.append(f"{place}: dock {dock_id!r} is declared after its first use")
            return
        reader.declared.add(dock_id)
        reader.docks[dock_id] = DockSpec(
            id=dock_id,
            position_mm=_vector(groups[0:3], [0.0, 0.0, 0.0]),
            z_axis=_vector(groups[3:6], [0.0, 0.0, 1.0]),
            x_axis=_vector(groups[6:9], [1.0, 0.0, 0.0]),
        )
    elif _MODULE.match(token) and not _END.match(token):
        reader.modules.setdefault(token, place)
    else:
        reader.errors.append(
            f"{place}: {token!r} is not a connection (END>END[@DEG][~]), a dock "
            "(ID=(x,y,z)[z(..)][x(..)]) or a module id"
        )


def parse_notation(text: str, *, name: str | None = None) -> ConfigurationDocument:
    """The topology-only document the notation ``text`` describes.

    Raises:
        NotationError: tokens that do not parse, every one with its line and column.
        StructureError: a topology with structural problems (a connector used twice,
            a module not linked to a dock, ...), every one with its line and column.
    """
    reader = _Reader({}, set(), {}, [], [], [])
    for token, place in _tokens(text):
        _read(reader, token, place)
    undeclared = [d for d in reader.docks if d not in reader.declared]
    for extra in undeclared[1:]:
        reader.errors.append(
            f"dock {extra!r}: only one dock can be left at the origin; declare it as "
            f"{extra}=(x,y,z)"
        )
    overlap = sorted(set(reader.docks) & set(reader.modules))
    if reader.errors or overlap:
        reader.errors += [
            f"{reader.modules[i]}: {i!r} is both a dock and a module" for i in overlap
        ]
        raise NotationError("not a topology in the notation", reader.errors)
    try:
        document = ConfigurationDocument(
            format=FORMAT_NAME,
            version=FORMAT_VERSION,
            name=name,
            docks=list(reader.docks.values()),
            modules=[ModuleSpec(id=m) for m in reader.modules],
            connections=reader.connections,
        )
    except ValueError as exc:  # an id the file format refuses (too long)
        raise NotationError("not a topology in the notation", [str(exc)]) from exc
    problems = structure_problems(document)
    if problems:
        lines = [f"{_place(p, reader)}: {_placed(p.message, reader)}" for p in problems]
        raise StructureError(f"the topology has {len(lines)} structural problem(s)", lines)
    return document


def _place(problem: Problem, reader: _Reader) -> str:
    """The line and column of the token a problem of the document comes from."""
    match problem.location:
        case ("connections", int(index), *_):
            return reader.places[index]
        case ("modules", int(index), *_):
            return list(reader.modules.values())[index]
    return problem.path


def _placed(message: str, reader: _Reader) -> str:
    """The message with JSON paths of connections replaced by their tokens' places."""
    return re.sub(
        r"\$\.connections\[(\d+)\](?:\.[ab])?",
        lambda m: f"the token at {reader.places[int(m.group(1))]}",
        message,
    )


def _number(value: float) -> str:
    text = format(value, ".12g")
    return "0" if text == "-0" else text


def _vec(values: list[float]) -> str:
    return "(" + ",".join(_number(v) for v in values) + ")"


def _end_text(end: ModuleEnd | DockEnd) -> str:
    return end.dock if isinstance(end, DockEnd) else f"{end.module}.{end.connector}"


def format_notation(document: ConfigurationDocument) -> str:
    """The notation of a document's topology (joint states and addresses are left out).

    Raises:
        StructureError: an id that the notation cannot carry (ending in ``.A`` .. ``.D``
            for a dock, or ids the notation would read otherwise).
    """
    tokens: list[str] = []
    origin = [
        d
        for d in document.docks
        if d.position_mm == [0.0, 0.0, 0.0] and d.z_axis == [0, 0, 1] and d.x_axis == [1, 0, 0]
    ]
    implicit = origin[0].id if len(origin) == 1 and document.docks[0] is origin[0] else None
    for dock in document.docks:
        if _END.match(dock.id):
            raise StructureError(f"dock {dock.id!r}: an id ending in .A .. .D reads as a module")
        if dock.id == implicit:
            continue
        text = f"{dock.id}={_vec(dock.position_mm)}"
        if dock.z_axis != [0.0, 0.0, 1.0]:
            text += f"z{_vec(dock.z_axis)}"
        if dock.x_axis != [1.0, 0.0, 0.0]:
            text += f"x{_vec(dock.x_axis)}"
        tokens.append(text)
    seen: list[str] = []
    for conn in document.connections:
        for end in (conn.a, conn.b):
            if isinstance(end, ModuleEnd) and end.module not in seen:
                seen.append(end.module)
    ids = [m.id for m in document.modules]
    if seen != ids:
        tokens += ids
    for conn in document.connections:
        text = f"{_end_text(conn.a)}>{_end_text(conn.b)}"
        quarters = round(conn.deflection_deg / 90.0) % 4
        if not math.isclose(conn.deflection_deg % 360.0, 0.0):
            text += f"@{90 * quarters}"
        tokens.append(text + ("" if conn.locked else "~"))
    return " ".join(tokens) + "\n"
