"""The dashboard's only way to the data: the REST API over HTTP, through `app.client`
(docs/INTERFACES.md), its answers typed by the client's models.

A fast-failing connect and a single immediate retry: the page polls about once a second, so a
server that does not answer is reported as unreachable at once and simply asked again on the
next poll; an answer that takes longer than the timeout is a 504, slow rather than unreachable.

A study's trials are read whole once, then only what may have changed (`…/trials?after=N`):
at 10,000 trials the whole list is 5 MB and 1–2 s of the server's time, the change a few
trials (docs/rest-api.md, "Following a study").
"""

from __future__ import annotations

from datetime import datetime

from pydantic import TypeAdapter

from app.client import MeritClient
from app.client.models import Trial

# Connecting fails fast when the server is down; an answer may take long on a big study (the
# model's refit), and that is slow, not unreachable.
CONNECT_TIMEOUT_S = 2.0
_TRIALS = TypeAdapter(list[Trial])
# States a trial may still leave: the server lists them in every `after` answer.
_UNSETTLED = frozenset({"pending", "expired"})


def connect(url: str, token: str | None = None, timeout: float = 30.0) -> MeritClient:
    """Gives the dashboard's client of the server at `url`.

    Once more at once after a connection error: uvicorn closes connections idle for 5 s and the
    pool only learns it on the next use. A server that is really down fails again at once.
    """
    return MeritClient(
        url,
        token=token,
        timeout=timeout,
        retries=1,
        backoff=0.0,
        connect_timeout=CONNECT_TIMEOUT_S,
        retry_timeouts=False,
    )


class TrialLog:
    """One study's trials as last read, in number order, brought up to date by reading only
    the trials that may have changed since."""

    def __init__(self, study: str, created_at: datetime | None = None) -> None:
        self.study = study
        self.created_at = created_at  # the study's, to tell a study re-created under its name
        self.trials: tuple[Trial, ...] = ()
        self.version = 0  # one more each time a trial came or changed
        self.complete = 0  # how many of them are complete: each never changes again
        self._by_number: dict[int, Trial] = {}
        self._read = False

    def update(self, client: MeritClient) -> bool:
        """Read what changed since the last update (everything the first time); give whether
        anything did."""
        if not self._read:
            changed = self._merge(_TRIALS.validate_python(client.trials(self.study)))
            self._read = True
            return changed
        pending = [n for n, t in self._by_number.items() if t.state == "pending"]
        after = min(pending) - 1 if pending else max(self._by_number, default=-1)
        answer = _TRIALS.validate_python(client.trials(self.study, after=after))
        listed = {t.number for t in answer}
        # Held as expired, at or below `after`, and not listed: told or failed since.
        settled = [
            n
            for n, t in self._by_number.items()
            if n <= after and t.state in _UNSETTLED and n not in listed
        ]
        changed = self._merge(answer)
        if settled:
            changed |= self._merge(
                _TRIALS.validate_python(client.trials(self.study, after=min(settled) - 1))
            )
        return changed

    def _merge(self, answer: list[Trial]) -> bool:
        """Take the trials read; give whether any was new or changed."""
        fresh = [t for t in answer if self._by_number.get(t.number) != t]
        if not fresh:
            return False
        for trial in fresh:
            self._by_number[trial.number] = trial
        self.trials = tuple(self._by_number[n] for n in sorted(self._by_number))
        self.complete = sum(1 for t in self.trials if t.state == "complete")
        self.version += 1
        return True
