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


class ModelCache:
    """Gives each study's optimizer, brought up to date with the trials passed in.

    Callers hold `lock(study_id)` while they use the optimizer: the optimizer is not
    thread-safe, and holding the lock across a whole ask serialises the asks of one process.
    """

    def __init__(self, max_studies: int = MAX_CACHED_STUDIES) -> None:
        self._max_studies = max_studies
        self._entries: OrderedDict[tuple[int, datetime], _Entry] = OrderedDict()
        self._locks: dict[int, threading.Lock] = {}
        self._guard = threading.Lock()
        # The last hyperparameters given per study, with the told sequence they belong to.
        self._hyper: dict[tuple[int, datetime], tuple[list[tuple[datetime, int]], Any]] = {}

    def lock(self, study_id: int) -> threading.Lock:
        """Gives the lock that guards the study's optimizer."""
        with self._guard:
            return self._locks.setdefault(study_id, threading.Lock())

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

    def hyperparameters(self, view: StudyView, data: TrialData) -> dict[str, Any]:
        """Gives the study's model hyperparameters for `data`'s told trials.

        They depend on the told trials only (not on pending ones), so while those are unchanged
        they are given from memory without waiting for an ask that holds the study's lock.
        """
        key = (view.id, view.created_at)
        order = [told_key for told_key, _, _ in data.told]
        with self._guard:
            memo = self._hyper.get(key)
        if memo is not None and memo[0] == order:
            return dict(memo[1])
        with self.lock(view.id):
            hyper = dict(self.optimizer(view, data).hyperparameters)
        with self._guard:
            self._hyper[key] = (order, hyper)
            while len(self._hyper) > self._max_studies:
                self._hyper.pop(next(iter(self._hyper)))
        return dict(hyper)
