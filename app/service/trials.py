"""Trials apart from asks and tells: fail, heartbeat, add a completed one, list (JSON or CSV)."""

from __future__ import annotations

import csv
import io
from datetime import timedelta
from typing import Any

from app.db import Database
from app.errors import ConflictError
from app.models import COMPLETE, EXPIRED, FAILED, PENDING, Trial
from app.schemas import TrialPublic
from app.service import rules, store

CSV_FIELDS = (
    "id",
    "number",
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


class Trials:
    """The trials of the studies on one database."""

    def __init__(self, db: Database, lease_seconds: float) -> None:
        self.db = db
        self.lease_seconds = lease_seconds

    def fail(
        self, name: str, trial_id: int, reason: str | None, retry: bool = False
    ) -> TrialPublic:
        """Marks the trial failed, so it is no longer pending, and gives it; repeating is safe.
        The model counts the failure at its point unless `retry` released the point."""
        with self.db.session(write=True) as session:
            trial = store.trial_for_write(session, name, trial_id)
            if trial.state == COMPLETE:
                raise ConflictError(
                    f"trial {trial_id} of study {name!r} is complete with reward "
                    f"{trial.reward}; a told trial cannot fail"
                )
            now = store.utc_now()
            if trial.state == PENDING:
                trial.state, trial.reason, trial.told_at = FAILED, reason, now
                trial.released = retry
                session.flush()
            return store.trial_public(trial, name, now)

    def heartbeat(self, name: str, trial_id: int) -> TrialPublic:
        """Extends the pending trial's lease and gives it; ConflictError once it is not pending."""
        with self.db.session(write=True) as session:
            trial = store.trial_for_write(session, name, trial_id)
            now = store.utc_now()
            state = trial.public_state(now)
            if state != PENDING:
                hint = (
                    "its lease ran out and its point may be asked again; tell the result "
                    "anyway (a late tell is stored)"
                    if state == EXPIRED
                    else "only a pending trial has a lease"
                )
                raise ConflictError(f"trial {trial_id} of study {name!r} is {state}: {hint}")
            settings = store.study_settings(session, trial.study_id)
            lease = rules.lease_seconds(settings, self.lease_seconds)
            trial.lease_expires_at = now + timedelta(seconds=lease)
            session.flush()
            return store.trial_public(trial, name, now)

    def add(
        self,
        name: str,
        params: dict[str, Any],
        reward: float,
        info: dict[str, Any] | None,
        worker: str | None,
    ) -> TrialPublic:
        """Stores a completed trial run elsewhere (a demonstration, imported history)."""
        with self.db.session(write=True) as session:
            study = store.study_by_name(session, name, lock=True)
            x = rules.point_vector(study, params, "params")
            now = store.utc_now()
            trial = Trial(
                study_id=study.id,
                number=store.next_number(session, study.id),
                state=COMPLETE,
                params=store.point_values(store.parameters(study), x),
                reward=reward,
                info=info,
                initial=False,
                worker=worker,
                asked_at=now,
                told_at=now,
            )
            session.add(trial)
            session.flush()
            return store.trial_public(trial, study.name, now)

    def of(
        self, name: str, state: str | None = None, after: int | None = None
    ) -> list[TrialPublic]:
        """Gives the study's trials in id order, optionally only those in one state (`after`:
        numbered above it, or pending or expired)."""
        with self.db.session() as session:
            study = store.study_by_name(session, name)
            now = store.utc_now()
            public = [
                store.trial_public(t, study.name, now)
                for t in store.trials_of(session, study, after)
            ]
        return [t for t in public if state is None or t.state == state]

    def as_csv(self, name: str, state: str | None = None, after: int | None = None) -> str:
        """Gives the study's trials as CSV: one column per parameter, then the trial's fields."""
        trials = self.of(name, state, after)
        with self.db.session() as session:
            names = [p.name for p in store.parameters(store.study_by_name(session, name))]
        out = io.StringIO()
        writer = csv.writer(out, lineterminator="\n")
        writer.writerow(["id", "number", "state", *names, *CSV_FIELDS[3:]])
        for t in trials:
            row = t.model_dump(mode="json")
            writer.writerow(
                [t.id, t.number, t.state, *(t.params[n] for n in names)]
                + ["" if row[f] is None else row[f] for f in CSV_FIELDS[3:]]
            )
        return out.getvalue()
