"""`/v1/studies/{name}/trials`: tell, fail, heartbeat, add and list trials."""

from __future__ import annotations

from typing import Annotated, Any, Literal

from fastapi import APIRouter, Body, Path, Query, Request, status
from fastapi.responses import Response

from app.deps import ServiceDep, refuse_unknown_query
from app.schemas import (
    MAX_INT,
    ErrorAnswer,
    FailRequest,
    State,
    TellRequest,
    TrialCreate,
    TrialPublic,
)

Responses = dict[int | str, dict[str, Any]]
router = APIRouter(prefix="/v1/studies/{name}/trials", tags=["trials"])
StudyName = Annotated[str, Path(description="the study's unique name")]
TrialId = Annotated[int, Path(ge=1, le=MAX_INT, description="the trial's id, from the ask")]
_404: Responses = {404: {"model": ErrorAnswer, "description": "no such study or trial"}}
_409: Responses = {409: {"model": ErrorAnswer, "description": "the trial's state forbids it"}}


@router.post("/{trial_id}/tell", response_model=TrialPublic, responses={**_404, **_409})
def tell(name: StudyName, trial_id: TrialId, body: TellRequest, service: ServiceDep) -> TrialPublic:
    """Stores the trial's reward; answers only once it is committed.

    Repeating the same tell is safe (200, the stored trial); another reward is a 409. A tell
    after the lease ran out is still stored; a tell on a failed trial is a 409.
    """
    return service.tell(name, trial_id, body.reward, body.info)


@router.post("/{trial_id}/fail", response_model=TrialPublic, responses={**_404, **_409})
def fail(
    name: StudyName,
    trial_id: TrialId,
    service: ServiceDep,
    body: Annotated[FailRequest | None, Body()] = None,
) -> TrialPublic:
    """Marks the trial failed. By default the model counts it as the worst reward told so far
    at its point, which is never handed out again; with `retry: true` the point is released to
    be tried again, until it has failed twice."""
    if body is None:
        return service.fail(name, trial_id, None)
    return service.fail(name, trial_id, body.reason, body.retry)


@router.post("/{trial_id}/heartbeat", response_model=TrialPublic, responses={**_404, **_409})
def heartbeat(name: StudyName, trial_id: TrialId, service: ServiceDep) -> TrialPublic:
    """Extends the pending trial's lease by the study's lease length."""
    return service.heartbeat(name, trial_id)


@router.post("", status_code=status.HTTP_201_CREATED, response_model=TrialPublic, responses=_404)
def add_trial(name: StudyName, body: TrialCreate, service: ServiceDep) -> TrialPublic:
    """Stores a completed trial run elsewhere: a demonstration or imported history."""
    return service.add_trial(name, body.params, body.reward, body.info, body.worker)


@router.get(
    "",
    response_model=list[TrialPublic],
    responses={**_404, 200: {"content": {"text/csv": {}}, "description": "JSON, or CSV"}},
)
def list_trials(
    name: StudyName,
    service: ServiceDep,
    request: Request,
    format: Annotated[Literal["json", "csv"], Query(description="answer format")] = "json",
    state: Annotated[State | None, Query(description="only trials in this state")] = None,
    after: Annotated[
        int | None,
        Query(
            ge=-1,
            le=MAX_INT,
            description="only the trials numbered above it, and those at or below it that are "
            "pending or expired (the ones whose state may still change): what a copy read up "
            "to trial `after` may lack",
        ),
    ] = None,
) -> list[TrialPublic] | Response:
    """Lists the study's trials in id order, as JSON or (`?format=csv`) as CSV.

    To follow a study, keep its trials and ask `after` = the lowest number you hold pending, less
    one (else the highest you hold): a complete or failed trial never changes again, and one you
    hold as expired that the answer lacks was told or failed since (ask again below it).
    """
    refuse_unknown_query(
        request,
        {"format": "json or csv", "state": "a trial state", "after": "a trial number"},
    )
    if format == "csv":
        return Response(
            service.trials_csv(name, state, after),
            media_type="text/csv",
            headers={"Content-Disposition": f'attachment; filename="{name}-trials.csv"'},
        )
    return service.trials(name, state, after)
