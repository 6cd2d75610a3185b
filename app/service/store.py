"""The service's queries: rows in, the API's pydantic models out.

A row becomes its public model with `model_validate(..., from_attributes=True)` (`_public`):
each field from the row's attribute of that name, but for the few a client sees otherwise than
they are stored (a trial's public state and study name, a study's metadata, counts, best trial
and model), which are given beside the row.
"""

from __future__ import annotations

from collections import Counter
from collections.abc import Sequence
from datetime import UTC, datetime
from types import SimpleNamespace
from typing import Any, TypeVar

from pydantic import BaseModel
from sqlalchemy import delete as sql_delete
from sqlalchemy import func, or_, select
from sqlalchemy.orm import Session, defer

from app.errors import NotFoundError
from app.model_backend import StudyView, Suggested, Told, TrialData
from app.models import COMPLETE, FAILED, PENDING, Study, Trial
from app.schemas import AskAnswer, Counts, Model, Parameter, StudyCreate, StudyPublic, TrialPublic

# Study settings the server itself reads; every other key goes to the optimizer.
LEASE_SETTING = "lease_seconds"
# Trial ids per `IN (...)` when reading the points not yet kept (SQLite allows 32766 variables).
_POINTS_PER_QUERY = 500
# Per study (id and creation time: an id may be reused after a study is deleted), per trial
# id, the trial's point in parameter order (a point never changes).
PointCache = dict[tuple[int, datetime], dict[int, tuple[float, ...]]]


def utc_now() -> datetime:
    """Gives the current time in UTC, naive, as stored in the database."""
    return datetime.now(UTC).replace(tzinfo=None)


def _aware(moment: datetime | None) -> datetime | None:
    """Gives a stored (naive UTC) time marked as UTC, so it is written with a `Z`."""
    return None if moment is None else moment.replace(tzinfo=UTC)


_TIMES = frozenset({"created_at", "asked_at", "told_at", "lease_expires_at"})
Public = TypeVar("Public", bound=BaseModel)


def _public(schema: type[Public], row: Any, /, **given: Any) -> Public:
    """Gives the row as the API's `schema`: each of its fields from the row's attribute of that
    name (a stored time marked as UTC), or from `given` where a client sees it otherwise."""
    seen = SimpleNamespace(**given)
    for name in schema.model_fields:
        if name not in given:
            value = getattr(row, name)
            setattr(seen, name, _aware(value) if name in _TIMES else value)
    return schema.model_validate(seen, from_attributes=True)


def no_study(name: str) -> NotFoundError:
    """Gives the error for a study that does not exist."""
    return NotFoundError(
        f"no study named {name!r}; list the studies with GET /v1/studies or create it with "
        "POST /v1/studies"
    )


def parameters(study: Study) -> list[Parameter]:
    """Gives the study's parameters, in order."""
    return [Parameter.model_validate(p) for p in study.parameters]


def optimizer_settings(settings: dict[str, Any]) -> dict[str, Any]:
    """Gives the settings the optimizer reads: all but the server's own."""
    return {k: v for k, v in settings.items() if k != LEASE_SETTING}


def study_row(body: StudyCreate) -> Study:
    """Gives the (unsaved) Study row that a creation request describes."""
    return Study(
        name=body.name,
        parameters=[p.model_dump() for p in body.parameters],
        settings=body.settings,
        initial_points=body.initial_points,
        meta=body.metadata,
        seed=body.seed,
        direction=body.direction,
        created_at=utc_now(),
    )


def coordinates(params: list[Parameter], point: dict[str, Any]) -> tuple[float, ...]:
    """Gives a stored point (validated when it was stored) as the optimizer's coordinates: each
    value, a choice's index into its choices."""
    return tuple(
        p.coordinate(point[p.name], "the point") if p.type == "choice" else float(point[p.name])
        for p in params
    )


def point_values(params: list[Parameter], x: Sequence[float]) -> dict[str, Any]:
    """Gives the optimizer's coordinates as the point the user sees: {name: value}, integers as
    integers and choices as themselves."""
    return {p.name: p.value(v) for p, v in zip(params, x, strict=True)}


def _bounds(p: Parameter) -> tuple[float, float]:
    """Gives a parameter's range (a choice parameter's: its indices)."""
    if p.low is None or p.high is None:
        return (0.0, float(len(p.choices or []) - 1))
    return (p.low, p.high)


