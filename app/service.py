"""What the endpoints do: studies, the ask with its leases, tells, fails and predictions.

Routes stay thin; every rule of the HTTP contract lives here, with errors that say what to do.

Asks on one study are serialised. Within a process a per-study lock does it. Across processes
(several `uvicorn` workers, several servers on one PostgreSQL) each ask computes its suggestion
from a snapshot, then commits it in a write transaction (SQLite `BEGIN IMMEDIATE`, PostgreSQL
`SELECT … FOR UPDATE` on the study row) only if no trial was added since the snapshot; otherwise
it computes again, and after a few conflicts computes while holding the lock. So every trial
handed out was chosen knowing every trial handed out before it, and no two are the same, while
the write lock is held for milliseconds only and tells never wait for a Gaussian-process fit.
"""

from __future__ import annotations

import csv
import io
import logging
import math
import threading
import time
from collections.abc import Sequence
from concurrent.futures import Future
from dataclasses import dataclass, field
from datetime import UTC, datetime, timedelta
from typing import Any

import numpy as np
from sqlalchemy import func, select
from sqlalchemy.exc import IntegrityError
from sqlalchemy.orm import Session

from app.db import Database
from app.errors import ConflictError, InvalidError, MeritError, NotFoundError
from app.model_backend import StudyView, Suggested, TrialData
from app.model_cache import build_optimizer
from app.model_runner import ModelRunner
from app.models import COMPLETE, EXPIRED, FAILED, PENDING, Study, Trial
from app.schemas import (
    AskAnswer,
    Counts,
    Model,
    Parameter,
    Predictions,
    StudyCreate,
    StudyPublic,
    TrialPublic,
)

# Study settings the server itself reads; every other key goes to the optimizer.
LEASE_SETTING = "lease_seconds"
# Asks that find another process's trial added meanwhile compute again this often, then
# compute under the write lock, so an ask always finishes.
OPTIMISTIC_ATTEMPTS = 3
log = logging.getLogger("merit.server")
# The most asks of one study answered by one batch (one mode search and this many believers).
MAX_ASK_BATCH = 32
# Trial ids per `IN (...)` when reading the points not yet kept (SQLite allows 32766 variables).
_POINTS_PER_QUERY = 500
CSV_FIELDS = (
    "id",
    "state",
    "reward",
    "mean",
    "std",
    "merit",
    "confidence_share",
    "shift",
    "initial",
    "worker",
    "reason",
    "asked_at",
    "told_at",
    "lease_expires_at",
)


def utc_now() -> datetime:
    """Gives the current time in UTC, naive, as stored in the database."""
    return datetime.now(UTC).replace(tzinfo=None)


def _aware(moment: datetime | None) -> datetime | None:
    """Gives a stored (naive UTC) time marked as UTC, so it is written with a `Z`."""
    return None if moment is None else moment.replace(tzinfo=UTC)


def _study_parameters(study: Study) -> list[Parameter]:
    return [Parameter.model_validate(p) for p in study.parameters]


def point_vector(study: Study, point: dict[str, float], what: str = "the point") -> list[float]:
    """Gives the point as a vector in parameter order; InvalidError says what is wrong."""
    parameters = _study_parameters(study)
    names = [p.name for p in parameters]
    unknown = sorted(set(point) - set(names))
    if unknown:
        raise InvalidError(
            f"{what} names unknown parameters {', '.join(unknown)}; study {study.name!r} has "
            f"{', '.join(names)}"
        )
    missing = [n for n in names if n not in point]
    if missing:
        raise InvalidError(f"{what} lacks parameters {', '.join(missing)}; give a value for each")
    vector = []
    for p in parameters:
        value = float(point[p.name])
        if not p.low <= value <= p.high:
            raise InvalidError(
                f"{what} has {p.name}={value}, outside its bounds [{p.low}, {p.high}]; "
                "give a value inside them"
            )
        vector.append(value)
    return vector


def _lease_seconds(settings: dict[str, Any], default: float) -> float:
    value = settings.get(LEASE_SETTING, default)
    return float(value)


def _optimizer_settings(settings: dict[str, Any]) -> dict[str, Any]:
    return {k: v for k, v in settings.items() if k != LEASE_SETTING}


