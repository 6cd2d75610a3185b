"""The cap of the BLAS threads while an optimizer computes: an object, not module state.

The matrices here are small: on a busy machine BLAS threads mostly spin, and a 200 × 200
Cholesky measured 0.4 ms with one thread against 8-90 ms with two under load.
"""

from __future__ import annotations

import contextlib
import threading
from collections.abc import Iterator
from typing import Any

# The most BLAS threads an optimizer may be given (a server's MERIT_BLAS_THREADS too).
MAX_BLAS_THREADS = 64


def check_blas_threads(threads: Any, what: str = "blas_threads") -> int | None:
    """Gives threads when it is None or an integer 1…MAX_BLAS_THREADS; else ValueError."""
    if threads is None:
        return None
    if (
        isinstance(threads, bool)
        or not isinstance(threads, int)
        or not 1 <= threads <= MAX_BLAS_THREADS
    ):
        raise ValueError(
            f"{what} must be an integer between 1 and {MAX_BLAS_THREADS}, or None (leave BLAS "
            f"alone), got {threads!r}"
        )
    return threads


def _release_control() -> None:
    """Lets any thread set OpenBLAS's count next (threadpoolctl ≥ 3.8 lets only the thread that
    last set it do so, and silently ignores the others; older versions have no such rule)."""
    try:
        from threadpoolctl import OpenBLASController
    except ImportError:
        return
    clear = getattr(OpenBLASController, "clear_controlling_thread", None)
    if clear is not None:
        clear(force=True)


class _ProcessCap:
    """The one BLAS cap of this process, held while any optimizer computes.

    OpenBLAS's thread count belongs to the whole process. A limit entered and left by each
    computation lifted the cap from under another one still running in another thread
    (threadpoolctl restores the count it found), and threadpoolctl 3.8 ignores a limit set by
    any thread but the one that set the last; either way a background fit ran part of its
    algebra on another count of threads, which changes its last bits and its speed. Here the
    first computation to enter sets the cap, later ones join it (a cap of another size joins
    the one in force: a server's optimizers share one), and the last to leave restores the
    count from before. The count is set under this object's lock, and no thread keeps
    threadpoolctl's control of it after.
    """

    def __init__(self) -> None:
        self._lock = threading.Lock()
        self._controller: Any = None
        self._limiter: Any = None
        self._holders = 0

    def _controller_or_none(self) -> Any:
        if self._controller is None:  # made on first use, after scipy has loaded its BLAS
            try:
                from threadpoolctl import ThreadpoolController
            except ImportError:  # without threadpoolctl, BLAS is left alone
                self._controller = False
            else:
                self._controller = ThreadpoolController()
        return self._controller or None

    @contextlib.contextmanager
    def hold(self, threads: int) -> Iterator[None]:
        """A context inside which BLAS runs on `threads` threads, or on the cap in force."""
        with self._lock:
            controller = self._controller_or_none()
            if self._holders == 0 and controller is not None:
                self._limiter = controller.limit(limits=threads, user_api="blas")
                _release_control()
            self._holders += 1
        try:
            yield
        finally:
            with self._lock:
                self._holders -= 1
                if self._holders == 0 and self._limiter is not None:
                    self._limiter.restore_original_limits()
                    _release_control()
                    self._limiter = None


# The process's cap: process state by nature (see _ProcessCap), so kept here, once.
_PROCESS_CAP = _ProcessCap()


class BlasThreads:
    """Caps the BLAS threads at ``threads`` inside `limit()` (None: leaves BLAS alone).

    One instance may be shared by the optimizers of a process and used from several threads;
    the cap itself is the process's (`_ProcessCap`), held while any of them computes, so
    overlapping computations in several threads all run under it. A copy sent to another
    process (a pickled fit job) holds that process's cap there. Without threadpoolctl,
    `limit()` does nothing.
    """

    def __init__(self, threads: int | None = 1) -> None:
        self.threads = check_blas_threads(threads)

    def __reduce__(self) -> tuple[type[BlasThreads], tuple[int | None]]:
        return type(self), (self.threads,)

    def __repr__(self) -> str:
        return f"BlasThreads({self.threads!r})"

    def limit(self) -> contextlib.AbstractContextManager[Any]:
        """Gives a context inside which BLAS runs on at most `threads` threads."""
        if self.threads is None:
            return contextlib.nullcontext()
        return _PROCESS_CAP.hold(self.threads)
