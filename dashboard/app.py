"""`merit dashboard`: a viser page that polls the REST API about once a second.

One polling thread owns every update: it reads the server, computes the views (pure functions
in views.py and geometry.py) and assigns them to handles created once, grouped in
``server.atomic()``. GUI callbacks run in viser's thread pool; they only wake the poller, and
the little state they share with it sits behind a lock.
"""

from __future__ import annotations

import argparse
import hashlib
import json
import math
import signal
import threading
import time
from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field
from typing import Any

import numpy as np
import viser

from dashboard import views
from dashboard.page import NO_STUDY, Page, build_page, slice_scales
from dashboard.scene import Scene
from dashboard.source import ServerError, ServerUnreachableError, Source

_EMPTY = np.zeros(0)
# With many trials every model answer costs the server a refit (about a second at 1000 trials),
# so what only changes slowly is asked for less often than the once-a-second poll.
LIST_EVERY_S = 5.0  # the study list, for the selector (GET /v1/studies carries every model)
SLICE_EVERY_S = 5.0  # the slice's predictions, while trials keep arriving


@dataclass
class Timing:
    """How long the last refresh took, split into reading the server and updating the page."""

    fetch: float = 0.0
    render: float = 0.0
    trials: int = 0
    changed: bool = False


@dataclass(frozen=True)
class _SlicePrediction:
    """The server's predictions along the slice, and for which study state they were made."""

    ident: tuple[str, str]  # (study, parameter)
    detail: str  # complete count, best trial and model they were predicted with
    points: list[dict[str, float]]
    predictions: list[dict[str, Any]]
    made_at: float  # time.monotonic()


@dataclass
class _Shared:
    """State read by the poller and written by callbacks (guarded by Dashboard._lock)."""

    preferred_study: str | None = None
    names: list[str] | None = None  # the study list, as last read
    listed_at: float = -math.inf
    slice: _SlicePrediction | None = None
    signature: str | None = None
    history: list[Timing] = field(default_factory=list)


def _signature(study: Mapping[str, Any], trials: Sequence[Mapping[str, Any]]) -> str:
    """Give a digest of everything shown, so an unchanged study is not re-sent to browsers."""
    digest = hashlib.blake2b(digest_size=16)
    digest.update(json.dumps(study, sort_keys=True, default=str).encode())
    for t in trials:
        digest.update(f"{t.get('id')}|{t.get('state')}|{t.get('reward')}|".encode())
    return digest.hexdigest()


