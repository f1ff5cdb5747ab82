"""``/configurations``: store, fetch and validate configuration documents."""

from __future__ import annotations

from typing import Any

from fastapi import APIRouter, Body, Response, status

from api.service.context import ServiceDep
from api.service.problems import ApiProblem, not_found, summary
from api.service.schemas import ConfigurationPublic, ValidationPublic

__all__ = ["router"]

router = APIRouter(tags=["configurations"])
ConfigurationBody = Body(description="a configuration document (the configuration file's JSON)")


@router.post(
    "/configurations",
    status_code=status.HTTP_201_CREATED,
    response_model=ConfigurationPublic,
    responses={422: {"description": "invalid configuration: every problem with its place"}},
)
def create_configuration(
    service: ServiceDep, response: Response, document: dict[str, Any] = ConfigurationBody
) -> ConfigurationPublic:
    """Store a valid configuration; answers its id (Location) and canonical key."""
    check = service.domain.check_configuration(document)
    if not check.valid or check.configuration is None:
        raise ApiProblem(
            "validation_error",
            summary(check.errors, "invalid configuration"),
            errors=check.errors,
        )
    config_id = service.store.add_configuration(check.configuration, check.key)
    response.headers["Location"] = f"/configurations/{config_id}"
    return ConfigurationPublic(id=config_id, key=check.key, configuration=check.configuration)


@router.post("/configurations/validate", response_model=ValidationPublic)
def validate_configuration(
    service: ServiceDep, document: dict[str, Any] = ConfigurationBody
) -> ValidationPublic:
    """Check a configuration (structure and geometry) without storing it."""
    check = service.domain.check_configuration(document)
    return ValidationPublic(valid=check.valid, key=check.key, errors=check.errors)


@router.get("/configurations/{config_id}", response_model=ConfigurationPublic)
def get_configuration(config_id: str, service: ServiceDep) -> ConfigurationPublic:
    """A stored configuration."""
    row = service.store.get_configuration(config_id)
    if row is None:
        raise not_found("configuration", config_id)
    return ConfigurationPublic(**row)