def _view(study: Study) -> StudyView:
    parameters = _study_parameters(study)
    initial = None
    if study.initial_points is not None:
        initial = tuple(tuple(p[q.name] for q in parameters) for p in study.initial_points)
    return StudyView(
        id=study.id,
        created_at=study.created_at,
        names=tuple(p.name for p in parameters),
        bounds=tuple((p.low, p.high) for p in parameters),
        settings=_optimizer_settings(study.settings),
        initial_points=initial,
        seed=study.seed,
    )


_TellArgs = tuple[str, int, float, dict[str, Any] | None]  # study, trial id, reward, info


@dataclass
class _TellQueue:
    """The tells waiting to be committed, and the lock the committing one holds."""

    guard: threading.Lock = field(default_factory=threading.Lock)
    committer: threading.Lock = field(default_factory=threading.Lock)
    waiting: list[tuple[_TellArgs, Future[TrialPublic]]] = field(default_factory=list)


@dataclass
class _AskQueue:
    """The asks of one study waiting for its lock: (worker, where its answer goes)."""

    guard: threading.Lock = field(default_factory=threading.Lock)
    waiting: list[tuple[str | None, Future[AskAnswer]]] = field(default_factory=list)


class Service:
    """Gives the answers of the HTTP API, on one database."""

    def __init__(self, db: Database, lease_seconds: float, model_process: bool = True) -> None:
        self.db = db
        self.lease_seconds = lease_seconds
        self.models = ModelRunner.make(in_child_process=model_process)
        self._queues: dict[int, _AskQueue] = {}
        self._ids: dict[str, int] = {}
        self._tells = _TellQueue()
        self._model_seconds = 0.0  # of the last batch, for the debug log
        self._points: dict[int, dict[int, tuple[float, ...]]] = {}  # study id: trial id: x
        self._queues_guard = threading.Lock()

    # ---- studies -------------------------------------------------------------------------

    def create_study(self, body: StudyCreate) -> StudyPublic:
        """Stores a new study and gives it; ConflictError if the name is taken."""
        self._check_settings(body)
        with self.db.session(write=True) as session:
            if session.scalar(select(Study.id).where(Study.name == body.name)) is not None:
                raise ConflictError(
                    f"a study named {body.name!r} exists already; pick another name or use it "
                    f"with GET /v1/studies/{body.name}"
                )
            study = _study_row(body)
            study.settings, study.settings_version = _resolved(body.settings)
            session.add(study)
            try:
                session.flush()
            except IntegrityError as error:
                # Another request created the same name between the check and the insert.
                raise ConflictError(f"a study named {body.name!r} exists already") from error
            return self._study_public(session, study)

    def _check_settings(self, body: StudyCreate) -> None:
        """Raises InvalidError unless the optimizer accepts the settings and initial points."""
        lease = body.settings.get(LEASE_SETTING)
        if lease is not None and (
            isinstance(lease, bool)
            or not isinstance(lease, int | float)
            or not math.isfinite(lease)
            or lease <= 0
        ):
            raise InvalidError(f"settings.{LEASE_SETTING} must be a positive number of seconds")
        probe = _study_row(body)
        probe.id = 0
        for index, point in enumerate(body.initial_points or []):
            point_vector(probe, point, f"initial_points[{index}]")
        try:
            build_optimizer(_view(probe))
        except ValueError as error:
            raise InvalidError(f"the optimizer rejects these settings: {error}") from error

    def list_studies(self) -> list[StudyPublic]:
        """Gives every study, oldest first."""
        with self.db.session() as session:
            studies = session.scalars(select(Study).order_by(Study.id)).all()
            return [self._study_public(session, s) for s in studies]

    def get_study(self, name: str) -> StudyPublic:
        """Gives one study with its counts, best trial and current model."""
        with self.db.session() as session:
            return self._study_public(session, self._study(session, name))

    def _study(self, session: Session, name: str, lock: bool = False) -> Study:
        query = select(Study).where(Study.name == name)
        if lock:
            # PostgreSQL: serialises the asks of every process on this study's row.
            query = query.with_for_update()
        study = session.scalars(query).one_or_none()
        if study is None:
            raise _no_study(name)
        return study

    def _study_public(self, session: Session, study: Study) -> StudyPublic:
        now = utc_now()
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
        counts = Counts(
            pending=by_state.get(PENDING, 0) - (expired or 0),
            complete=by_state.get(COMPLETE, 0),
            failed=by_state.get(FAILED, 0),
            expired=expired or 0,
        )
        best = session.scalars(
            select(Trial)
            .where(Trial.study_id == study.id, Trial.state == COMPLETE)
            .order_by(Trial.reward.desc(), Trial.id)
            .limit(1)
        ).one_or_none()
        return StudyPublic(
            name=study.name,
            parameters=_study_parameters(study),
            settings=study.settings,
            settings_version=study.settings_version,
            initial_points=study.initial_points,
            metadata=study.meta,
            seed=study.seed,
            created_at=_aware(study.created_at),  # type: ignore[arg-type]
            counts=counts,
            best=None if best is None else self._trial_public(best, study.name, now),
            model=self._model(session, study) if counts.complete else None,
        )

    def _model(self, session: Session, study: Study) -> Model:
        return self.models.hyperparameters(_view(study), self._trial_data(session, study)).model

    # ---- trials --------------------------------------------------------------------------

    def _trial_data(self, session: Session, study: Study) -> TrialData:
        """Gives the study's complete trials in told order and its pending, unexpired points."""
        now = utc_now()
        names = [p.name for p in _study_parameters(study)]
        # One statement, so the trials and the newest id come from the same snapshot even under
        # PostgreSQL's READ COMMITTED (two statements could see different commits).
        rows = session.execute(
            select(
                Trial.id,
                Trial.state,
                Trial.reward,
                Trial.told_at,
                Trial.lease_expires_at,
            )
            .where(Trial.study_id == study.id)
            .order_by(Trial.id)
        ).all()
        # A trial's point never changes: each is read (and its JSON parsed) once, then kept.
        points = self._points.setdefault(study.id, {})
        missing = [row[0] for row in rows if row[0] not in points]
        for start in range(0, len(missing), _POINTS_PER_QUERY):
            chunk = missing[start : start + _POINTS_PER_QUERY]
            for trial_id, params in session.execute(
                select(Trial.id, Trial.params).where(Trial.id.in_(chunk))
            ):
                points[trial_id] = tuple(float(params[n]) for n in names)
        told, pending = [], []
        for trial_id, state, reward, told_at, lease in rows:
            x = points[trial_id]
            if state == COMPLETE and reward is not None:
                told.append(((told_at or datetime.min, trial_id), x, float(reward)))
            elif state == PENDING and (lease is None or lease > now):
                pending.append(x)
        told.sort(key=lambda item: item[0])
        max_id = rows[-1][0] if rows else 0
        return TrialData(told=tuple(told), pending=tuple(pending), max_trial_id=max_id)

    def ask(self, name: str, worker: str | None) -> AskAnswer:
        """Stores and gives the study's next trial: an initial point, else the best mode.

        Asks that arrive while the study's lock is held wait in its queue; whichever of them
        gets the lock next serves every waiting ask in one batch (one snapshot, one mode
        search, sequential believers: Optimizer.suggest_batch), so k queued asks cost about one.
        """
        study_id = self._study_id(name)
        queue = self._queue(study_id)
        mine: Future[AskAnswer] = Future()
        with queue.guard:
            queue.waiting.append((worker, mine))
        with self.models.lock(study_id):
            if not mine.done():
                with queue.guard:
                    batch = queue.waiting[:MAX_ASK_BATCH]
                    del queue.waiting[:MAX_ASK_BATCH]
                self._serve(name, batch)
        return mine.result()

    def _study_id(self, name: str) -> int:
        """Gives the study's id (studies are never renamed or deleted, so it is kept)."""
        with self._queues_guard:
            known = self._ids.get(name)
        if known is not None:
            return known
        with self.db.session() as session:
            found = session.scalar(select(Study.id).where(Study.name == name))
        if found is None:
            raise _no_study(name)
        with self._queues_guard:
            self._ids[name] = int(found)
        return int(found)

    def _queue(self, study_id: int) -> _AskQueue:
        with self._queues_guard:
            return self._queues.setdefault(study_id, _AskQueue())

    def _serve(self, name: str, batch: list[tuple[str | None, Future[AskAnswer]]]) -> None:
        """Answers every ask of the batch (holding the study's lock), or fails them all."""
        workers = [worker for worker, _ in batch]
        start = time.perf_counter()
        try:
            for attempt in range(OPTIMISTIC_ATTEMPTS + 1):
                answers = self._ask_once(name, workers, hold_lock=attempt == OPTIMISTIC_ATTEMPTS)
                if answers is not None:
                    break
            else:
                raise AssertionError("an ask under the write lock always stores its trials")
        except BaseException as error:
            for _, future in batch:
                future.set_exception(error)
            if not isinstance(error, Exception):
                raise
            return
        for (_, future), answer in zip(batch, answers, strict=True):
            future.set_result(answer)
        log.debug(
            "study %r: %d ask(s) answered in %.1f ms (%.1f ms of it in the model)",
            name,
            len(batch),
            1000.0 * (time.perf_counter() - start),
            1000.0 * self._model_seconds,
        )

    def _ask_once(
        self, name: str, workers: list[str | None], hold_lock: bool
    ) -> list[AskAnswer] | None:
        """Gives the stored trials, or None when another process added a trial meanwhile."""
        if hold_lock:
            with self.db.session(write=True) as session:
                study = self._study(session, name, lock=True)
                data = self._trial_data(session, study)
                suggestions = self.models.suggest_batch(_view(study), data, len(workers))
                return self._store_asked(session, study, suggestions, workers)
        with self.db.session() as session:
            study = self._study(session, name)
            view, data = _view(study), self._trial_data(session, study)
        began = time.perf_counter()
        suggestions = self.models.suggest_batch(view, data, len(workers))
        self._model_seconds = time.perf_counter() - began
        with self.db.session(write=True) as session:
            # PostgreSQL: the row lock serialises the asks of every process on this study.
            session.execute(select(Study.id).where(Study.id == study.id).with_for_update())
            latest = session.scalar(select(func.max(Trial.id)).where(Trial.study_id == study.id))
            if (latest or 0) != data.max_trial_id:
                return None
            return self._store_asked(session, study, suggestions, workers)

    def _store_asked(
        self,
        session: Session,
        study: Study,
        suggestions: Sequence[Suggested],
        workers: Sequence[str | None],
    ) -> list[AskAnswer]:
        now = utc_now()
        names = [p.name for p in _study_parameters(study)]
        lease = now + timedelta(seconds=_lease_seconds(study.settings, self.lease_seconds))
        trials = []
        for suggestion, worker in zip(suggestions, workers, strict=True):
            x = np.asarray(suggestion.x, float)
            trial = Trial(
                study_id=study.id,
                state=PENDING,
                params={n: float(v) for n, v in zip(names, x, strict=True)},
                **suggestion.expectation(),
                worker=worker,
                asked_at=now,
                lease_expires_at=lease,
            )
            session.add(trial)
            trials.append(trial)
        session.flush()  # in order, so the ids follow the batch's order of choice
        return [
            AskAnswer(
                trial_id=trial.id,
                params=trial.params,
                mean=trial.mean,
                std=trial.std,
                merit=trial.merit,
                confidence_share=trial.confidence_share,
                shift=trial.shift,
                initial=trial.initial,
                lease_expires_at=_aware(trial.lease_expires_at),
            )
            for trial in trials
        ]

    def _trial(self, session: Session, name: str, trial_id: int) -> Trial:
        """Gives the study's trial, locked for the write (one statement, the study by name)."""
        trial = session.scalars(
            select(Trial)
            .join(Study, Study.id == Trial.study_id)
            .where(Study.name == name, Trial.id == trial_id)
            .with_for_update(of=Trial)
        ).one_or_none()
        if trial is None:
            self._study(session, name)  # NotFoundError when the study is missing
            raise NotFoundError(
                f"study {name!r} has no trial {trial_id}; list its trials with "
                f"GET /v1/studies/{name}/trials"
            )
        return trial

    def _trial_public(self, trial: Trial, study: str, now: datetime) -> TrialPublic:
        return TrialPublic(
            id=trial.id,
            study=study,
            state=trial.public_state(now),  # type: ignore[arg-type]
            params=trial.params,
            reward=trial.reward,
            info=trial.info,
            mean=trial.mean,
            std=trial.std,
            merit=trial.merit,
            confidence_share=trial.confidence_share,
            shift=trial.shift,
            initial=trial.initial,
            worker=trial.worker,
            reason=trial.reason,
            asked_at=_aware(trial.asked_at),  # type: ignore[arg-type]
            told_at=_aware(trial.told_at),
            lease_expires_at=_aware(trial.lease_expires_at),
        )

    def tell(
        self, name: str, trial_id: int, reward: float, info: dict[str, Any] | None
    ) -> TrialPublic:
        """Stores the trial's reward (also after its lease ran out) and gives the trial.

        Telling the same reward and info again gives the stored trial (a retried tell is
        safe); another reward, or a tell on a failed trial, is a ConflictError.

        Group commit: tells that arrive while another group is being committed wait, and the
        next of them commits all that waited in one transaction (one fsync). Each is answered
        only once that commit is durable; a tell that is refused (404, 409) changes nothing and
        does not hold the others back.
        """
        queue = self._tells
        mine: Future[TrialPublic] = Future()
        with queue.guard:
            queue.waiting.append(((name, trial_id, reward, info), mine))
        with queue.committer:
            if not mine.done():
                with queue.guard:
                    group, queue.waiting = queue.waiting, []
                self._commit_tells(group)
        return mine.result()

    def _commit_tells(self, group: list[tuple[_TellArgs, Future[TrialPublic]]]) -> None:
        """Stores the group's tells in one transaction and answers each (holding the lock)."""
        # In trial id order: two servers committing overlapping groups lock rows alike.
        group = sorted(group, key=lambda item: item[0][1])
        stored: list[tuple[Future[TrialPublic], TrialPublic]] = []
        try:
            with self.db.session(write=True) as session:
                # One statement finds and locks every trial of the group.
                found = {
                    (name, trial.id): trial
                    for trial, name in session.execute(
                        select(Trial, Study.name)
                        .join(Study, Study.id == Trial.study_id)
                        .where(Trial.id.in_({args[1] for args, _ in group}))
                        .with_for_update(of=Trial)
                    ).all()
                }
                for args, future in group:
                    try:
                        trial = found.get((args[0], args[1]))
                        if trial is None:
                            self._trial(session, args[0], args[1])  # raises NotFoundError
                        assert trial is not None
                        stored.append((future, self._apply_tell(trial, *args)))
                    except MeritError as error:
                        future.set_exception(error)
        except BaseException as error:
            if len(group) > 1 and isinstance(error, Exception):
                # Nothing of the group was stored: each alone, so one cannot sink the others.
                for args, future in group:
                    if not future.done():
                        self._commit_tells([(args, future)])
                return
            for _, future in group:
                if not future.done():
                    future.set_exception(error)
            if not isinstance(error, Exception):
                raise
            return
        for future, answer in stored:
            future.set_result(answer)

    def _apply_tell(
        self,
        trial: Trial,
        name: str,
        trial_id: int,
        reward: float,
        info: dict[str, Any] | None,
    ) -> TrialPublic:
        """Tells the (locked) trial, unless refused: then it changes nothing."""
        if trial.state == COMPLETE:
            if trial.reward == reward and (trial.info or {}) == (info or {}):
                return self._trial_public(trial, name, utc_now())
            raise ConflictError(
                f"trial {trial_id} of study {name!r} was already told reward {trial.reward}"
                f"{'' if trial.reward != reward else ' with other info'}; a trial is told "
                "once: ask for a new trial to run it again"
            )
        if trial.state == FAILED:
            raise ConflictError(
                f"trial {trial_id} of study {name!r} was marked failed"
                f"{f' ({trial.reason})' if trial.reason else ''}; store the result as a new "
                f"trial with POST /v1/studies/{name}/trials"
            )
        now = utc_now()
        trial.state, trial.reward, trial.info, trial.told_at = COMPLETE, reward, info, now
        return self._trial_public(trial, name, now)

    def fail(self, name: str, trial_id: int, reason: str | None) -> TrialPublic:
        """Marks the trial failed, so it is no longer pending, and gives it; repeating is safe."""
        with self.db.session(write=True) as session:
            trial = self._trial(session, name, trial_id)
            if trial.state == COMPLETE:
                raise ConflictError(
                    f"trial {trial_id} of study {name!r} is complete with reward "
                    f"{trial.reward}; a told trial cannot fail"
                )
            now = utc_now()
            if trial.state == PENDING:
                trial.state, trial.reason, trial.told_at = FAILED, reason, now
                session.flush()
            return self._trial_public(trial, name, now)

    def heartbeat(self, name: str, trial_id: int) -> TrialPublic:
        """Extends the pending trial's lease and gives it; ConflictError once it is not pending."""
        with self.db.session(write=True) as session:
            trial = self._trial(session, name, trial_id)
            now = utc_now()
            state = trial.public_state(now)
            if state != PENDING:
                hint = (
                    "its lease ran out and its point may be asked again; tell the result "
                    "anyway (a late tell is stored)"
                    if state == EXPIRED
                    else "only a pending trial has a lease"
                )
                raise ConflictError(f"trial {trial_id} of study {name!r} is {state}: {hint}")
            settings = session.scalar(select(Study.settings).where(Study.id == trial.study_id))
            lease = _lease_seconds(settings or {}, self.lease_seconds)
            trial.lease_expires_at = now + timedelta(seconds=lease)
            session.flush()
            return self._trial_public(trial, name, now)

    def add_trial(
        self,
        name: str,
        params: dict[str, float],
        reward: float,
        info: dict[str, Any] | None,
        worker: str | None,
    ) -> TrialPublic:
        """Stores a completed trial run elsewhere (a demonstration, imported history)."""
        with self.db.session(write=True) as session:
            study = self._study(session, name)
            point_vector(study, params, "params")
            now = utc_now()
            trial = Trial(
                study_id=study.id,
                state=COMPLETE,
                params={p.name: float(params[p.name]) for p in _study_parameters(study)},
                reward=reward,
                info=info,
                initial=False,
                worker=worker,
                asked_at=now,
                told_at=now,
            )
            session.add(trial)
            session.flush()
            return self._trial_public(trial, study.name, now)

    def trials(self, name: str, state: str | None = None) -> list[TrialPublic]:
        """Gives the study's trials in id order, optionally only those in one state."""
        with self.db.session() as session:
            study = self._study(session, name)
            now = utc_now()
            found = session.scalars(
                select(Trial).where(Trial.study_id == study.id).order_by(Trial.id)
            ).all()
            public = [self._trial_public(t, study.name, now) for t in found]
        return [t for t in public if state is None or t.state == state]

    def trials_csv(self, name: str, state: str | None = None) -> str:
        """Gives the study's trials as CSV: one column per parameter, then the trial's fields."""
        trials = self.trials(name, state)
        with self.db.session() as session:
            names = [p.name for p in _study_parameters(self._study(session, name))]
        out = io.StringIO()
        writer = csv.writer(out, lineterminator="\n")
        writer.writerow(["id", "state", *names, *CSV_FIELDS[2:]])
        for t in trials:
            row = t.model_dump(mode="json")
            writer.writerow(
                [t.id, t.state, *(t.params[n] for n in names)]
                + ["" if row[f] is None else row[f] for f in CSV_FIELDS[2:]]
            )
        return out.getvalue()

    def predict(self, name: str, points: Sequence[dict[str, float]]) -> Predictions:
        """Gives μ, σ and merit at each point, from the model the next ask would use."""
        with self.db.session() as session:
            study = self._study(session, name)
            X = [point_vector(study, p, f"points[{i}]") for i, p in enumerate(points)]
            view, data = _view(study), self._trial_data(session, study)
        return self.models.predict(view, data, X)


def _no_study(name: str) -> NotFoundError:
    return NotFoundError(
        f"no study named {name!r}; list the studies with GET /v1/studies or create it with "
        "POST /v1/studies"
    )


def _resolved(settings: dict[str, Any]) -> tuple[dict[str, Any], int]:
    """Gives the settings a new study stores, every optimizer key filled in from today's
    defaults and its preset (the server's lease as given), and the defaults' version."""
    from app.optimizer import SETTINGS_VERSION, Settings

    full = Settings.from_dict(_optimizer_settings(settings)).to_dict()
    if LEASE_SETTING in settings:
        full[LEASE_SETTING] = settings[LEASE_SETTING]
    return full, SETTINGS_VERSION


def _study_row(body: StudyCreate) -> Study:
    """Gives the (unsaved) Study row that a creation request describes."""
    return Study(
        name=body.name,
        parameters=[p.model_dump() for p in body.parameters],
        settings=body.settings,
        initial_points=body.initial_points,
        meta=body.metadata,
        seed=body.seed,
        created_at=utc_now(),
    )
