"""Request and response bodies of the HTTP API (one model per direction).

Configurations travel as the configuration file's JSON (the topology schema);
plans as the plan document (``topology.plan``). Angles are degrees, times seconds.
A plan request's options are the library's :class:`planner.PlanOptions` with the same
defaults (the time limit's is the service's ``--time-limit``, itself the library's
unless set); :func:`plan_options` turns them into one.
"""

from __future__ import annotations

from typing import Annotated, Any, Literal

from pydantic import (
    BaseModel,
    BeforeValidator,
    ConfigDict,
    Field,
    Strict,
    WithJsonSchema,
    field_validator,
    model_validator,
)

from api.service.problems import Problem, ProblemItem
from planner import ALL_MODULES, PLANNERS, PlanOptions
from topology.document import ConfigurationDocument
from topology.plan import PlanDocument

__all__ = [
    "CONFIGURATION_REF",
    "CancelPublic",
    "ConfigurationBody",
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
    "joint_states",
    "known_ompl_planner",
    "plan_options",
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


#: Where a request carries a configuration, its schema is the file format's
#: (:class:`topology.document.ConfigurationDocument`); the document itself is checked
#: by :func:`api.service.core.check_configuration`, which finds every problem at once
#: (structure and geometry) rather than the first of its shape.
CONFIGURATION_REF = {"$ref": "#/components/schemas/ConfigurationDocument"}
ConfigurationBody = Annotated[dict[str, Any], WithJsonSchema(CONFIGURATION_REF)]
ConfigurationRef = Annotated[
    dict[str, Any] | str,
    BeforeValidator(_configuration_or_id),
    WithJsonSchema(
        {
            "anyOf": [CONFIGURATION_REF, {"type": "string", "minLength": 1, "maxLength": 64}],
            "description": "a configuration document, or the id of a stored one",
        }
    ),
]


class _Request(BaseModel):
    model_config = ConfigDict(extra="forbid")


_LIBRARY = PlanOptions()  # the library's defaults are the service's
GoalJointStates = (
    list[Annotated[str, Field(min_length=1, max_length=64)]] | Literal["all", "none"] | None
)


def joint_states(value: GoalJointStates) -> tuple[str, ...]:
    """Every spelling of ``goal_joint_states`` in the library's: ``("*",)`` for every
    goal module (``null``, ``"all"``, ``["*"]``), ``()`` for none (``[]``, ``"none"``)."""
    if value is None or value == "all":
        return ALL_MODULES
    if value == "none":
        return ()
    return ALL_MODULES if "*" in value else tuple(value)


def plan_options(options: dict[str, Any]) -> PlanOptions:
    """A stored plan request's options (``PlanRequest``'s, time limit filled in) as the
    library's :class:`planner.PlanOptions`.

    Raises:
        InputError: an option the planner refuses.
    """
    return PlanOptions(
        planner=options.get("planner", _LIBRARY.planner),
        ompl_planner=options.get("ompl_planner", _LIBRARY.ompl_planner),
        time_limit_s=float(options.get("time_limit_s") or _LIBRARY.time_limit_s),
        max_expansions=options.get("max_expansions") or _LIBRARY.max_expansions,
        seed=int(options.get("seed", _LIBRARY.seed)),
        shorten=bool(options.get("shorten", _LIBRARY.shorten)),
        reverse=bool(options.get("reverse", _LIBRARY.reverse)),
        match=options.get("match", _LIBRARY.match),
        goal_joint_states=joint_states(options.get("goal_joint_states")),
    )


def known_ompl_planner(value: str) -> str:
    """``value`` when it names one of the OMPL planners (a field validator)."""
    if value not in PLANNERS:
        raise ValueError(f"not one of {', '.join(PLANNERS)}")
    return value


class PlanRequest(_Request):
    """``POST /plans``: start and goal (a configuration, or the id of a stored one)."""

    start: ConfigurationRef = Field(description="a configuration document or its id")
    goal: ConfigurationRef = Field(description="a configuration document or its id")
    planner: Literal["astar", "bfs"] = Field(_LIBRARY.planner, description="the search")
    ompl_planner: str = Field(
        _LIBRARY.ompl_planner, min_length=1, max_length=64, pattern=r"^[A-Za-z0-9_]+$"
    )
    time_limit_s: Annotated[float, Strict()] | None = Field(
        None, gt=0, description="planning time limit (null: the service's --time-limit)"
    )
    max_expansions: Annotated[int, Strict()] | None = Field(
        _LIBRARY.max_expansions, ge=1, le=10_000_000, description="null: the default"
    )
    seed: Annotated[int, Strict()] = Field(_LIBRARY.seed, ge=0, le=2**32 - 1)
    shorten: Annotated[bool, Strict()] = Field(
        _LIBRARY.shorten,
        description="once a plan is found, look for a shorter one in which a module moved "
        "more than once moves fewer times (for as long as the search took, within the time limit)",
    )
    reverse: Annotated[bool, Strict()] = Field(
        _LIBRARY.reverse,
        description="when the plan found may not be the shortest, also plan from the goal back "
        "to the start and keep that plan turned round if it is shorter and replays",
    )
    match: Literal["renaming", "exact"] = Field(
        _LIBRARY.match, description="goal matched up to renaming modules, or by exact ids"
    )
    goal_joint_states: GoalJointStates = Field(
        "all" if _LIBRARY.goal_joint_states == ALL_MODULES else "none",
        description="goal modules whose joint states the plan must reach: 'all' "
        "(default; also null or ['*']), 'none' (also []: the topology alone) or their ids",
    )

    @field_validator("goal_joint_states")
    @classmethod
    def _at_most(cls, value: GoalJointStates) -> GoalJointStates:
        if isinstance(value, list) and len(value) > 1000:
            raise ValueError("at most 1000 module ids")
        return value

    @field_validator("ompl_planner")
    @classmethod
    def _known_planner(cls, value: str) -> str:
        return known_ompl_planner(value)


class PlanPublic(BaseModel):
    """``GET /plans/{id}``."""

    id: str
    status: PlanStatus
    plan: PlanDocument | None = Field(description="the plan document once succeeded")
    error: Problem | None = Field(description="a problem object once failed or cancelled")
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
    configuration: ConfigurationDocument


class ValidationPublic(BaseModel):
    """``POST /configurations/validate``: every problem, each with its place."""

    valid: bool
    key: str | None
    errors: list[ProblemItem]


class ExecutionRequest(_Request):
    """``POST /executions``: a plan to execute, or an execution to resume (its plan
    from the last state its journal confirmed), or both when they agree."""

    plan_id: str | None = Field(default=None, min_length=1, max_length=64)
    resume: str | None = Field(
        default=None,
        min_length=1,
        max_length=64,
        description="id of a failed, aborted or interrupted execution to go on with",
    )

    @model_validator(mode="after")
    def _something(self) -> ExecutionRequest:
        if self.plan_id is None and self.resume is None:
            raise ValueError("give plan_id, resume, or both")
        return self


class ClearFaultsRequest(_Request):
    """``POST /robot/clear-faults``: the modules to clear (all when omitted)."""

    modules: list[str] | None = Field(default=None, min_length=1, max_length=64)


class FaultsClearedPublic(BaseModel):
    """What ``POST /robot/clear-faults`` did, per module (also kept in ``GET /robot``'s
    ``fault_clearings``)."""

    t: float = Field(description="when (seconds since the epoch)")
    modules: dict[str, dict[str, Any]] = Field(
        description='module id -> {"cleared": [...], "remaining": [...], "error": null | why}'
    )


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
    error: Problem | None
    abort_requested: bool
    created_at: float
    updated_at: float
    links: dict[str, str] = Field(
        default_factory=dict,
        description="the execution's recording (MCAP) and report, once it has ended",
    )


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
    faults: list[str] = Field(default_factory=list, description="latched faults")


class RobotPublic(BaseModel):
    """``GET /robot``."""

    modules: dict[str, ModuleReadingPublic]
    configuration: ConfigurationDocument | None = Field(
        description="topology from the execution journal, joint states as measured "
        "(snapped to the plan's state they are within the start tolerance of)"
    )
    topology_source: str
    last_execution: str | None
    busy_modules: list[str]
    fault_clearings: list[FaultsClearedPublic] = Field(
        default_factory=list, description="the last explicit fault clearings, oldest first"
    )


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
