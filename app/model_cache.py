"""The optimizer of each study, kept in memory between requests so asks do not refit from scratch.

An entry is only ever brought up to date, never trusted blindly: each use passes the study's
complete trials and pending points as read from the database. Complete trials are told in the
order they were told to the server (told time, then id) — the optimizer's hyperparameter fits
and its shift depend on that order — so an entry that has seen a prefix of that sequence tells
the rest and replaces its pending set, and any other entry is rebuilt. Either way the optimizer
is in the state a fresh one told the same sequence would be in, with one exception:

Hyperparameter refits run in the background (`background_fits`, the default). A refit on a
few hundred trials takes 0.2-0.5 s, and every ask of the study queued behind it would wait;
instead the asks keep the latest fit until the new one is in (a deferred `FitSchedule`). Only a
study's first fit is computed inside an ask. Once the background fit is installed the model is
again exactly a fresh optimizer's (`model.fitted_trials` says which fit is in use).

In the server's model process (`fit_process`) the fits run in a process of their own at a lower
CPU priority (nice +10): under load they take the time the asks leave idle instead of competing
with them, and never hold the GIL of the process answering asks. Elsewhere (a server without a
model process, as in tests) they run on a thread.
"""

from __future__ import annotations

import contextlib
import logging
import os
import threading
from collections import OrderedDict
from concurrent.futures import Future, ThreadPoolExecutor
from concurrent.futures.process import BrokenProcessPool
from dataclasses import dataclass, field
from datetime import datetime
from functools import partial
from typing import TYPE_CHECKING, cast

import numpy as np

from app.model_backend import Fitted, Recommended, StudyView, Suggested, ToldKey, TrialData
from app.processes import LazyExecutor, spawned_worker, watch_parent
from app.schemas import Model, Prediction, Predictions, SearchState

if TYPE_CHECKING:  # the optimizer is imported where it runs: the model process, not the server
    from app.optimizer import BlasThreads, FitCache, FitSchedule, Optimizer
    from app.optimizer._fit import Hyperparameters

# Studies whose optimizers stay in memory; the least recently used beyond this are dropped.
MAX_CACHED_STUDIES = 64
# And beyond this estimate of their memory: an optimizer on N told trials holds about 8 N² bytes
# (its Cholesky factor; measured with tracemalloc in 8-D: 32.5 MB at N = 2000, 4.1 MB at 500),
# so one process holds, say, five studies of 5,000 trials, or hundreds of small ones.
MAX_CACHED_BYTES = 1 << 30


def cached_bytes(told: int) -> int:
    """Gives the estimated memory of a cached optimizer on `told` trials."""
    return 8 * told * told


# How much lower the fitting process's CPU priority is than its parent's (Unix nice).
FIT_NICENESS = 10
log = logging.getLogger("merit.server")


def _load_fit() -> None:
    """Imports the fit's modules (in the fitting process, ahead of its first fit)."""
    import app.optimizer._fit  # noqa: F401


def _start_fitter(parent_pid: int) -> None:
    """Initialises the fitting process: lower priority, and it ends with its parent."""
    with contextlib.suppress(AttributeError, OSError):  # no nice: the same priority, then
        os.nice(FIT_NICENESS)
    watch_parent(parent_pid)


@dataclass
class _Entry:
    optimizer: Optimizer
    schedule: FitSchedule  # the optimizer's, which this cache made (deferred, shared cache)
    told: list[ToldKey] = field(default_factory=list)  # (told time, id), in order
    # The background fit running: (how many told trials it fits, its result).
    fit: tuple[int, Future[Hyperparameters]] | None = None


def width_labels(view: StudyView) -> list[str]:
    """Gives a name per width of the model: the parameter's, and `name=choice` for each of a
    choice parameter's one-hot coordinates (each choice has its own width)."""
    if view.parameters is None:
        return list(view.names)
    labels = []
    for spec in view.parameters:
        if "choices" in spec:
            labels += [f"{spec['name']}={choice}" for choice in spec["choices"]]
        else:
            labels.append(str(spec["name"]))
    return labels