class Dashboard:
    """The live page: a viser server, its handles and the poller that keeps them current."""

    def __init__(
        self,
        server: viser.ViserServer,
        source: Source,
        study: str | None = None,
        interval: float = 1.0,
    ) -> None:
        self.server = server
        self.source = source
        self.interval = interval
        self.page: Page = build_page(server, source.url)
        self.scene = Scene(server)
        self._lock = threading.Lock()
        self._shared = _Shared(preferred_study=study)
        self._wake = threading.Event()
        self._stop = threading.Event()
        self._thread: threading.Thread | None = None
        self.page.study.on_update(lambda _event: self._wake.set())
        self.page.slice_parameter.on_update(lambda _event: self._wake.set())

    @property
    def timings(self) -> list[Timing]:
        """Give the timings of the refreshes so far (the newest last, at most 100)."""
        with self._lock:
            return list(self._shared.history)

    def start(self) -> None:
        """Start the polling thread."""
        self._thread = threading.Thread(target=self._loop, name="merit-dashboard", daemon=True)
        self._thread.start()

    def stop(self) -> None:
        """Stop the polling thread and wait for it."""
        self._stop.set()
        self._wake.set()
        if self._thread is not None:
            self._thread.join(timeout=10)

    def _loop(self) -> None:
        """Refresh, then sleep until the interval passes or a control changes."""
        while not self._stop.is_set():
            self.refresh()
            self._wake.wait(self.interval)
            self._wake.clear()

    def refresh(self) -> Timing:
        """Read the server once and bring the page up to date; give how long it took."""
        timing = Timing()
        start = time.perf_counter()
        try:
            fetched = self._fetch()
        except ServerUnreachableError:
            self.page.status.content = (
                f"**server unreachable** at {self.source.url}: retrying every "
                f"{self.interval:g} s (is `merit serve` running?)"
            )
            return timing
        except ServerError as error:
            self.page.status.content = f"**server error** from {self.source.url}: {error}"
            return timing
        timing.fetch = time.perf_counter() - start
        start = time.perf_counter()
        timing.changed = self._render(*fetched)
        timing.render = time.perf_counter() - start
        timing.trials = len(fetched[1])
        with self._lock:
            self._shared.history = [*self._shared.history[-99:], timing]
        return timing

    def _choose_study(self, names: list[str]) -> str | None:
        """Give the study to show: the selected one, else the preferred, else the first."""
        current = self.page.study.value
        with self._lock:
            preferred = self._shared.preferred_study
        if current in names:
            return str(current)
        if preferred in names:
            return preferred
        return names[0] if names else None

    def _study_names(self) -> list[str]:
        """Give the studies' names, re-read every LIST_EVERY_S or when the selection is unknown."""
        now = time.monotonic()
        with self._lock:
            names, listed_at = self._shared.names, self._shared.listed_at
        if names is None or now - listed_at > LIST_EVERY_S or self.page.study.value not in names:
            names = [str(s["name"]) for s in self.source.studies()]
            with self._lock:
                self._shared.names, self._shared.listed_at = names, now
        return names

    def _fetch(self) -> tuple[Mapping[str, Any] | None, list[dict[str, Any]], Any]:
        """Give the chosen study, its trials and the merit slice, read from the server."""
        names = self._study_names()
        options = tuple(names) if names else (NO_STUDY,)
        if tuple(self.page.study.options) != options:
            chosen = self._choose_study(names)
            self.page.study.options = options
            # viser's setter takes `str | ndarray`, which mypy reads as a read-only property.
            self.page.study.value = chosen or NO_STUDY  # type: ignore[misc]
        name = self._choose_study(names)
        if name is None:
            return None, [], None
        study = self.source.study(name)
        trials = self.source.trials(name)
        return study, trials, self._slice(study, trials)

    def _slice(
        self, study: Mapping[str, Any], trials: Sequence[Mapping[str, Any]]
    ) -> views.MeritSlice | None:
        """Give the merit slice; predictions are re-asked at most every SLICE_EVERY_S.

        A new study or parameter is predicted at once; new trials of the same study wait until
        the last prediction is SLICE_EVERY_S old. The trials drawn on the slice are always new.
        """
        names = views.parameter_names(study)
        if tuple(self.page.slice_parameter.options) != tuple(names):
            self.page.slice_parameter.options = tuple(names)
            self.page.slice_parameter.value = names[0]  # type: ignore[misc]
        parameter = str(self.page.slice_parameter.value)
        if not study.get("model") or parameter not in names:
            return None
        ident = (str(study["name"]), parameter)
        complete = sum(1 for t in trials if t.get("state") == "complete")
        best = (study.get("best") or {}).get("id")
        detail = json.dumps([complete, best, study.get("model")], sort_keys=True)
        now = time.monotonic()
        with self._lock:
            cached = self._shared.slice
        fresh = (
            cached is not None
            and cached.ident == ident
            and (cached.detail == detail or now - cached.made_at < SLICE_EVERY_S)
        )
        if not fresh:
            points = views.slice_points(study, parameter)
            predictions = self.source.predict(ident[0], points)
            cached = _SlicePrediction(ident, detail, points, predictions, now)
            with self._lock:
                self._shared.slice = cached
        assert cached is not None
        return views.merit_slice(parameter, cached.points, cached.predictions, trials)

    def _render(
        self,
        study: Mapping[str, Any] | None,
        trials: Sequence[Mapping[str, Any]],
        merit_slice: views.MeritSlice | None,
    ) -> bool:
        """Assign the views to the handles; give whether anything but the status changed."""
        page = self.page
        stamp = time.strftime("%H:%M:%S")
        page.status.content = f"REST server {self.source.url}: reachable, updated {stamp}"
        signature = None if study is None else _signature(study, trials)
        with self._lock:
            made_at = self._shared.slice.made_at if self._shared.slice else None
        key = f"{signature}|{page.slice_parameter.value}|{made_at}|{merit_slice is None}"
        with self._lock:
            if key == self._shared.signature:
                return False
            self._shared.signature = key
        with self.server.atomic():
            if study is None:
                page.summary.content = "No study on the server yet: start a worker."
                page.recent.content = "No trials yet."
                for plot in (page.returns, page.shifts, page.confidence, page.merit_slice):
                    plot.data = tuple(_EMPTY for _ in plot.data)
                return True
            page.summary.content = views.summary_markdown(study, trials)
            page.returns.data = views.return_series(study, trials).as_data()
            page.shifts.data = views.shift_series(trials).as_data()
            page.confidence.data = views.confidence_series(trials).as_data()
            if merit_slice is not None:
                page.merit_slice.scales = slice_scales(merit_slice.y_range)
                page.merit_slice.data = merit_slice.as_data()
            else:
                page.merit_slice.data = tuple(_EMPTY for _ in range(6))
            page.recent.content = views.recent_table_markdown(trials)
            self.scene.update(study, trials)
        return True


def _raise_interrupt(signum: int, frame: Any) -> None:
    """Turn SIGTERM into KeyboardInterrupt so `merit demo` can stop the dashboard cleanly."""
    raise KeyboardInterrupt


def run(args: argparse.Namespace) -> int:
    """Serve the dashboard until Ctrl-C or SIGTERM; give the exit status."""
    source = Source(args.server, token=args.token)
    server = viser.ViserServer(host=args.host, port=args.port, label="Merit", verbose=False)
    dashboard = Dashboard(server, source, study=args.study, interval=args.interval)
    dashboard.start()
    # viser takes the next free port when the asked one is busy: print the one it got.
    print(f"dashboard at http://{args.host}:{server.get_port()} reading {source.url}", flush=True)
    signal.signal(signal.SIGTERM, _raise_interrupt)
    try:
        while True:
            time.sleep(3600)
    except KeyboardInterrupt:
        pass
    finally:
        dashboard.stop()
        server.stop()
        source.close()
    return 0
