"""What the endpoints do, one part per job; the routers call `Service`, which hands each call
to its part:

- `studies`: create, list and read studies, predictions (`Studies`);
- `asks`: the next trials, batched per study, committed optimistically (`Asks`);
- `tells`: rewards, committed in groups (`Tells`);
- `trials`: fail, heartbeat, add and list trials (`Trials`);
- `store`: the queries, rows in and the API's models out; `rules`: the domain rules;
  `coalescer`: the leader/follower batching that asks and tells share.

Every rule of the HTTP contract lives here, with errors that say what to do.
"""

from __future__ import annotations

from collections.abc import Sequence
from typing import Any

from app.db import Database
from app.model_runner import ModelRunner
from app.schemas import (
    AskAnswer,
    Predictions,
    Recommendation,
    StudyCreate,
    StudyPublic,
    TrialPublic,
)
from app.service.asks import Asks
from app.service.store import PointCache, utc_now
from app.service.studies import Studies
from app.service.tells import Tell, Tells
from app.service.trials import Trials
from app.settings import DEFAULT_BLAS_THREADS, DEFAULT_MODEL_PROCESSES

__all__ = ["Service", "utc_now"]


class Service:
    """Gives the answers of the HTTP API, on one database."""

    def __init__(
        self,
        db: Database,
        lease_seconds: float,
        model_process: bool = True,
        model_processes: int = DEFAULT_MODEL_PROCESSES,
        blas_threads: int = DEFAULT_BLAS_THREADS,
    ) -> None:
        self.db = db
        self.lease_seconds = lease_seconds
        self.models = ModelRunner.make(
            in_child_process=model_process, processes=model_processes, blas_threads=blas_threads
        )
        points: PointCache = {}  # study id: trial id: x, shared by every part that reads them
        self.studies = Studies(db, self.models, points)
        self.asks = Asks(db, self.models, points, lease_seconds)
        self.tells = Tells(db)
        self.records = Trials(db, lease_seconds)  # the other trial operations: fail, add, list

    def create_study(self, body: StudyCreate) -> StudyPublic:
        """Stores a new study and gives it; ConflictError if the name is taken."""
        return self.studies.create(body)

    def list_studies(self, full: bool = False) -> list[StudyPublic]:
        """Gives every study, oldest first; `full`: with metadata and model."""
        return self.studies.all(full)

    def get_study(self, name: str) -> StudyPublic:
        """Gives one study with its counts, best trial and current model."""
        return self.studies.get(name)

    def delete_study(self, name: str) -> None:
        """Deletes the study and its trials."""
        self.studies.delete(name)

    def recommend(self, name: str) -> Recommendation:
        """Gives the point to deploy (the told trial of the best posterior mean)."""
        return self.studies.recommend(name)

    def predict(self, name: str, points: Sequence[dict[str, Any]]) -> Predictions:
        """Gives μ, σ and merit at each point, from the model the next ask would use."""
        return self.studies.predict(name, points)

    def ask(self, name: str, worker: str | None) -> AskAnswer:
        """Stores and gives the study's next trial: an initial point, else the best mode."""
        return self.asks.ask(name, worker)

    def tell(
        self, name: str, trial_id: int, reward: float, info: dict[str, Any] | None
    ) -> TrialPublic:
        """Stores the trial's reward and gives the trial, once committed (see `tells`)."""
        return self.tells.tell(Tell(name, trial_id, reward, info))

    def fail(
        self, name: str, trial_id: int, reason: str | None, retry: bool = False
    ) -> TrialPublic:
        """Marks the trial failed and gives it; repeating is safe."""
        return self.records.fail(name, trial_id, reason, retry)

    def heartbeat(self, name: str, trial_id: int) -> TrialPublic:
        """Extends the pending trial's lease and gives it."""
        return self.records.heartbeat(name, trial_id)

    def add_trial(
        self,
        name: str,
        params: dict[str, Any],
        reward: float,
        info: dict[str, Any] | None,
        worker: str | None,
    ) -> TrialPublic:
        """Stores a completed trial run elsewhere (a demonstration, imported history)."""
        return self.records.add(name, params, reward, info, worker)

    def trials(
        self, name: str, state: str | None = None, after: int | None = None
    ) -> list[TrialPublic]:
        """Gives the study's trials in id order, optionally only those in one state (`after`:
        numbered above it, or pending or expired)."""
        return self.records.of(name, state, after)

    def trials_csv(self, name: str, state: str | None = None, after: int | None = None) -> str:
        """Gives the study's trials as CSV: one column per parameter, then the trial's fields."""
        return self.records.as_csv(name, state, after)
