"""Request and response bodies of the HTTP API (one model per direction).

Configurations travel as the configuration file's JSON (the topology schema);
plans as the plan document (``topology.plan``). Angles are degrees, times seconds.
"""

from __future__ import annotations

from typing import Annotated, Any, Literal

from pydantic import BaseModel, BeforeValidator, ConfigDict, Field, Strict, field_validator

from api.service.problems import Problem, ProblemItem
from planner.paths import PLANNERS

__all__ = [
    "CancelPublic",
    "ConfigurationPublic",
    "ExecutionPublic",
    "ExecutionRequest",
    "HealthPublic",
    "ModuleReadingPublic",
    "PlanPublic",
    "PlanRequest",
    "PlanStatus",
    "RobotPublic",
    "StopPublic",
    "ValidationPublic",
]

PlanStatus = Literal["queued", "running", "succeeded", "failed", "cancelled"]
ExecutionStatus = Literal["queued", "running", "succeeded", "failed", "aborted", "interrupted"]


def _configuration_or_id(value: Any) -> Any:
    # One clear error instead of one per member of the union.
    if not isinstance(value, dict | str):
        raise ValueError("must be a configuration document (an object) or a configuration id")
    if isinstance(value, str) and not 1 <= len(value) <= 64:
        raise ValueError("a configuration id has 1 to 64 characters")
    return value


ConfigurationRef = Annotated[dict[str, Any] | str, BeforeValidator(_configuration_or_id)]


class _Request(BaseModel):
    model_config = ConfigDict(extra="forbid")


class PlanRequest(_Request):
    """``POST /plans``: start and goal (a configuration, or the id of a stored one)."""

    start: ConfigurationRef = Field(description="a configuration document or its id")
    goal: ConfigurationRef = Field(description="a configuration document or its id")
    planner: Literal["astar", "bfs"] = Field("astar", description="the search")
    ompl_planner: str = Field("RRTConnect", min_length=1, max_length=64, pattern=r"^[A-Za-z0-9_]+$")
    time_limit_s: Annotated[float, Strict()] | None = Field(
        None, gt=0, description="planning time limit (default: the service's)"
    )
    max_expansions: Annotated[int, Strict()] | None = Field(None, ge=1, le=10_000_000)
    seed: Annotated[int, Strict()] = Field(0, ge=0, le=2**32 - 1)
    match: Literal["renaming", "exact"] = Field(
        "renaming", description="goal matched up to renaming modules, or by exact ids"
    )
    goal_joint_states: list[Annotated[str, Field(min_length=1, max_length=64)]] | None = Field(
        None,
        max_length=1000,
        description="goal module ids whose joint states the plan must reach; "
        "null (default): every module's; []: the topology only",
    )

    @field_validator("ompl_planner")
    @classmethod
    def _known_planner(cls, value: str) -> str:
        if value not in PLANNERS:
            raise ValueError(f"not one of {', '.join(PLANNERS)}")
        return value


class PlanPublic(BaseModel):
    """``GET /plans/{id}``."""

    id: str
    status: PlanStatus
    plan: dict[str, Any] | None = Field(description="the plan document once succeeded")
    error: dict[str, Any] | None = Field(description="a problem object once failed")
    stats: dict[str, Any] = Field(description="planner statistics (running: latest progress)")
    attempts: int
    cancel_requested: bool
    created_at: float
    updated_at: float


class CancelPublic(BaseModel):
    """``POST /plans/{id}/cancel``: the status after the request."""

    id: str
    status: PlanStatus
    cancel_requested: bool


class ConfigurationPublic(BaseModel):
    """A stored configuration."""

    id: str
    key: str | None = Field(description="canonical key: equal up to renaming modules")
    configuration: dict[str, Any]


class ValidationPublic(BaseModel):
    """``POST /configurations/validate``: every problem, each with its place."""

    valid: bool
    key: str | None
    errors: list[ProblemItem]


class ExecutionRequest(_Request):
    """``POST /executions``."""

    plan_id: str = Field(min_length=1, max_length=64)


class ExecutionPublic(BaseModel):
    """``GET /executions/{id}``."""

    id: str
    plan_id: str
    status: ExecutionStatus
    modules: list[str]
    steps_total: int
    steps_done: int
    last_confirmed_step: int | None
    journal: list[dict[str, Any]]
    error: dict[str, Any] | None
    abort_requested: bool
    created_at: float
    updated_at: float


class StopPublic(BaseModel):
    """``POST /estop``: what was stopped."""

    stopped: list[str] = Field(description="modules whose relays were switched off")
    failed: dict[str, str] = Field(description="modules that could not be reached, and why")
    aborted_executions: list[str]


class ModuleReadingPublic(BaseModel):
    """One module's measured SLG angles (degrees, AB AC AD BC BD CD)."""

    slg_deg: list[float | None] | None
    ok: bool
    detail: str | None = None


class RobotPublic(BaseModel):
    """``GET /robot``."""

    modules: dict[str, ModuleReadingPublic]
    configuration: dict[str, Any] | None = Field(
        description="topology from the execution journal, joint states as measured"
    )
    topology_source: str
    last_execution: str | None
    busy_modules: list[str]


class HealthPublic(BaseModel):
    """``GET /health``."""

    status: Literal["ok", "degraded"]
    version: str
    schema_version: int
    modules: list[str]
    robot: Literal["simulated", "hardware", "mixed", "none"]
    planning: dict[str, int]
    problems: list[str]


PROBLEM_RESPONSES: dict[int | str, dict[str, Any]] = {
    code: {"model": Problem, "content": {"application/problem+json": {}}}
    for code in (400, 404, 409, 422)
}