def view(study: Study) -> StudyView:
    """Gives what the study's optimizer is built from."""
    params = parameters(study)
    initial = None
    if study.initial_points is not None:
        initial = tuple(coordinates(params, p) for p in study.initial_points)
    typed = not all(p.plain for p in params)
    return StudyView(
        id=study.id,
        created_at=study.created_at,
        names=tuple(p.name for p in params),
        bounds=tuple(_bounds(p) for p in params),
        settings=optimizer_settings(study.settings),
        initial_points=initial,
        seed=study.seed,
        direction=study.direction,
        parameters=tuple(p.spec() for p in params) if typed else None,
    )


def study_by_name(session: Session, name: str, lock: bool = False) -> Study:
    """Gives the study; NotFoundError when there is none (`lock`: its row, for the write)."""
    query = select(Study).where(Study.name == name)
    if lock:
        # PostgreSQL: serialises the asks of every process on this study's row.
        query = query.with_for_update()
    study = session.scalars(query).one_or_none()
    if study is None:
        raise no_study(name)
    return study


def next_number(session: Session, study_id: int) -> int:
    """Gives the number of the study's next trial (its trials so far; the caller holds the
    study's row lock, or SQLite's write lock, so two writers cannot take the same)."""
    newest = session.scalar(select(func.max(Trial.number)).where(Trial.study_id == study_id))
    return 0 if newest is None else int(newest) + 1


def delete_study(session: Session, study: Study) -> None:
    """Deletes the study and its trials (the trials first: SQLite may not enforce cascades)."""
    session.execute(sql_delete(Trial).where(Trial.study_id == study.id))
    session.execute(sql_delete(Study).where(Study.id == study.id))


def study_id(session: Session, name: str) -> int:
    """Gives the study's id; NotFoundError when there is none."""
    found = session.scalar(select(Study.id).where(Study.name == name))
    if found is None:
        raise no_study(name)
    return int(found)


def name_taken(session: Session, name: str) -> bool:
    """Tells whether a study has this name."""
    return session.scalar(select(Study.id).where(Study.name == name)) is not None


def all_studies(session: Session, with_metadata: bool = True) -> list[Study]:
    """Gives every study, oldest first (without `with_metadata`, its metadata is not read: it
    may be megabytes)."""
    query = select(Study).order_by(Study.id)
    if not with_metadata:
        query = query.options(defer(Study.meta))
    return list(session.scalars(query).all())


def counts(session: Session, study: Study, now: datetime) -> Counts:
    """Gives how many of the study's trials are in each state at `now`."""
    by_state = dict(
        session.execute(
            select(Trial.state, func.count())
            .where(Trial.study_id == study.id)
            .group_by(Trial.state)
        ).all()
    )
    expired = session.scalar(
        select(func.count()).where(
            Trial.study_id == study.id,
            Trial.state == PENDING,
            Trial.lease_expires_at <= now,
        )
    )
    return Counts(
        pending=by_state.get(PENDING, 0) - (expired or 0),
        complete=by_state.get(COMPLETE, 0),
        failed=by_state.get(FAILED, 0),
        expired=expired or 0,
    )


def best_trial(session: Session, study: Study) -> Trial | None:
    """Gives the study's complete trial of the best reward, the highest or (minimising) the
    lowest (the first of equals)."""
    best = Trial.reward.asc() if study.direction == "minimize" else Trial.reward.desc()
    return session.scalars(
        select(Trial)
        .where(Trial.study_id == study.id, Trial.state == COMPLETE)
        .order_by(best, Trial.id)
        .limit(1)
    ).one_or_none()


def study_public(
    study: Study,
    now: datetime,
    counted: Counts,
    best: Trial | None,
    model: Model | None,
    with_metadata: bool = True,
) -> StudyPublic:
    """Gives the study as clients see it, with its counts, best trial, model and (unless told
    otherwise) metadata."""
    return _public(
        StudyPublic,
        study,
        parameters=parameters(study),
        metadata=study.meta if with_metadata else None,
        counts=counted,
        best=None if best is None else trial_public(best, study.name, now),
        model=model,
    )


def trial_public(trial: Trial, study: str, now: datetime) -> TrialPublic:
    """Gives the trial as clients see it at `now` (a pending trial past its lease expired)."""
    return _public(TrialPublic, trial, study=study, state=trial.public_state(now))


def ask_answer(trial: Trial, complete: bool = True) -> AskAnswer:
    """Gives the answer of the ask that stored the (pending) trial (`complete`: whether its mode
    search ran to the end, not to its deadline)."""
    return _public(AskAnswer, trial, trial_id=trial.id, complete=complete)


