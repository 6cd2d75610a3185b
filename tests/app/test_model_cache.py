"""The server's cache of optimizers: brought up to date per request, refits in the background."""

from __future__ import annotations

import threading
from datetime import datetime
from typing import Any

import numpy as np
import pytest

from app.model_backend import StudyView, TrialData
from app.model_cache import ModelCache
from app.optimizer import Optimizer
from app.optimizer._fit import fit_hyperparameters

VIEW = StudyView(
    id=1,
    created_at=datetime(2026, 1, 1),
    names=("a", "b", "c"),
    bounds=((0.0, 1.0),) * 3,
    settings={},
    initial_points=None,
    seed=5,
)


def _data(X: np.ndarray) -> TrialData:
    told = tuple(
        ((datetime(2026, 1, 1), i + 1), tuple(map(float, x)), float(np.sin(4 * x).sum()))
        for i, x in enumerate(X)
    )
    return TrialData(told=told, pending=(), max_trial_id=len(X))


def _fresh(X: np.ndarray, blas_threads: int = 1) -> Optimizer:
    fresh = Optimizer(list(VIEW.bounds), seed=VIEW.seed, blas_threads=blas_threads)
    for x in X:
        fresh.tell(x, float(np.sin(4 * x).sum()))
    return fresh


def test_an_ask_does_not_wait_for_a_refit_and_the_refit_lands_afterwards(
    monkeypatch: pytest.MonkeyPatch,
) -> None:
    X = np.random.default_rng(5).random((48, 3))
    cache = ModelCache()
    cache.suggest_batch(VIEW, _data(X[:40]), 1)  # the study's first fit: inside the ask
    assert cache.hyperparameters(VIEW, _data(X[:40])).model.fitted_trials == 40
    # Fits from now on wait for the test's word, so an ask that waited for one would hang.
    release = threading.Event()

    def held_fit(*args: Any, **kwargs: Any) -> Any:
        assert release.wait(60), "the test never released the fit"
        return fit_hyperparameters(*args, **kwargs)

    # Every module that calls it by its own name: the defaults fit through the warp's choice
    # (_warp) and the noise prior's (_fit); without these the fit ran free and the test raced it.
    for module in ("_optimizer", "_warp", "_fit"):
        monkeypatch.setattr(f"app.optimizer.{module}.fit_hyperparameters", held_fit)
    # 48 told: the schedule wants the fit of the first 44, which now runs in the background.
    assert len(cache.suggest_batch(VIEW, _data(X), 2)) == 2
    waiting = cache.hyperparameters(VIEW, _data(X))
    assert waiting.model.fitted_trials == 40 and not waiting.final
    release.set()
    cache.wait_for_fits()
    landed = cache.hyperparameters(VIEW, _data(X))
    assert landed.model.fitted_trials == 44 and landed.final
    fitted = ("amplitude", "noise", "widths")  # (widths alone can sit at their cap in both)
    assert [getattr(landed.model, k) for k in fitted] != [getattr(waiting.model, k) for k in fitted]
    # Once it has landed, the model and the next suggestion are a fresh optimizer's.
    fresh = _fresh(X)
    expected = fresh.hyperparameters
    assert list(landed.model.widths.values()) == expected["widths"]
    assert landed.model.amplitude == expected["amplitude"]
    suggestion = cache.suggest_batch(VIEW, _data(X), 1)[0]
    np.testing.assert_array_equal(suggestion.x, fresh.suggest().x)


def test_without_background_fits_every_answer_is_a_fresh_optimizers() -> None:
    X = np.random.default_rng(6).random((45, 3))
    cache = ModelCache(background_fits=False)
    cache.suggest_batch(VIEW, _data(X[:40]), 1)
    got = cache.suggest_batch(VIEW, _data(X), 1)[0]
    np.testing.assert_array_equal(got.x, _fresh(X).suggest().x)
    assert cache.hyperparameters(VIEW, _data(X)).final


def test_the_cache_drops_the_least_recent_studies_beyond_its_memory_budget(
    monkeypatch: pytest.MonkeyPatch,
) -> None:
    from dataclasses import replace

    from app.model_cache import cached_bytes

    X = np.random.default_rng(2).random((30, 3))
    # Room for two studies of 30 trials, not three.
    monkeypatch.setattr("app.model_cache.MAX_CACHED_BYTES", 2 * cached_bytes(30) + 1)
    cache = ModelCache(background_fits=False)
    views = [replace(VIEW, id=k) for k in (1, 2, 3)]
    kept = [cache.optimizer(view, _data(X)) for view in views[:2]]
    assert cache.optimizer(views[0], _data(X)) is kept[0]  # both held, the first used last
    cache.optimizer(views[2], _data(X))
    assert cache.optimizer(views[0], _data(X)) is kept[0]  # the recently used one stays
    assert cache.optimizer(views[1], _data(X)) is not kept[1]  # the other was dropped, rebuilt
    # A single study beyond the budget is still served (and kept while it is the only one).
    monkeypatch.setattr("app.model_cache.MAX_CACHED_BYTES", 1)
    alone = ModelCache(background_fits=False)
    first = alone.optimizer(VIEW, _data(X))
    assert alone.optimizer(VIEW, _data(X)) is first


def test_every_study_shares_the_servers_blas_cap_and_fit_cache() -> None:
    import argparse
    import dataclasses

    from app.model_runner import _ChildState
    from app.serve import server_settings

    X = np.random.default_rng(3).random((6, 3))
    cache = ModelCache(background_fits=False, blas_threads=2)
    one = cache.optimizer(VIEW, _data(X))
    two = cache.optimizer(dataclasses.replace(VIEW, id=2), _data(X))
    assert one._blas is two._blas and one._blas.threads == 2
    assert one.fits.cache is two.fits.cache and one.fits is not two.fits
    # (BLAS on two threads may sum in another order than on one: the same cap, the same bits)
    assert one.hyperparameters == two.hyperparameters == _fresh(X, 2).hyperparameters
    assert _ChildState(3).cache._blas_threads == 3  # a model process's, from the server's
    flags = {"db": "sqlite:///m.db", "token": None, "lease_seconds": None, "model_processes": None}
    args = argparse.Namespace(**flags, blas_threads=4)
    assert server_settings(args).blas_threads == 4
    with pytest.raises(ValueError, match="--blas-threads"):
        server_settings(argparse.Namespace(**flags, blas_threads=0))