def build_optimizer(
    view: StudyView, blas: BlasThreads | None = None, fits: FitSchedule | None = None
) -> Optimizer:
    """Gives a fresh optimizer for the study; ValueError if its settings are not acceptable.
    With `blas`, it computes under that cap of the BLAS threads (else one thread); with
    `fits`, on that fit schedule (else one of its own, fitting inside suggest)."""
    from app.optimizer import Optimizer

    initial = None if view.initial_points is None else np.asarray(view.initial_points, float)
    return Optimizer(
        bounds=list(view.bounds) if view.parameters is None else None,
        seed=view.seed,
        settings=dict(view.settings),
        initial_points=initial,
        parameters=None if view.parameters is None else [dict(p) for p in view.parameters],
        direction=view.direction,
        blas_threads=1 if blas is None else blas,
        fits=fits,
    )


class ModelCache:
    """Gives each study's optimizer, brought up to date with the trials passed in: the
    in-process ModelBackend (and, inside the model process, the child's own).

    Not thread-safe: callers serialise the use of one study (ModelRunner's per-study lock).
    """

    def __init__(
        self,
        max_studies: int = MAX_CACHED_STUDIES,
        background_fits: bool = True,
        fit_process: bool = False,
        blas_threads: int | None = 1,
    ) -> None:
        self._max_studies = max_studies
        self._blas_threads = blas_threads
        self._entries: OrderedDict[tuple[int, datetime], _Entry] = OrderedDict()
        self._guard = threading.Lock()
        self._background_fits = background_fits
        self._fit_process = fit_process
        # What every study's optimizer shares, made on first use (the optimizer's modules are
        # imported where it runs): the cap of the BLAS threads, and the fits by their inputs,
        # so a study rebuilt (evicted, or told a different order) costs no second fit of the
        # same trials. A background fit on the thread fills it too; one in the fitting process
        # does not.
        self._shared: tuple[BlasThreads, FitCache] | None = None
        self._fitter = LazyExecutor(
            partial(spawned_worker, _start_fitter)
            if fit_process
            else partial(ThreadPoolExecutor, max_workers=1, thread_name_prefix="merit-fit")
        )

    def optimizer(self, view: StudyView, data: TrialData) -> Optimizer:
        """Gives the study's optimizer with exactly `data`'s told trials and pending points."""
        key = view.key
        with self._guard:
            entry = self._entries.get(key)
            if entry is not None:
                self._entries.move_to_end(key)
        order = data.order()
        if entry is None or order[: len(entry.told)] != entry.told:
            entry = self._new_entry(view)
        self._install_fit(entry)
        for told_key, x, reward in data.told[len(entry.told) :]:
            if reward is None:
                entry.optimizer.fail(np.asarray(x, float))
            else:
                entry.optimizer.tell(np.asarray(x, float), float(reward))
            entry.told.append(told_key)
        pending = np.asarray(data.pending, float).reshape(len(data.pending), len(view.bounds))
        entry.optimizer.set_pending(pending)
        with self._guard:
            self._entries[key] = entry
            self._entries.move_to_end(key)
            while len(self._entries) > 1 and (
                len(self._entries) > self._max_studies
                or sum(cached_bytes(len(e.told)) for e in self._entries.values()) > MAX_CACHED_BYTES
            ):
                self._entries.popitem(last=False)  # the least recently used, never this one
        self._start_fit(entry)
        return entry.optimizer

    def _new_entry(self, view: StudyView) -> _Entry:
        """Gives a fresh entry for the study: its optimizer on a fit schedule of this cache's,
        deferred when the refits run in the background, its fits in the shared cache."""
        from app.optimizer import FitSchedule

        blas, cache = self._shared_by_optimizers()
        schedule = FitSchedule(deferred=self._background_fits, cache=cache)
        return _Entry(build_optimizer(view, blas, schedule), schedule)

    def _shared_by_optimizers(self) -> tuple[BlasThreads, FitCache]:
        """Gives the BLAS cap and the fit cache that every study's optimizer shares."""
        from app.optimizer import BlasThreads, FitCache

        with self._guard:
            if self._shared is None:
                self._shared = (BlasThreads(self._blas_threads), FitCache())
            return self._shared

    def _install_fit(self, entry: _Entry) -> None:
        """Installs the entry's background fit once it is done (a failed one is logged)."""
        if entry.fit is None or not entry.fit[1].done():
            return
        (size, result), entry.fit = entry.fit, None
        try:
            entry.schedule.install(size, result.result())
        except Exception:
            log.exception("a background hyperparameter fit on %d trials failed", size)

    def _start_fit(self, entry: _Entry) -> None:
        """Starts the fit the entry's schedule wants, unless one is running."""
        if entry.fit is not None:
            return
        job = entry.schedule.job()
        if job is None:
            return
        for attempt in range(2):
            fitter = self._fitter.get()
            try:
                entry.fit = (job[0], fitter.submit(job[1]))
                return
            except BrokenProcessPool:  # the fitting process died: start another, once
                self._fitter.discard(fitter)
                if attempt == 1:
                    raise

    def close(self, wait: bool = False) -> None:
        """Stops the fitting process or thread, if one was started (`wait`: until it has)."""
        self._fitter.close(wait)

    def wait_for_fits(self) -> None:
        """Waits for the background fits running now and installs them (tests, shutdown)."""
        with self._guard:
            entries = list(self._entries.values())
        for entry in entries:
            if entry.fit is not None:
                entry.fit[1].exception()
                self._install_fit(entry)

    def suggest_batch(self, view: StudyView, data: TrialData, k: int) -> list[Suggested]:
        """Gives the study's next k trials for `data`, each pending for the next ones (the
        first is the optimizer's suggestion; the state is not changed)."""
        return [
            Suggested.model_validate(s, from_attributes=True)
            for s in self.optimizer(view, data).suggest_batch(k)
        ]

    def warm(self) -> None:
        """Loads the optimizer's modules and runs one small suggestion, so that the first real
        ask does not pay for imports (about a second in a fresh process)."""
        from app.optimizer import Optimizer

        blas, _ = self._shared_by_optimizers()
        optimizer = Optimizer([(0.0, 1.0)] * 2, seed=0, blas_threads=blas)
        for x in ((0.2, 0.3), (0.7, 0.6), (0.4, 0.9)):
            optimizer.tell(np.asarray(x), float(sum(x)))
        optimizer.suggest_batch(2)
        if self._background_fits and self._fit_process:
            # The fitting process too (not waited for: it imports while the first asks run), so
            # the first refit does not wait for its start.
            self._fitter.get().submit(_load_fit)

    def predict(self, view: StudyView, data: TrialData, X: list[list[float]]) -> Predictions:
        """Gives μ, σ and merit at the points X (original units)."""
        posterior = self.optimizer(view, data).predict(np.asarray(X, float))
        assert posterior.noise is not None  # Optimizer.predict fills it
        noise = posterior.noise
        return Predictions(
            predictions=[
                Prediction(mean=float(m), std=float(s), merit=float(u), noise=float(e))
                for m, s, u, e in zip(
                    posterior.mean, posterior.std, posterior.merit, noise, strict=True
                )
            ]
        )

    def recommend(self, view: StudyView, data: TrialData) -> Recommended:
        """Gives the told trial of the best posterior mean; ValueError when none has a reward."""
        best = self.optimizer(view, data).recommend()
        key, x, _ = data.told[best.index]
        return Recommended(
            key=key, x=tuple(float(v) for v in x), mean=best.mean, std=best.std, reward=best.told
        )

    def hyperparameters(self, view: StudyView, data: TrialData) -> Fitted:
        """Gives the model's hyperparameters for `data` (widths per parameter), and whether they
        are the ones the schedule wants (no background fit is due)."""
        optimizer = self.optimizer(view, data)
        hyper = optimizer.model_hyperparameters()
        labels = width_labels(view)
        widths = np.broadcast_to(np.asarray(hyper.widths, float), (len(labels),))
        search, note = optimizer.search_state()
        model = Model(
            amplitude=hyper.amplitude,
            noise=hyper.noise,
            widths={n: float(w) for n, w in zip(labels, widths, strict=True)},
            max_step=hyper.max_step,
            kappa=hyper.kappa,
            merit_at_infinity=hyper.merit_at_infinity,
            fitted_trials=hyper.fitted_trials,
            warped=hyper.warped,
            noise_prior=hyper.noise_prior,
            search=cast(SearchState, search),
            search_note=note,
        )
        return Fitted(model=model, final=optimizer.fits.job() is None)
