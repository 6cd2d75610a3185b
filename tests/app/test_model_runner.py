"""The model process: sent only the told trials it lacks, it answers as the in-process cache."""

from __future__ import annotations

import os
import signal
from collections import OrderedDict
from collections.abc import Iterator
from datetime import datetime
from typing import Any

import numpy as np
import pytest

from app.model_backend import StudyView, ToldKey, TrialData
from app.model_cache import ModelCache
from app.model_runner import ChildProcessModels, TrialDelta, UnsyncedError, _ChildState

VIEW = StudyView(
    id=1,
    created_at=datetime(2026, 1, 1),
    names=("a", "b"),
    bounds=((0.0, 1.0),) * 2,
    settings={"amplitude": 1.0, "noise": 0.1, "widths": 0.3},
    initial_points=None,
    seed=2,
)


def _data(n: int, pending: int = 0) -> TrialData:
    X = np.random.default_rng(3).random((n + pending, 2))
    told = tuple(
        ((datetime(2026, 1, 1), i + 1), tuple(map(float, x)), float(np.cos(3 * x).sum()))
        for i, x in enumerate(X[:n])
    )
    points = tuple(tuple(map(float, x)) for x in X[n:])
    return TrialData(told=told, pending=points, max_trial_id=n + pending)


@pytest.fixture
def child() -> Iterator[ChildProcessModels]:
    models = ChildProcessModels()
    yield models
    models.close()


def test_the_child_is_sent_only_new_trials_and_answers_as_the_cache(
    child: ChildProcessModels,
) -> None:
    local = ModelCache(background_fits=False)
    sent: list[TrialDelta] = []
    delta = child._delta

    def recording(slot: Any, view: StudyView, data: TrialData, order: list[ToldKey]) -> TrialDelta:
        sent.append(delta(slot, view, data, order))
        return sent[-1]

    child._delta = recording  # type: ignore[method-assign]
    for n in (6, 9, 12):
        data = _data(n, pending=1)
        theirs = child.suggest_batch(VIEW, data, 2)
        assert theirs == local.suggest_batch(VIEW, data, 2)
        assert child.predict(VIEW, data, [[0.5, 0.5]]) == local.predict(VIEW, data, [[0.5, 0.5]])
    # The first call sends every told trial; each later one only those told since.
    assert [(d.base, len(d.told)) for d in sent[::2]] == [(0, 6), (6, 3), (9, 3)]
    assert [(d.base, len(d.told)) for d in sent[1::2]] == [(6, 0), (9, 0), (12, 0)]


def test_a_changed_told_order_or_a_new_child_sends_everything_again(
    child: ChildProcessModels,
) -> None:
    data = _data(8)
    first = child.suggest_batch(VIEW, data, 1)
    reordered = TrialData(told=data.told[1:] + data.told[:1], pending=(), max_trial_id=8)
    home = child._slots[child._home[VIEW.key]]  # the process that holds the study
    assert child._delta(home, VIEW, reordered, reordered.order()).base == 0
    pid = home.pool.get().submit(os.getpid).result()
    os.kill(pid, signal.SIGKILL)  # the child dies: the next call starts one and resends all
    assert child.suggest_batch(VIEW, data, 1) == first


def test_a_delta_on_trials_the_child_lacks_is_refused() -> None:
    state = _ChildState.__new__(_ChildState)  # no cache: only the told trials are kept
    state.told = OrderedDict()
    data = _data(4)
    delta = TrialDelta(
        base=2, base_key=data.told[1][0], told=data.told[2:], pending=(), max_trial_id=4
    )
    with pytest.raises(UnsyncedError):
        state.data(VIEW, delta)
    full = TrialDelta(base=0, base_key=None, told=data.told[:2], pending=(), max_trial_id=2)
    assert state.data(VIEW, full).told == data.told[:2]
    assert state.data(VIEW, delta).told == data.told


def _pid_after(seconds: float, cache: ModelCache, view: StudyView, data: TrialData) -> int:
    """A model call that keeps its process busy for `seconds`, giving the process's id."""
    import time

    time.sleep(seconds)
    return os.getpid()


def test_a_study_whose_home_is_busy_is_served_by_another_process(
    child: ChildProcessModels,
) -> None:
    import threading
    import time
    from dataclasses import replace
    from functools import partial

    other = replace(VIEW, id=VIEW.id + 1)
    data = _data(4)
    child.warm()
    slow: list[int] = []
    # The first study keeps its process busy for 5 s (as costly settings would) ...
    worker = threading.Thread(
        target=lambda: slow.append(child._call(partial(_pid_after, 5.0), VIEW, data))
    )
    worker.start()
    time.sleep(0.5)
    # ... while the other study's calls are answered at once, by the other process.
    started = time.monotonic()
    fast = child._call(partial(_pid_after, 0.0), other, data)
    assert time.monotonic() - started < 3.0
    assert child.suggest_batch(other, data, 1)
    worker.join()
    assert slow and slow[0] != fast
    # Once idle, each study stays in its own process (its optimizer kept there).
    assert child._call(partial(_pid_after, 0.0), VIEW, data) == slow[0]
    assert child._call(partial(_pid_after, 0.0), other, data) == fast


def _blas_threads_of(cache: ModelCache, view: StudyView, data: TrialData) -> int | None:
    return cache.optimizer(view, data)._blas.threads


def test_the_servers_blas_threads_reach_the_optimizers_in_the_model_process() -> None:
    models = ChildProcessModels(processes=1, blas_threads=3)
    try:
        assert models._call(_blas_threads_of, VIEW, _data(4)) == 3
    finally:
        models.close()
