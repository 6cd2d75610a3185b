"""Helper processes of the server: started with spawn, ended with their parent, restarted after
they die. The model process (app.model_runner) and the fitting process (app.model_cache) are
both made here, so neither of those modules needs the other."""

from __future__ import annotations

import multiprocessing
import os
import signal
import threading
import time
from collections.abc import Callable
from concurrent.futures import Executor, ProcessPoolExecutor

# How often a helper process checks that its server still runs (seconds).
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
    when_orphaned(parent_pid, lambda: os._exit(0))


def when_orphaned(parent_pid: int, act: Callable[[], None]) -> None:
    """Calls `act` (in a daemon thread) once this process's parent is no longer `parent_pid`:
    it died, and this process was handed to init."""

    def watch() -> None:
        while os.getppid() == parent_pid:
            time.sleep(PARENT_CHECK_S)
        act()

    threading.Thread(target=watch, name="merit-parent-watch", daemon=True).start()


# How long a server worker whose supervisor died may take to stop in order (seconds).
ORPHAN_STOP_S = 10.0


def stop_with_supervisor(supervisor_pid: int) -> None:
    """Makes this uvicorn worker process stop once its supervisor (`merit serve --workers N`) is
    gone: a SIGTERM to itself, which uvicorn answers by finishing the requests under way and
    running the app's shutdown (which stops the model process), then an exit if that hangs.

    Without it a SIGKILLed supervisor left its workers serving as orphans, holding the port, so
    the next `merit serve` failed with "Address already in use".
    """

    def stop() -> None:
        os.kill(os.getpid(), signal.SIGTERM)
        time.sleep(ORPHAN_STOP_S)
        os._exit(1)

    when_orphaned(supervisor_pid, stop)


def spawned_worker(initializer: Callable[[int], None]) -> ProcessPoolExecutor:
    """Gives a pool of one worker process, started with spawn (forking a process that runs
    threads is unsafe) and initialised with initializer(pid of this, its parent, process)."""
    return ProcessPoolExecutor(
        max_workers=1,
        mp_context=multiprocessing.get_context("spawn"),
        initializer=initializer,
        initargs=(os.getpid(),),
    )


class LazyExecutor:
    """An executor made on first use, and made again after its worker process died.

    A caller that meets BrokenProcessPool (the process was killed, or ran out of memory)
    calls `discard` with the executor it used, so that the next `get` starts another.
    """

    def __init__(self, make: Callable[[], Executor]) -> None:
        self._make = make
        self._executor: Executor | None = None
        self._guard = threading.Lock()

    def get(self) -> Executor:
        """Gives the executor, making it if there is none."""
        with self._guard:
            if self._executor is None:
                self._executor = self._make()
            return self._executor

    def discard(self, executor: Executor) -> None:
        """Drops `executor` if it is still the current one (another caller may have already)."""
        with self._guard:
            if self._executor is executor:
                self._executor = None

    def close(self, wait: bool = False, grace: float | None = None) -> None:
        """Stops the executor, if one was made (`wait`: until it has), cancelling queued work;
        with `grace`, a process pool's workers still busy after that many seconds are killed
        (a mode search may run for minutes under its study's deadline)."""
        with self._guard:
            executor, self._executor = self._executor, None
        if executor is None:
            return
        if grace is None or not isinstance(executor, ProcessPoolExecutor):
            executor.shutdown(wait=wait, cancel_futures=True)
            return
        # The pool's own list of its worker processes: the executor offers no other way to
        # end one in the middle of a task (terminate_workers comes with Python 3.14).
        processes = list(getattr(executor, "_processes", {}).values())
        executor.shutdown(wait=False, cancel_futures=True)
        deadline = time.monotonic() + grace
        for process in processes:
            process.join(max(0.0, deadline - time.monotonic()))
            if process.is_alive():
                process.kill()  # its fitting process sees it gone and ends too (watch_parent)
        if wait:
            executor.shutdown(wait=True)
