"""The optimizer of each study, kept in memory between requests so asks do not refit from scratch.

An entry is only ever brought up to date, never trusted blindly: each use passes the study's
complete trials and pending points as read from the database. Complete trials are told in the
order they were told to the server (told time, then id) — the optimizer's hyperparameter fits
and its shift depend on that order — so an entry that has seen a prefix of that sequence tells
the rest and replaces its pending set, and any other entry is rebuilt. Either way the optimizer
is in the state a fresh one told the same sequence would be in.
"""

from __future__ import annotations

import threading
from collections import OrderedDict
from dataclasses import dataclass, field
from datetime import datetime
from typing import Any

import numpy as np

# Studies whose optimizers stay in memory; the least recently used beyond this are dropped.
MAX_CACHED_STUDIES = 64


@dataclass(frozen=True)
class StudyView:
    """What the optimizer of one study is built from, read from its row."""

    id: int
    created_at: datetime
    names: tuple[str, ...]
    bounds: tuple[tuple[float, float], ...]
    settings: dict[str, Any]
    initial_points: tuple[tuple[float, ...], ...] | None
    seed: int


@dataclass(frozen=True)
class TrialData:
    """A study's trials as the optimizer sees them: told ones in told order, pending points."""

    told: tuple[tuple[tuple[datetime, int], tuple[float, ...], float], ...]  # (key, x, reward)
    pending: tuple[tuple[float, ...], ...]
    max_trial_id: int


@dataclass
class _Entry:
    optimizer: Any
    told: list[tuple[datetime, int]] = field(default_factory=list)  # (told time, id), in order


def build_optimizer(view: StudyView) -> Any:
    """Gives a fresh optimizer for the study; ValueError if its settings are not acceptable."""
    from app.optimizer import Optimizer

    initial = None if view.initial_points is None else np.asarray(view.initial_points, float)
    return Optimizer(
        bounds=list(view.bounds),
        seed=view.seed,
        settings=dict(view.settings),
        initial_points=initial,
    )


@dataclass(frozen=True)
class Suggested:
    """An optimizer's Suggestion as plain numbers (it crosses process boundaries)."""

    x: tuple[float, ...]
    mean: float
    std: float
    merit: float
    confidence_share: float
    shift: float
    initial: bool


class ModelCache:
    """Gives each study's optimizer, brought up to date with the trials passed in.

    Not thread-safe: callers serialise the use of one study (ModelRunner's per-study lock).
    """

    def __init__(self, max_studies: int = MAX_CACHED_STUDIES) -> None:
        self._max_studies = max_studies
        self._entries: OrderedDict[tuple[int, datetime], _Entry] = OrderedDict()
        self._guard = threading.Lock()

    def optimizer(self, view: StudyView, data: TrialData) -> Any:
        """Gives the study's optimizer with exactly `data`'s told trials and pending points."""
        key = (view.id, view.created_at)
        with self._guard:
            entry = self._entries.get(key)
            if entry is not None:
                self._entries.move_to_end(key)
        order = [told_key for told_key, _, _ in data.told]
        if entry is None or order[: len(entry.told)] != entry.told:
            entry = _Entry(build_optimizer(view))
        for told_key, x, reward in data.told[len(entry.told) :]:
            entry.optimizer.tell(np.asarray(x, float), float(reward))
            entry.told.append(told_key)
        pending = np.asarray(data.pending, float).reshape(len(data.pending), len(view.bounds))
        entry.optimizer.set_pending(pending)
        with self._guard:
            self._entries[key] = entry
            self._entries.move_to_end(key)
            while len(self._entries) > self._max_studies:
                self._entries.popitem(last=False)
        return entry.optimizer

    def suggest_batch(self, view: StudyView, data: TrialData, k: int) -> list[Suggested]:
        """Gives the study's next k trials for `data`, each pending for the next ones (the
        first is the optimizer's suggestion; the state is not changed)."""
        return [_plain(s) for s in self.optimizer(view, data).suggest_batch(k)]

    def warm(self) -> None:
        """Loads the optimizer's modules and runs one small suggestion, so that the first real
        ask does not pay for imports (about a second in a fresh process)."""
        from app.optimizer import Optimizer

        optimizer = Optimizer([(0.0, 1.0)] * 2, seed=0)
        for x in ((0.2, 0.3), (0.7, 0.6), (0.4, 0.9)):
            optimizer.tell(np.asarray(x), float(sum(x)))
        optimizer.suggest_batch(2)

    def predict(
        self, view: StudyView, data: TrialData, X: list[list[float]]
    ) -> tuple[list[float], list[float], list[float]]:
        """Gives μ, σ and merit at the points X (original units)."""
        posterior = self.optimizer(view, data).predict(np.asarray(X, float))
        return (
            [float(v) for v in posterior.mean],
            [float(v) for v in posterior.std],
            [float(v) for v in posterior.merit],
        )

    def hyperparameters(self, view: StudyView, data: TrialData) -> dict[str, Any]:
        """Gives the model's hyperparameters for `data` as plain JSON values."""
        hyper = self.optimizer(view, data).hyperparameters
        return {
            k: ([float(w) for w in np.atleast_1d(v)] if k == "widths" else float(v))
            for k, v in hyper.items()
        }


def _plain(s: Any) -> Suggested:
    """Gives an optimizer's Suggestion as plain numbers."""
    return Suggested(
        x=tuple(float(v) for v in np.asarray(s.x, float)),
        mean=float(s.mean),
        std=float(s.std),
        merit=float(s.merit),
        confidence_share=float(s.confidence_share),
        shift=float(s.shift),
        initial=bool(s.initial),
    )
