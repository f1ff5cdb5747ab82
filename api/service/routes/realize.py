"""``POST /configurations/realize``: joint states for a topology (``modur config realize``)."""

from __future__ import annotations

from typing import Annotated, Any

from fastapi import APIRouter, Body, Query
from pydantic import BaseModel

from topology.canonical import canonical_key
from topology.convert import configuration_to_document
from topology.document import document_from_data

__all__ = ["RealizationPublic", "router"]

router = APIRouter(tags=["configurations"])


class RealizationPublic(BaseModel):
    """A realised configuration: the document with every joint state, its key, the seed."""

    configuration: dict[str, Any]
    key: str
    seed: int


@router.post(
    "/configurations/realize",
    response_model=RealizationPublic,
    responses={422: {"description": "a structural problem, or no realisation (the reason)"}},
)
def realize_configuration(
    document: Annotated[
        dict[str, Any], Body(description="a configuration document; slg_deg may be left out")
    ],
    seed: Annotated[int, Query(ge=0, description="random seed")] = 0,
    time_limit_s: Annotated[float, Query(gt=0, le=30, description="seconds")] = 10.0,
) -> RealizationPublic:
    """Joint states that make the document's topology a valid configuration (joint
    states it gives are kept); 422 naming the loop or constraint when none is found."""
    from planner.realize import RealizeOptions, realize_document  # kinematics load here

    options = RealizeOptions(seed=seed, time_limit_s=time_limit_s)
    configuration = realize_document(document_from_data(document), options=options)
    data = configuration_to_document(configuration).model_dump(mode="json", exclude_none=True)
    return RealizationPublic(configuration=data, key=canonical_key(configuration), seed=seed)
