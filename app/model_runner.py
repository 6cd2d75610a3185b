"""Where the Gaussian-process work runs: in a child process by default, so that the server's
threads answering tells and reads never wait for the GIL behind a mode search.

Two `ModelBackend`s: `ModelCache` (app.model_cache) computes in this process;
`ChildProcessModels` sends each call to a child process that holds a ModelCache of its own
(one optimizer per study, kept up to date). The child keeps a copy of each study's told trials,
so each call sends only the told trials it has not seen, and every pending point. `ModelRunner`
puts the per-study locks and the memo of hyperparameters in front of either: the locks stay in
the server process, serialising its asks; the child runs one call at a time anyway.
"""

from __future__ import annotations

import multiprocessing.util
import threading
from collections import OrderedDict
from collections.abc import Callable
from concurrent.futures.process import BrokenProcessPool
from dataclasses import dataclass
from datetime import datetime
from functools import partial
from typing import TypeVar

from app.model_backend import (
    Fitted,
    ModelBackend,
    Recommended,
    StudyView,
    Suggested,
    Told,
    ToldKey,
    TrialData,
)
from app.model_cache import MAX_CACHED_STUDIES, ModelCache
from app.processes import LazyExecutor, spawned_worker, watch_parent
from app.schemas import Predictions

T = TypeVar("T")
StudyKey = tuple[int, datetime]
# A computation on the child's cache for one study, brought up to date.
Work = Callable[[ModelCache, StudyView, TrialData], T]


@dataclass(frozen=True)
class TrialDelta:
    """A study's trials as sent to the child: the told trials after the first `base` the child
    holds already (`base_key`: the last of those, checked), and every pending point."""

    base: int
    base_key: ToldKey | None
    told: tuple[Told, ...]
    pending: tuple[tuple[float, ...], ...]
    max_trial_id: int


class UnsyncedError(Exception):
    """The child does not hold the told trials a delta builds on (it restarted, or dropped the
    study); the sender sends them all."""


class _ChildState:
    """What the child process holds: its ModelCache and each study's told trials so far."""

    def __init__(self) -> None:
        self.cache = ModelCache(fit_process=True)  # its refits in a process of their own
        self.told: OrderedDict[StudyKey, list[Told]] = OrderedDict()
        # A process that multiprocessing started joins its own children when it ends, before
        # any atexit handler runs: the fitting process must have stopped by then, or both wait
        # for ever. Finalizers of priority >= 0 run before that join, by decreasing priority;
        # this one before the queues' own (10), which would cut the stop signal off.
        multiprocessing.util.Finalize(None, self.cache.close, args=(True,), exitpriority=100)

    def data(self, view: StudyView, delta: TrialDelta) -> TrialData:
        """Gives the study's TrialData: the told trials held, extended by the delta's."""
        held = [] if delta.base == 0 else self.told.get(view.key)
        if held is None or (
            delta.base and (len(held) != delta.base or held[-1][0] != delta.base_key)
        ):
            raise UnsyncedError(f"the model process lacks study {view.id}'s told trials")
        held.extend(delta.told)
        self.told[view.key] = held
        self.told.move_to_end(view.key)
        while len(self.told) > MAX_CACHED_STUDIES:
            self.told.popitem(last=False)
        return TrialData(told=tuple(held), pending=delta.pending, max_trial_id=delta.max_trial_id)


_child: _ChildState | None = None


def _child_state() -> _ChildState:
    global _child
    if _child is None:
        _child = _ChildState()
    return _child


def _run_in_child(work: Work[T], view: StudyView, delta: TrialDelta) -> T:
    """Runs `work` in the child process on its cache, with the study's trials brought up to
    date by `delta`."""
    state = _child_state()
    return work(state.cache, view, state.data(view, delta))


def _warm_child() -> None:
    _child_state().cache.warm()


def _suggest_batch(k: int, cache: ModelCache, view: StudyView, data: TrialData) -> list[Suggested]:
    return cache.suggest_batch(view, data, k)


def _predict(
    X: list[list[float]], cache: ModelCache, view: StudyView, data: TrialData
) -> Predictions:
    return cache.predict(view, data, X)


def _hyperparameters(cache: ModelCache, view: StudyView, data: TrialData) -> Fitted:
    return cache.hyperparameters(view, data)


def _recommend(cache: ModelCache, view: StudyView, data: TrialData) -> Recommended:
    return cache.recommend(view, data)


