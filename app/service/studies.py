"""Studies: create, list and read them (with their counts, best trial and model), and the
model's predictions."""

from __future__ import annotations

from collections.abc import Sequence
from typing import Any

from sqlalchemy.exc import IntegrityError
from sqlalchemy.orm import Session

from app.db import Database
from app.errors import ConflictError
from app.model_runner import ModelRunner
from app.models import Study
from app.schemas import Predictions, Recommendation, StudyCreate, StudyPublic
from app.service import rules, store


class Studies:
    """Studies on one database, their models from one ModelRunner."""

    def __init__(self, db: Database, models: ModelRunner, points: store.PointCache) -> None:
        self.db = db
        self.models = models
        self.points = points

    def create(self, body: StudyCreate) -> StudyPublic:
        """Stores a new study and gives it; ConflictError if the name is taken."""
        rules.check_new_study(body)
        with self.db.session(write=True) as session:
            if store.name_taken(session, body.name):
                raise ConflictError(
                    f"a study named {body.name!r} exists already; pick another name or use it "
                    f"with GET /v1/studies/{body.name}"
                )
            study = store.study_row(body)
            study.settings, study.settings_version = rules.resolved_settings(body.settings)
            session.add(study)
            try:
                session.flush()
            except IntegrityError as error:
                # Another request created the same name between the check and the insert.
                raise ConflictError(f"a study named {body.name!r} exists already") from error
            return self._public(session, study)

    def delete(self, name: str) -> None:
        """Deletes the study and every trial of it; NotFoundError when there is none."""
        with self.db.session(write=True) as session:
            study = store.study_by_name(session, name, lock=True)
            key = (study.id, study.created_at)
            store.delete_study(session, study)
        self.points.pop(key, None)

    def all(self, full: bool = False) -> list[StudyPublic]:
        """Gives every study, oldest first; without `full`, without its metadata and model
        (megabytes of metadata, or a fit per study, made the list slow)."""
        with self.db.session() as session:
            return [
                self._public(session, s, full=full)
                for s in store.all_studies(session, with_metadata=full)
            ]

    def get(self, name: str) -> StudyPublic:
        """Gives one study with its counts, best trial and current model."""
        with self.db.session() as session:
            return self._public(session, store.study_by_name(session, name))

    def _public(self, session: Session, study: Study, full: bool = True) -> StudyPublic:
        now = store.utc_now()
        counted = store.counts(session, study, now)
        best = store.best_trial(session, study)
        model = None
        if full and counted.complete:
            data = store.trial_data(session, study, self.points, store.utc_now())
            model = self.models.hyperparameters(store.view(study), data).model
        return store.study_public(study, now, counted, best, model, with_metadata=full)

    def recommend(self, name: str) -> Recommendation:
        """Gives the point to deploy: the told trial of the best posterior mean; ConflictError
        while no trial has a reward."""
        with self.db.session() as session:
            study = store.study_by_name(session, name)
            view = store.view(study)
            data = store.trial_data(session, study, self.points, store.utc_now())
        if not any(reward is not None for _, _, reward in data.told):
            raise ConflictError(
                f"study {name!r} has no trial with a reward yet: nothing to recommend"
            )
        best = self.models.recommend(view, data)
        return Recommendation(
            trial_id=best.key[1],
            params=store.point_values(store.parameters(study), best.x),
            mean=best.mean,
            std=best.std,
            reward=best.reward,
        )

    def predict(self, name: str, points: Sequence[dict[str, Any]]) -> Predictions:
        """Gives μ, σ and merit at each point, from the model the next ask would use."""
        with self.db.session() as session:
            study = store.study_by_name(session, name)
            X = [rules.point_vector(study, p, f"points[{i}]") for i, p in enumerate(points)]
            view = store.view(study)
            data = store.trial_data(session, study, self.points, store.utc_now())
        return self.models.predict(view, data, X)
