"""Reading a plan document for execution: the fields the robot needs, checked.

The document itself is :class:`topology.plan.PlanDocument`; its start configuration
is read here only as far as execution needs it: the modules' ids, their SLG angles
and, optionally, the serial port (``address``) each module sits on.
"""

from __future__ import annotations

import json
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np
import numpy.typing as npt
from pydantic import BaseModel, ConfigDict, Field, ValidationError

from kinematics.constants import CONNECTORS, SLG_NAMES, TABLE_I
from topology.errors import ConfigurationError, ConfigurationFormatError
from topology.plan import PlanDocument, PlanStep
from topology.units import deg_to_rad, rad_to_deg

__all__ = ["ExecutablePlan", "StartModule", "load_plan", "parse_plan"]


class StartModule(BaseModel):
    """One module of the start configuration (other fields are ignored here)."""

    model_config = ConfigDict(extra="ignore", frozen=True)
    id: str = Field(min_length=1)
    slg_deg: list[float] = Field(min_length=6, max_length=6)
    address: str | None = None


class _StartConfiguration(BaseModel):
    model_config = ConfigDict(extra="ignore", frozen=True)
    modules: list[StartModule] = Field(min_length=1)


@dataclass(frozen=True)
class ExecutablePlan:
    """A checked plan: the document, its start modules and per-module start angles."""

    document: PlanDocument
    modules: tuple[StartModule, ...]

    @property
    def module_ids(self) -> tuple[str, ...]:
        return tuple(m.id for m in self.modules)

    @property
    def steps(self) -> list[PlanStep]:
        return self.document.steps

    def start_slg_rad(self) -> dict[str, npt.NDArray[np.float64]]:
        return {m.id: deg_to_rad(np.array(m.slg_deg, dtype=float)) for m in self.modules}

    def addresses(self) -> dict[str, str]:
        return {m.id: m.address for m in self.modules if m.address}


def _path(loc: tuple[int | str, ...]) -> str:
    out = ""
    for part in loc:
        out += f"[{part}]" if isinstance(part, int) else (f".{part}" if out else str(part))
    return out


def parse_plan(data: Any, *, source: str = "plan") -> ExecutablePlan:
    """Check a decoded plan document for execution.

    Raises:
        ConfigurationFormatError: the document does not have the plan's shape (the
            message gives the JSON path).
        ConfigurationError: waypoints name modules the start does not have, or a
            step's connectors are not A..D.
    """
    try:
        document = PlanDocument.model_validate(data)
    except ValidationError as exc:
        first = exc.errors()[0]
        raise ConfigurationFormatError(f"{source}: {_path(first['loc'])}: {first['msg']}") from exc
    try:
        start = _StartConfiguration.model_validate(document.start)
    except ValidationError as exc:
        first = exc.errors()[0]
        where = _path(("start", *first["loc"]))
        raise ConfigurationFormatError(f"{source}: {where}: {first['msg']}") from exc
    problems = _problems(document, start)
    if problems:
        raise ConfigurationError(f"{source}: the plan cannot be executed", problems)
    return ExecutablePlan(document, tuple(start.modules))


def _problems(document: PlanDocument, start: _StartConfiguration) -> list[str]:
    ids = [m.id for m in start.modules]
    problems = [
        f"start.modules: module id {i!r} appears twice" for i in set(ids) if ids.count(i) > 1
    ]
    known = set(ids)
    lo, hi = rad_to_deg(TABLE_I.delta_min_rad), rad_to_deg(TABLE_I.delta_max_rad)
    for k, module in enumerate(start.modules):
        for j, angle in enumerate(module.slg_deg):
            if not lo - 1e-6 <= angle <= hi + 1e-6:
                problems.append(
                    f"start.modules[{k}].slg_deg[{j}]: SLG_{SLG_NAMES[j]} of "
                    f"{module.id} is {angle:g} deg, outside {lo:g}..{hi:g}"
                )
    for i, step in enumerate(document.steps):
        for w, waypoint in enumerate(step.waypoints):
            for mid in waypoint.slg_deg:
                if mid not in known:
                    problems.append(f"steps[{i}].waypoints[{w}].slg_deg: unknown module {mid!r}")
        for change_name in ("connect", "release"):
            change = getattr(step, change_name)
            if change is None:
                continue
            for mid in change.modules:
                if mid not in known:
                    problems.append(f"steps[{i}].{change_name}.modules: unknown module {mid!r}")
            for c in change.connectors:
                if c not in CONNECTORS:
                    problems.append(f"steps[{i}].{change_name}.connectors: {c!r} is not A..D")
    return problems


def load_plan(path: Path | str) -> ExecutablePlan:
    """Read and check a plan file."""
    file = Path(path)
    try:
        text = file.read_text(encoding="utf-8")
    except OSError as exc:
        raise ConfigurationFormatError(f"{file}: cannot read the plan: {exc}") from exc
    try:
        data = json.loads(text)
    except json.JSONDecodeError as exc:
        raise ConfigurationFormatError(
            f"{file}: not valid JSON ({exc.msg} at line {exc.lineno} column {exc.colno})"
        ) from exc
    return parse_plan(data, source=str(file))
