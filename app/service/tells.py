"""Tells, committed in groups: tells that arrive while another group is being committed wait,
and the next of them commits all that waited in one transaction (one fsync). Each is answered
only once that commit is durable; a tell that is refused (404, 409) changes nothing and does
not hold the others back."""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any

from app.db import Database
from app.errors import MeritError
from app.schemas import TrialPublic
from app.service import rules, store
from app.service.coalescer import Coalescer


@dataclass(frozen=True)
class Tell:
    """One tell: the trial of a study, its reward and info."""

    study: str
    trial_id: int
    reward: float
    info: dict[str, Any] | None


class Tells:
    """Stores tells on one database, in groups."""

    def __init__(self, db: Database) -> None:
        self.db = db
        self.queue: Coalescer[Tell, TrialPublic] = Coalescer(self.commit)

    def tell(self, tell: Tell) -> TrialPublic:
        """Stores the trial's reward (also after its lease ran out) and gives the trial.

        Telling the same reward and info again gives the stored trial (a retried tell is
        safe); another reward, or a tell on a failed trial, is a ConflictError.
        """
        return self.queue(tell)

    def commit(self, tells: list[Tell]) -> list[TrialPublic | Exception]:
        """Stores the tells in one transaction and gives each one's answer or refusal; when the
        transaction fails, each tell not refused is committed alone, so one cannot sink the
        others."""
        # In trial id order: two servers committing overlapping groups lock rows alike.
        order = sorted(range(len(tells)), key=lambda i: tells[i].trial_id)
        answers: dict[int, TrialPublic | Exception] = {}
        try:
            with self.db.session(write=True) as session:
                found = store.trials_for_write(session, {t.trial_id for t in tells})
                for i in order:
                    tell = tells[i]
                    try:
                        trial = found.get((tell.study, tell.trial_id))
                        if trial is None:  # raises NotFoundError
                            trial = store.trial_for_write(session, tell.study, tell.trial_id)
                        now = store.utc_now()
                        rules.apply_tell(trial, tell.study, tell.reward, tell.info, now)
                        answers[i] = store.trial_public(trial, tell.study, now)
                    except MeritError as error:
                        answers[i] = error
        except Exception:
            if len(tells) == 1:
                raise
            # Nothing of the group was stored: each alone (the refused ones stay refused).
            for i in order:
                if not isinstance(answers.get(i), MeritError):
                    try:
                        answers[i] = self.commit([tells[i]])[0]
                    except Exception as error:
                        answers[i] = error
        return [answers[i] for i in range(len(tells))]
