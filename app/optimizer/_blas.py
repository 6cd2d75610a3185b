"""The cap of the BLAS threads while an optimizer computes: an object, not module state.

The matrices here are small: on a busy machine BLAS threads mostly spin, and a 200 × 200
Cholesky measured 0.4 ms with one thread against 8-90 ms with two under load.
"""

from __future__ import annotations

import contextlib
import threading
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


class BlasThreads:
    """Caps the BLAS threads at ``threads`` inside `limit()` (None: leaves BLAS alone).

    Owns the threadpoolctl controller it limits through, made on first use (after scipy
    loaded its BLAS) under a lock, so one instance may be shared by the optimizers of a
    process and used from several threads. A copy sent to another process (a pickled fit
    job) makes its own controller there. Without threadpoolctl, `limit()` does nothing.
    """

    def __init__(self, threads: int | None = 1) -> None:
        self.threads = check_blas_threads(threads)
        self._controller: Any = None
        self._lock = threading.Lock()

    def __reduce__(self) -> tuple[type[BlasThreads], tuple[int | None]]:
        return type(self), (self.threads,)

    def __repr__(self) -> str:
        return f"BlasThreads({self.threads!r})"

    def limit(self) -> contextlib.AbstractContextManager[Any]:
        """Gives a context inside which BLAS runs on at most `threads` threads."""
        if self.threads is None:
            return contextlib.nullcontext()
        with self._lock:
            if self._controller is None:
                try:
                    from threadpoolctl import ThreadpoolController
                except ImportError:
                    return contextlib.nullcontext()
                self._controller = ThreadpoolController()
            controller = self._controller
        limited: contextlib.AbstractContextManager[Any] = controller.limit(
            limits=self.threads, user_api="blas"
        )
        return limited
