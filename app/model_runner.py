"""Where the Gaussian-process work runs: in a child process by default, so that the server's
threads answering tells and reads never wait for the GIL behind a mode search.

The child holds the ModelCache (one optimizer per study, kept up to date); the server sends it
the study and its trials and gets plain numbers back. Per-study locks stay in the server
process: they serialise its asks, and the child runs one request at a time anyway.
"""

from __future__ import annotations

import multiprocessing
import multiprocessing.util
import os
import signal
import threading
import time
from collections.abc import Callable
from concurrent.futures.process import BrokenProcessPool
from datetime import datetime
from functools import partial
from typing import Any, TypeVar

from app.model_cache import (
    LazyExecutor,
    ModelCache,
    StudyView,
    Suggested,
    TrialData,
    spawned_worker,
)

T = TypeVar("T")
_child_cache: ModelCache | None = None
# How often the model process checks that its server still runs (seconds).
PARENT_CHECK_S = 1.0


def watch_parent(parent_pid: int) -> None:
    """Makes this (child) process end with its parent, and only through it.

    A thread ends the process once the parent is gone: a server killed with SIGKILL cannot stop
    its pool, and the pool's child keeps the queue's pipe open itself, so without this it would
    live on as an orphan. SIGINT and SIGTERM are ignored: Ctrl-C or `kill` on the process group
    reach the child too, which died of them at once, before its parent's orderly shutdown
    could stop it (and the fitting process below it, whose semaphores were then left for the
    resource tracker to warn about).
    """
    signal.signal(signal.SIGINT, signal.SIG_IGN)
    signal.signal(signal.SIGTERM, signal.SIG_IGN)

    def watch() -> None:
        while os.getppid() == parent_pid:
            time.sleep(PARENT_CHECK_S)
        os._exit(0)

    threading.Thread(target=watch, name="merit-parent-watch", daemon=True).start()


def _in_child(method: str, *args: Any) -> Any:
    """Runs a ModelCache method in the child process, on the child's own cache."""
    global _child_cache
    if _child_cache is None:
        _child_cache = ModelCache(fit_process=True)  # its refits in a process of their own
        # A process that multiprocessing started joins its own children when it ends, before
        # any atexit handler runs: the fitting process must have stopped by then, or both wait
        # for ever. Finalizers of priority >= 0 run before that join, by decreasing priority;
        # this one before the queues' own (10), which would cut the stop signal off.
        multiprocessing.util.Finalize(None, _child_cache.close, args=(True,), exitpriority=100)
    return getattr(_child_cache, method)(*args)


class ModelRunner:
    """Gives suggestions, predictions and hyperparameters, computed in a child process or here."""

    def __init__(self, in_child_process: bool = True) -> None:
        self._in_child = in_child_process
        self._local = ModelCache()
        self._pool = LazyExecutor(partial(spawned_worker, watch_parent))
        self._locks: dict[int, threading.Lock] = {}
        self._guard = threading.Lock()
        # The last hyperparameters given per study, with the told sequence they belong to.
        self._hyper: dict[tuple[int, datetime], tuple[list[tuple[datetime, int]], Any]] = {}

    def lock(self, study_id: int) -> threading.Lock:
        """Gives the lock that serialises the study's optimizer work in this process."""
        with self._guard:
            return self._locks.setdefault(study_id, threading.Lock())

    def _run(self, method: str, *args: Any) -> Any:
        if not self._in_child:
            call: Callable[..., Any] = getattr(self._local, method)
            return call(*args)
        for attempt in range(2):
            pool = self._pool.get()  # a spawned child: uvicorn's threads make forking unsafe
            try:
                return pool.submit(_in_child, method, *args).result()
            except BrokenProcessPool:
                # The child died (killed, out of memory): start a new one, whose cache rebuilds
                # from the trials passed in, and try once more.
                self._pool.discard(pool)
                if attempt == 1:
                    raise
        raise AssertionError("unreachable")

    def warm(self) -> None:
        """Starts the model process (if one is used) and loads the optimizer there."""
        self._run("warm")

    def suggest_batch(self, view: StudyView, data: TrialData, k: int) -> list[Suggested]:
        """Gives the study's next k trials for `data` (k = 1: the suggestion); call it holding
        `lock(view.id)`."""
        suggested: list[Suggested] = self._run("suggest_batch", view, data, k)
        return suggested

    def predict(
        self, view: StudyView, data: TrialData, X: list[list[float]]
    ) -> tuple[list[float], list[float], list[float]]:
        """Gives μ, σ and merit at the points X."""
        with self.lock(view.id):
            answer: tuple[list[float], list[float], list[float]] = self._run(
                "predict", view, data, X
            )
        return answer

    def hyperparameters(self, view: StudyView, data: TrialData) -> dict[str, Any]:
        """Gives the model's hyperparameters for `data`'s told trials.

        They depend on the told trials only (not on pending ones), so while those are unchanged
        they come from memory without waiting for an ask that holds the study's lock.
        """
        key = (view.id, view.created_at)
        order = [told_key for told_key, _, _ in data.told]
        with self._guard:
            memo = self._hyper.get(key)
        if memo is not None and memo[0] == order:
            return dict(memo[1])
        with self.lock(view.id):
            hyper: dict[str, Any] = self._run("hyperparameters", view, data)
        if hyper.pop("final"):  # else a background fit will change them for the same trials
            with self._guard:
                self._hyper[key] = (order, hyper)
                while len(self._hyper) > 64:
                    self._hyper.pop(next(iter(self._hyper)))
        return dict(hyper)

    def close(self) -> None:
        """Stops the child process, if one was started, and waits until it has: it stops its
        fitting process first, so neither leaves anything behind (the server's requests are
        done by then, so the child is idle or finishing one computation). Also stops the local
        cache's fitting thread."""
        self._local.close()
        self._pool.close(wait=True)