def trial_data(session: Session, study: Study, points: PointCache, now: datetime) -> TrialData:
    """Gives the study's complete trials in told order and its pending, unexpired points."""
    typed = parameters(study)
    # One statement, so the trials and the newest id come from the same snapshot even under
    # PostgreSQL's READ COMMITTED (two statements could see different commits).
    rows = session.execute(
        select(
            Trial.id,
            Trial.state,
            Trial.reward,
            Trial.told_at,
            Trial.lease_expires_at,
            Trial.released,
        )
        .where(Trial.study_id == study.id)
        .order_by(Trial.id)
    ).all()
    # A trial's point never changes: each is read (and its JSON parsed) once, then kept.
    known = points.setdefault((study.id, study.created_at), {})
    missing = [row[0] for row in rows if row[0] not in known]
    for start in range(0, len(missing), _POINTS_PER_QUERY):
        chunk = missing[start : start + _POINTS_PER_QUERY]
        for trial_id, params in session.execute(
            select(Trial.id, Trial.params).where(Trial.id.in_(chunk))
        ):
            known[trial_id] = coordinates(typed, params)
    told: list[Told] = []
    pending = []
    failures = Counter(known[row[0]] for row in rows if row[1] == FAILED)  # per point
    for trial_id, state, reward, told_at, lease, released in rows:
        x = known[trial_id]
        if state == COMPLETE and reward is not None:
            told.append(((told_at or datetime.min, trial_id), x, float(reward)))
        elif state == FAILED and (not released or failures[x] > 1):
            # The model knows a failure (reward None) unless it released its point, and a
            # point that failed twice is known whatever the failures said.
            told.append(((told_at or datetime.min, trial_id), x, None))
        elif state == PENDING and (lease is None or lease > now):
            pending.append(x)
    told.sort(key=lambda item: item[0])
    max_id = rows[-1][0] if rows else 0
    return TrialData(told=tuple(told), pending=tuple(pending), max_trial_id=max_id)


def newest_trial_id(session: Session, study_id: int) -> int:
    """Gives the id of the study's newest trial (0: none), locking the study's row first
    (PostgreSQL: this serialises the asks of every process on the study)."""
    session.execute(select(Study.id).where(Study.id == study_id).with_for_update())
    latest = session.scalar(select(func.max(Trial.id)).where(Trial.study_id == study_id))
    return latest or 0


def add_asked(
    session: Session,
    study: Study,
    suggestions: list[Suggested],
    workers: list[str | None],
    now: datetime,
    lease_expires_at: datetime,
) -> list[Trial]:
    """Stores a pending trial per suggestion, ids and numbers in the suggestions' order."""
    params = parameters(study)
    first = next_number(session, study.id)
    trials = [
        Trial(
            study_id=study.id,
            number=first + k,
            state=PENDING,
            params=point_values(params, suggestion.x),
            **suggestion.expectation(),
            worker=worker,
            asked_at=now,
            lease_expires_at=lease_expires_at,
        )
        for k, (suggestion, worker) in enumerate(zip(suggestions, workers, strict=True))
    ]
    session.add_all(trials)
    session.flush()  # in order, so the ids follow the batch's order of choice
    return trials


def trial_for_write(session: Session, name: str, trial_id: int) -> Trial:
    """Gives the study's trial, locked for the write (one statement, the study by name)."""
    trial = session.scalars(
        select(Trial)
        .join(Study, Study.id == Trial.study_id)
        .where(Study.name == name, Trial.id == trial_id)
        .with_for_update(of=Trial)
    ).one_or_none()
    if trial is None:
        study_by_name(session, name)  # NotFoundError when the study is missing
        raise NotFoundError(
            f"study {name!r} has no trial {trial_id}; list its trials with "
            f"GET /v1/studies/{name}/trials"
        )
    return trial


def trials_for_write(session: Session, ids: set[int]) -> dict[tuple[str, int], Trial]:
    """Gives the trials of these ids by (study name, id), locked for the write, in one
    statement."""
    return {
        (name, trial.id): trial
        for trial, name in session.execute(
            select(Trial, Study.name)
            .join(Study, Study.id == Trial.study_id)
            .where(Trial.id.in_(ids))
            .with_for_update(of=Trial)
        ).all()
    }


def study_settings(session: Session, study_id: int) -> dict[str, Any]:
    """Gives the study's stored settings."""
    return session.scalar(select(Study.settings).where(Study.id == study_id)) or {}


def trials_of(session: Session, study: Study, after: int | None = None) -> list[Trial]:
    """Gives the study's trials in id order (`after`: those numbered above it, and the ones
    numbered at or below it whose state may still change, stored as pending)."""
    query = select(Trial).where(Trial.study_id == study.id)
    if after is not None:
        query = query.where(or_(Trial.number > after, Trial.state == PENDING))
    return list(session.scalars(query.order_by(Trial.id)).all())
