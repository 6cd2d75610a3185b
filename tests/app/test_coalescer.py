"""The leader/follower batching that asks and tells share."""

from __future__ import annotations

import threading
import time

import pytest

from app.service.coalescer import Coalescer


def _queued(coalescer: Coalescer[int, int], requests: list[int]) -> list[int | Exception]:
    """Sends the requests at once, queued behind the held lock; gives each one's outcome."""
    outcomes: list[int | Exception] = [0] * len(requests)

    def send(i: int) -> None:
        try:
            outcomes[i] = coalescer(requests[i])
        except Exception as error:
            outcomes[i] = error

    threads = [threading.Thread(target=send, args=(i,)) for i in range(len(requests))]
    with coalescer.lock:  # as if a batch were being served right now
        for thread in threads:
            thread.start()
        deadline = time.monotonic() + 30
        while coalescer.waiting() < len(requests):
            assert time.monotonic() < deadline, "the requests never queued"
            time.sleep(0.01)
    for thread in threads:
        thread.join(30)
    return outcomes


def test_requests_that_wait_are_served_in_batches_of_at_most_max_batch() -> None:
    batches: list[list[int]] = []

    def serve(requests: list[int]) -> list[int | Exception]:
        batches.append(requests)
        return [r if r % 3 else ValueError(f"no {r}") for r in requests]

    outcomes = _queued(Coalescer(serve, max_batch=4), list(range(1, 7)))
    assert sorted(len(b) for b in batches) == [2, 4]
    assert sorted(r for batch in batches for r in batch) == list(range(1, 7))
    assert [o if isinstance(o, int) else str(o) for o in outcomes] == [1, 2, "no 3", 4, 5, "no 6"]


def test_a_batch_that_fails_fails_each_of_its_requests_and_the_next_is_served() -> None:
    calls: list[list[int]] = []

    def serve(requests: list[int]) -> list[int | Exception]:
        calls.append(requests)
        if len(calls) == 1:
            raise RuntimeError("broke")
        return [2 * r for r in requests]

    coalescer: Coalescer[int, int] = Coalescer(serve)
    outcomes = _queued(coalescer, [1, 2, 3])
    assert all(isinstance(o, RuntimeError) for o in outcomes)
    assert coalescer(5) == 10
    with pytest.raises(RuntimeError):
        Coalescer[int, int](lambda _: [RuntimeError("refused")])(1)
