"""Leader/follower batching: requests that arrive while a batch is being served wait, and the
first of them to get the lock serves every one that waited, in one batch.

The asks of one study use it (one snapshot and one mode search for k queued asks), and so do
the tells (one transaction, one fsync, for every tell that waited: group commit).
"""

from __future__ import annotations

import threading
from collections.abc import Callable, Sequence
from concurrent.futures import Future
from dataclasses import dataclass, field
from typing import Generic, TypeVar

Request = TypeVar("Request")
Answer = TypeVar("Answer")
# Serves a batch: one answer per request, in order, or the exception that request raises.
Serve = Callable[[list[Request]], Sequence[Answer | Exception]]


@dataclass
class Coalescer(Generic[Request, Answer]):
    """Serves requests in batches, at most `max_batch` at a time (None: all that wait), each
    batch while holding `lock` (which others may hold too, to keep batches out)."""

    serve: Serve[Request, Answer]
    lock: threading.Lock = field(default_factory=threading.Lock)
    max_batch: int | None = None
    _guard: threading.Lock = field(default_factory=threading.Lock, init=False, repr=False)
    _waiting: list[tuple[Request, Future[Answer]]] = field(
        default_factory=list, init=False, repr=False
    )

    def waiting(self) -> int:
        """Gives how many requests wait for a batch."""
        with self._guard:
            return len(self._waiting)

    def __call__(self, request: Request) -> Answer:
        """Gives the request's answer, from whichever batch served it (this caller's or one
        before); raises what serving it raised."""
        mine: Future[Answer] = Future()
        with self._guard:
            self._waiting.append((request, mine))
        with self.lock:
            if not mine.done():
                with self._guard:
                    end = len(self._waiting) if self.max_batch is None else self.max_batch
                    batch = self._waiting[:end]
                    del self._waiting[:end]
                self._answer(batch)
        return mine.result()

    def _answer(self, batch: list[tuple[Request, Future[Answer]]]) -> None:
        """Serves the batch and answers each of its requests; if serving fails, every one."""
        try:
            answers = self.serve([request for request, _ in batch])
        except BaseException as error:
            for _, future in batch:
                future.set_exception(error)
            if not isinstance(error, Exception):
                raise
            return
        for (_, future), answer in zip(batch, answers, strict=True):
            if isinstance(answer, Exception):
                future.set_exception(answer)
            else:
                future.set_result(answer)
