"""``/configurations``: store, fetch and validate configuration documents."""

from __future__ import annotations

import asyncio
from typing import Annotated, Any

from fastapi import APIRouter, Body, Response, status

from api.service.context import ServiceDep
from api.service.problems import ApiProblem, not_found, summary
from api.service.schemas import ConfigurationBody, ConfigurationPublic, ValidationPublic

__all__ = ["router"]

router = APIRouter(tags=["configurations"])
Document = Annotated[
    ConfigurationBody, Body(description="a configuration document (the configuration file's JSON)")
]

# Any object is a candidate: the answer (200) says what is wrong with it and where.
Candidate = Annotated[
    dict[str, Any],
    Body(description="a JSON object to check as a configuration document (ConfigurationDocument)"),
]


@router.post(
    "/configurations",
    status_code=status.HTTP_201_CREATED,
    response_model=ConfigurationPublic,
    responses={422: {"description": "invalid configuration: every problem with its place"}},
)
async def create_configuration(
    service: ServiceDep, response: Response, document: Document
) -> ConfigurationPublic:
    """Store a valid configuration; answers its id (Location) and canonical key."""
    check = await service.check(document)
    if not check.valid or check.configuration is None:
        raise ApiProblem(
            "validation_error", summary(check.errors, "invalid configuration"), errors=check.errors
        )
    public = ConfigurationPublic.model_validate(
        {"id": "cfg_", "key": check.key, "configuration": check.configuration}
    )
    config_id = await asyncio.to_thread(
        service.store.add_configuration, check.configuration, check.key
    )
    response.headers["Location"] = f"/configurations/{config_id}"
    return public.model_copy(update={"id": config_id})


@router.post("/configurations/validate", response_model=ValidationPublic)
async def validate_configuration(service: ServiceDep, document: Candidate) -> ValidationPublic:
    """Check a configuration (structure and geometry) without storing it."""
    check = await service.check(document)
    return ValidationPublic(valid=check.valid, key=check.key, errors=check.errors)


@router.get("/configurations/{config_id}", response_model=ConfigurationPublic)
async def get_configuration(config_id: str, service: ServiceDep) -> Response:
    """A stored configuration."""
    body = service.store.configuration_json(config_id)  # a key lookup: on the loop
    if body is None:
        raise not_found("configuration", config_id)
    return Response(body, media_type="application/json")
