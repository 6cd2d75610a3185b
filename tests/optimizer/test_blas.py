"""The BLAS cap: one per process, held while any optimizer computes, in any thread."""

from __future__ import annotations

import threading

import numpy as np
import pytest

threadpoolctl = pytest.importorskip("threadpoolctl")

from app.optimizer import BlasThreads, Optimizer  # noqa: E402


def _blas_threads() -> set[int]:
    return {
        info["num_threads"]
        for info in threadpoolctl.threadpool_info()
        if info["user_api"] == "blas"
    }


def _overlap(first_cap: BlasThreads, second_cap: BlasThreads) -> list[set[int]]:
    """The BLAS counts a computation in a worker thread sees when it enters while the main
    thread computes, and goes on after the main thread has left."""
    entered, main_left, seen = threading.Event(), threading.Event(), []

    def background_fit() -> None:
        with second_cap.limit():
            seen.append(_blas_threads())
            entered.set()
            assert main_left.wait(30)
            seen.append(_blas_threads())

    worker = threading.Thread(target=background_fit)
    with first_cap.limit():  # an ask in the main thread
        worker.start()
        assert entered.wait(30)
    main_left.set()
    worker.join(30)
    return seen


def test_a_computation_leaving_does_not_lift_the_cap_from_one_still_running() -> None:
    before = _blas_threads()
    if not before or max(before) < 2:
        pytest.skip(f"BLAS runs on {before or 'no'} threads here: a cap of 1 changes nothing")
    shared = BlasThreads(1)
    assert _overlap(shared, shared) == [{1}, {1}]  # a server's optimizers share one cap
    assert _blas_threads() == before  # the last to leave restored the count
    assert _overlap(BlasThreads(1), BlasThreads(1)) == [{1}, {1}]  # two caps of one process
    assert _blas_threads() == before


def test_a_fit_in_a_background_thread_is_capped_like_one_in_the_main_thread() -> None:
    X = np.random.default_rng(5).random((30, 3))

    def hyperparameters() -> dict[str, object]:
        opt = Optimizer([(0.0, 1.0)] * 3, seed=5)
        for x in X:
            opt.tell(x, float(np.sin(4 * x).sum()))
        return opt.hyperparameters

    with BlasThreads(1).limit():  # the main thread holds a cap first, as a server's ask would
        pass
    background: list[dict[str, object]] = []
    worker = threading.Thread(target=lambda: background.append(hyperparameters()))
    worker.start()
    worker.join(60)
    assert background == [hyperparameters()]
