"""`/v1/studies`: create, list and read studies; ask and predict on one."""

from __future__ import annotations

from typing import Annotated, Any

from fastapi import APIRouter, Body, Path, Query, Request, status

from app.deps import ServiceDep, refuse_unknown_query
from app.schemas import (
    AskAnswer,
    AskRequest,
    ErrorAnswer,
    Predictions,
    PredictRequest,
    Recommendation,
    StudyCreate,
    StudyPublic,
)

Responses = dict[int | str, dict[str, Any]]
router = APIRouter(prefix="/v1/studies", tags=["studies"])
StudyName = Annotated[str, Path(description="the study's unique name")]
_404: Responses = {404: {"model": ErrorAnswer, "description": "no study of that name"}}


@router.post(
    "",
    status_code=status.HTTP_201_CREATED,
    response_model=StudyPublic,
    responses={409: {"model": ErrorAnswer, "description": "the name is taken"}},
)
def create_study(body: StudyCreate, service: ServiceDep) -> StudyPublic:
    """Creates a study: its parameters with bounds, optimizer settings and initial points."""
    return service.create_study(body)


@router.get("", response_model=list[StudyPublic])
def list_studies(
    service: ServiceDep,
    request: Request,
    full: Annotated[
        bool,
        Query(
            description="also each study's metadata and model, as GET /v1/studies/{name} "
            "gives them (off: `metadata` and `model` are null, so the list stays fast)"
        ),
    ] = False,
) -> list[StudyPublic]:
    """Lists every study, oldest first, with its counts and best trial."""
    refuse_unknown_query(request, {"full": "true to add metadata and model"})
    return service.list_studies(full)


@router.get("/{name}", response_model=StudyPublic, responses=_404)
def get_study(name: StudyName, service: ServiceDep) -> StudyPublic:
    """Gives one study with its trial counts, best trial and current model."""
    return service.get_study(name)


@router.post("/{name}/ask", response_model=AskAnswer, responses=_404)
def ask(
    name: StudyName, service: ServiceDep, body: Annotated[AskRequest | None, Body()] = None
) -> AskAnswer:
    """Gives the next trial to run (an initial point first, then the best merit mode).

    The trial stays pending for the study's lease (`settings.lease_seconds`, else the server's)
    unless a heartbeat extends it; tell its reward, or fail it, when done.
    """
    return service.ask(name, None if body is None else body.worker)


@router.post("/{name}/predict", response_model=Predictions, responses=_404)
def predict(name: StudyName, body: PredictRequest, service: ServiceDep) -> Predictions:
    """Gives the model's mean, standard deviation and merit at each point."""
    return service.predict(name, body.points)


@router.get(
    "/{name}/recommendation",
    response_model=Recommendation,
    responses={
        **_404,
        409: {"model": ErrorAnswer, "description": "no trial with a reward yet"},
    },
)
def recommendation(name: StudyName, service: ServiceDep) -> Recommendation:
    """Gives the point to deploy: the told trial of the best posterior mean, with its μ ± σ.
    With noisy returns the best told reward is often a lucky draw; μ averages the trials
    around it."""
    return service.recommend(name)


@router.delete("/{name}", status_code=status.HTTP_204_NO_CONTENT, responses=_404)
def delete_study(name: StudyName, service: ServiceDep) -> None:
    """Deletes the study and every trial of it, for good (a misspelt study, a finished
    campaign). Export its trials first (`GET …/trials?format=csv`) to keep them."""
    service.delete_study(name)