class ChildProcessModels:
    """The ModelBackend in a child process (spawned; uvicorn's threads make forking unsafe),
    started on first use and again after it died."""

    def __init__(self) -> None:
        self._pool = LazyExecutor(partial(spawned_worker, watch_parent))
        # Per study, the told keys the child holds (as far as this process knows).
        self._sent: dict[StudyKey, list[ToldKey]] = {}
        self._guard = threading.Lock()

    def _delta(self, view: StudyView, data: TrialData, order: list[ToldKey]) -> TrialDelta:
        with self._guard:
            sent = self._sent.get(view.key)
        base = 0 if sent is None or order[: len(sent)] != sent else len(sent)
        return TrialDelta(
            base=base,
            base_key=order[base - 1] if base else None,
            told=data.told[base:],
            pending=data.pending,
            max_trial_id=data.max_trial_id,
        )

    def _call(self, work: Work[T], view: StudyView, data: TrialData) -> T:
        """Gives work(child's cache, view, data), sending the child only what it lacks."""
        order = data.order()
        delta = self._delta(view, data, order)
        with self._guard:
            self._sent.pop(view.key, None)  # until the child has answered
        restarted = False
        while True:
            pool = self._pool.get()
            try:
                answer = pool.submit(_run_in_child, work, view, delta).result()
            except UnsyncedError:
                delta = self._delta(view, data, [])  # everything
                continue
            except BrokenProcessPool:
                # The child died (killed, out of memory): start a new one, which is sent every
                # trial, and try once more.
                self._pool.discard(pool)
                with self._guard:
                    self._sent.clear()
                if restarted:
                    raise
                restarted, delta = True, self._delta(view, data, [])
                continue
            with self._guard:
                self._sent[view.key] = order
            return answer

    def warm(self) -> None:
        """Starts the model process and loads the optimizer there."""
        self._pool.get().submit(_warm_child).result()

    def suggest_batch(self, view: StudyView, data: TrialData, k: int) -> list[Suggested]:
        return self._call(partial(_suggest_batch, k), view, data)

    def predict(self, view: StudyView, data: TrialData, X: list[list[float]]) -> Predictions:
        return self._call(partial(_predict, X), view, data)

    def hyperparameters(self, view: StudyView, data: TrialData) -> Fitted:
        return self._call(_hyperparameters, view, data)

    def recommend(self, view: StudyView, data: TrialData) -> Recommended:
        return self._call(_recommend, view, data)

    def close(self) -> None:
        """Stops the child process, if one was started, and waits until it has: it stops its
        fitting process first, so neither leaves anything behind."""
        self._pool.close(wait=True)


class ModelRunner:
    """Gives suggestions, predictions and hyperparameters from a ModelBackend, one call per
    study at a time, the hyperparameters from memory while the told trials are unchanged."""

    def __init__(self, backend: ModelBackend) -> None:
        self.backend = backend
        self._locks: dict[int, threading.Lock] = {}
        self._guard = threading.Lock()
        # The last final hyperparameters given per study, with the told sequence they belong to.
        self._hyper: dict[StudyKey, tuple[list[ToldKey], Fitted]] = {}

    @classmethod
    def make(cls, in_child_process: bool = True) -> ModelRunner:
        """Gives a runner on a child process's models, or on this process's."""
        return cls(ChildProcessModels() if in_child_process else ModelCache())

    def lock(self, study_id: int) -> threading.Lock:
        """Gives the lock that serialises the study's optimizer work in this process."""
        with self._guard:
            return self._locks.setdefault(study_id, threading.Lock())

    def warm(self) -> None:
        """Starts the model process (if one is used) and loads the optimizer there."""
        self.backend.warm()

    def suggest_batch(self, view: StudyView, data: TrialData, k: int) -> list[Suggested]:
        """Gives the study's next k trials for `data` (k = 1: the suggestion); call it holding
        `lock(view.id)`."""
        return self.backend.suggest_batch(view, data, k)

    def predict(self, view: StudyView, data: TrialData, X: list[list[float]]) -> Predictions:
        """Gives μ, σ and merit at the points X."""
        with self.lock(view.id):
            return self.backend.predict(view, data, X)

    def recommend(self, view: StudyView, data: TrialData) -> Recommended:
        """Gives the told trial of the best posterior mean."""
        with self.lock(view.id):
            return self.backend.recommend(view, data)

    def hyperparameters(self, view: StudyView, data: TrialData) -> Fitted:
        """Gives the model's hyperparameters for `data`'s told trials.

        They depend on the told trials only (not on pending ones), so while those are unchanged
        they come from memory without waiting for an ask that holds the study's lock.
        """
        order = data.order()
        with self._guard:
            memo = self._hyper.get(view.key)
        if memo is not None and memo[0] == order:
            return memo[1]
        with self.lock(view.id):
            fitted = self.backend.hyperparameters(view, data)
        if fitted.final:  # else a background fit will change them for the same trials
            with self._guard:
                self._hyper[view.key] = (order, fitted)
                while len(self._hyper) > MAX_CACHED_STUDIES:
                    self._hyper.pop(next(iter(self._hyper)))
        return fitted

    def close(self) -> None:
        """Stops the backend's processes and threads (the server's requests are done by then,
        so a model process is idle or finishing one computation)."""
        self.backend.close()
