"""When an optimizer's hyperparameters are fitted, and where: the fit schedule, one object.

The schedule wants a fit on the first n told trials for n = N after every tell up to
DENSE_FIT_UNTIL told trials, then each time N has grown by ``refit_growth`` (none before
``fit_start``; one only, on ``fit_start`` trials, when ``refit_growth`` is None). A wanted fit is
computed inside the optimizer's next suggestion, unless the schedule is ``deferred`` (a server's)
and an earlier fit exists: then the model keeps the newest installed fit, and `job` gives the
wanted one to compute elsewhere (a thread, another process) and `install` to store it. Fits are
looked up and stored by their inputs in the schedule's `FitCache`, which several schedules may
share (a server's model cache gives all its optimizers one).
"""

from __future__ import annotations

import functools
import math
from collections.abc import Callable
from typing import Protocol

from ._blas import BlasThreads
from ._fit import FitCache, Hyperparameters
from ._settings import Settings

# Up to this many told trials a fit runs after every tell; beyond, on the refit_growth schedule.
DENSE_FIT_UNTIL = 32

# (size, work) of a fit: work() computes the fit on the first `size` told trials.
FitJob = tuple[int, Callable[[], Hyperparameters]]


class FitSource(Protocol):
    """What a schedule reads of its optimizer: the settings, the told trials' count, and the
    fit on the first `size` of them as a call on copies of its inputs."""

    settings: Settings

    @property
    def n_told(self) -> int: ...

    def _fit_call(self, size: int) -> functools.partial[Hyperparameters]: ...


def _capped(blas: BlasThreads, call: Callable[[], Hyperparameters]) -> Hyperparameters:
    """Gives call() computed with the BLAS threads capped (a fit job's work, picklable)."""
    with blas.limit():
        return call()


class FitSchedule:
    """The hyperparameter fits of one optimizer: which fit its model uses, which one is due,
    and where a due one is computed (inside suggest, or, ``deferred``, elsewhere).

    Give one to ``Optimizer(fits=...)`` to choose (a server: ``deferred=True`` and a shared
    ``cache``); the optimizer makes its own otherwise (not deferred, its own cache), and holds
    it as ``Optimizer.fits``. One schedule serves one optimizer.
    """

    def __init__(self, *, deferred: bool = False, cache: FitCache | None = None) -> None:
        self.deferred = deferred
        self.cache = FitCache() if cache is None else cache
        self._fits: dict[int, Hyperparameters] = {}
        self._source: FitSource | None = None
        self._blas = BlasThreads(None)

    def bind(self, source: FitSource, blas: BlasThreads) -> None:
        """Makes this the schedule of `source` (its optimizer), whose fit jobs run under
        `blas`; ValueError if it already serves another."""
        if self._source is not None and self._source is not source:
            raise ValueError("this FitSchedule serves another optimizer already: give each its own")
        self._source, self._blas = source, blas

    @property
    def source(self) -> FitSource:
        if self._source is None:
            raise ValueError("this FitSchedule serves no optimizer yet")
        return self._source

    def wanted(self) -> int | None:
        """Gives how many of the first told trials the schedule's fit uses now (None: no fit
        yet, too few trials)."""
        s = self.source.settings
        n = self.source.n_told
        if n < s.fit_start:
            return None
        if s.refit_growth is None:
            return s.fit_start
        if n <= DENSE_FIT_UNTIL:
            return n
        size = DENSE_FIT_UNTIL
        while True:
            nxt = max(size + 1, math.ceil(size * (1.0 + s.refit_growth)))
            if nxt > n:
                return size
            size = nxt

    def fits_anything(self) -> bool:
        """Gives whether any hyperparameter is fitted (the settings fix not all of them)."""
        s = self.source.settings
        return not (s.amplitude is not None and s.noise is not None and s.widths is not None)

    def in_use(self) -> int | None:
        """Gives the size of the fit the model uses: the schedule's, else (deferred) the
        largest installed one below it; None when the hyperparameters are not fitted."""
        size = self.wanted()
        if size is None or not self.fits_anything():
            return None
        if size in self._fits or not self.deferred:
            return size
        return max((k for k in list(self._fits) if k < size), default=None)

    def fitted(self) -> Hyperparameters | None:
        """Gives the fit the model uses, computing the wanted one first unless it is deferred
        and an earlier one exists; None when the hyperparameters are not fitted (yet)."""
        size = self.wanted()
        if size is None or not self.fits_anything():
            return None
        if size not in self._fits:
            used = self.in_use()
            if self.deferred and used is not None:
                return self._fits[used]  # the wanted fit is computed elsewhere (job)
            self._fits[size] = self.source._fit_call(size)()
        return self._fits[size]

    def job(self) -> FitJob | None:
        """Gives (size, work) of the fit the schedule wants and the model lacks, or None.

        ``work()`` computes the fit on the first `size` told trials from copies of them, with
        the BLAS threads capped, so it may run on another thread, or be pickled to another
        process, while the optimizer is told and asked.
        """
        size = self.wanted()
        if size in self._fits or self.in_use() in (None, size):
            return None  # no fit wanted, or the first one (computed inside suggest)
        assert size is not None
        return size, functools.partial(_capped, self._blas, self.source._fit_call(size))

    def install(self, size: int, hyper: Hyperparameters) -> None:
        """Stores a fit that `job` gave the work of; the next model uses it when it is the
        newest installed fit the schedule allows."""
        self._fits[size] = hyper

    def current(self) -> tuple[int, functools.partial[Hyperparameters]] | None:
        """Gives (size, work) of the fit the model uses now, or None when nothing is fitted.

        ``work()`` recomputes that fit (the cache makes it the same answer at no cost); its
        ``args`` are the fit's inputs (the unit-box points and the targets in model units) and
        its ``keywords`` the fit's options, so a diagnostic (`merit bench replay`) can evaluate
        the fit's objective around it without the optimizer's internals.
        """
        size = self.in_use()
        if size is None:
            return None
        return size, self.source._fit_call(size)
