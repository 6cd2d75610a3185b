"""Where the Gaussian-process work runs: in a child process by default, so that the server's
threads answering tells and reads never wait for the GIL behind a mode search.

Two `ModelBackend`s: `ModelCache` (app.model_cache) computes in this process;
`ChildProcessModels` sends each call to one of its child processes, each holding a ModelCache of
its own (one optimizer per study, kept up to date), where the study's home is unless another
study keeps that one busy. The child keeps a copy of each study's told trials,
so each call sends only the told trials it has not seen, and every pending point. `ModelRunner`
puts the per-study locks and the memo of hyperparameters in front of either: the locks stay in
the server process, serialising its asks; each child runs one call at a time.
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
from app.settings import DEFAULT_MODEL_PROCESSES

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

    def __init__(self, blas_threads: int | None = 1) -> None:
        # Its refits in a process of their own; every optimizer on `blas_threads` BLAS threads.
        self.cache = ModelCache(fit_process=True, blas_threads=blas_threads)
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


def _start_child(blas_threads: int | None, parent_pid: int) -> None:
    """Initialises a model process: it ends with its parent, and its optimizers compute on
    `blas_threads` BLAS threads (the server's setting)."""
    global _child
    watch_parent(parent_pid)
    _child = _ChildState(blas_threads)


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


# How long a stopping server lets a model process finish the call it is running (seconds):
# then it is killed, since an ask's search may run for up to its study's deadline.
STOP_GRACE_S = 5.0


class _Slot:
    """One model process: its executor, the told keys its child holds per study (as far as
    this process knows), and how many calls it is running."""

    def __init__(self, blas_threads: int | None = 1) -> None:
        self.pool = LazyExecutor(partial(spawned_worker, partial(_start_child, blas_threads)))
        self.sent: dict[StudyKey, list[ToldKey]] = {}
        self.running = 0


class ChildProcessModels:
    """The ModelBackend in child processes (spawned; uvicorn's threads make forking unsafe),
    each started on first use and again after it died.

    Each study has a home process, which keeps its optimizer between calls. A call whose home is
    busy with another study's work moves to an idle process (which is sent all the study's
    trials once and becomes its home), so one study with costly settings holds one process, not
    the server: the others keep answering.
    """

    def __init__(
        self, processes: int = DEFAULT_MODEL_PROCESSES, blas_threads: int | None = 1
    ) -> None:
        if processes < 1:
            raise ValueError(f"at least one model process is needed, got {processes}")
        self._slots = [_Slot(blas_threads) for _ in range(processes)]
        self._home: OrderedDict[StudyKey, int] = OrderedDict()
        self._guard = threading.Lock()

    def _take(self, key: StudyKey) -> _Slot:
        """Gives the process to run the study's call on (counted as running it)."""
        with self._guard:
            home = self._home.get(key)
            if home is None or self._slots[home].running > 0:
                # The idlest process; the home itself when all are as busy.
                least = min(range(len(self._slots)), key=lambda i: self._slots[i].running)
                if home is None or self._slots[least].running < self._slots[home].running:
                    home = least
            self._home[key] = home
            self._home.move_to_end(key)
            while len(self._home) > MAX_CACHED_STUDIES * len(self._slots):
                self._home.popitem(last=False)
            slot = self._slots[home]
            slot.running += 1
            return slot

    def _delta(
        self, slot: _Slot, view: StudyView, data: TrialData, order: list[ToldKey]
    ) -> TrialDelta:
        with self._guard:
            sent = slot.sent.get(view.key)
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
        slot = self._take(view.key)
        try:
            return self._call_on(slot, work, view, data)
        finally:
            with self._guard:
                slot.running -= 1

    def _call_on(self, slot: _Slot, work: Work[T], view: StudyView, data: TrialData) -> T:
        order = data.order()
        delta = self._delta(slot, view, data, order)
        with self._guard:
            slot.sent.pop(view.key, None)  # until the child has answered
        restarted = False
        while True:
            pool = slot.pool.get()
            try:
                answer = pool.submit(_run_in_child, work, view, delta).result()
            except UnsyncedError:
                delta = self._delta(slot, view, data, [])  # everything
                continue
            except BrokenProcessPool:
                # The child died (killed, out of memory): start a new one, which is sent every
                # trial, and try once more.
                slot.pool.discard(pool)
                with self._guard:
                    slot.sent.clear()
                if restarted:
                    raise
                restarted, delta = True, self._delta(slot, view, data, [])
                continue
            with self._guard:
                slot.sent[view.key] = order
            return answer

    def warm(self) -> None:
        """Starts the model processes and loads the optimizer in each."""
        futures = [slot.pool.get().submit(_warm_child) for slot in self._slots]
        for future in futures:
            future.result()

    def suggest_batch(self, view: StudyView, data: TrialData, k: int) -> list[Suggested]:
        return self._call(partial(_suggest_batch, k), view, data)

    def predict(self, view: StudyView, data: TrialData, X: list[list[float]]) -> Predictions:
        return self._call(partial(_predict, X), view, data)

    def hyperparameters(self, view: StudyView, data: TrialData) -> Fitted:
        return self._call(_hyperparameters, view, data)

    def recommend(self, view: StudyView, data: TrialData) -> Recommended:
        return self._call(_recommend, view, data)

    def close(self) -> None:
        """Stops the child processes that were started, and waits until they have: each stops
        its fitting process first, so nothing is left behind."""
        for slot in self._slots:
            slot.pool.close(wait=True, grace=STOP_GRACE_S)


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
    def make(
        cls,
        in_child_process: bool = True,
        processes: int = DEFAULT_MODEL_PROCESSES,
        blas_threads: int | None = 1,
    ) -> ModelRunner:
        """Gives a runner on `processes` child processes' models, or on this process's; the
        optimizers compute on `blas_threads` BLAS threads either way."""
        if in_child_process:
            return cls(ChildProcessModels(processes, blas_threads))
        return cls(ModelCache(blas_threads=blas_threads))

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
