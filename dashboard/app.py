"""`merit dashboard`: a viser page that polls the REST API about once a second.

One polling thread owns every update of the page: it reads the trial list, computes the views
(pure functions in views.py and geometry.py) and assigns them to handles created once, grouped
in ``server.atomic()``. What costs the server a model — the study with its hyperparameters and
the slice's predictions, about a second each at 1000 trials — is re-read by a second thread,
at most every MODEL_EVERY_S, so the page keeps its one-second pace on a big study. GUI callbacks
run in viser's thread pool and only wake the poller; state shared between threads sits behind
one lock.
"""

from __future__ import annotations

import argparse
import contextlib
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

from app.client import MeritAPIError, MeritClient, ServerUnreachableError
from dashboard import views
from dashboard.page import NO_STUDY, Page, build_page, slice_scales
from dashboard.scene import Scene
from dashboard.source import connect

_EMPTY = np.zeros(0)
# With many trials every model answer costs the server a refit (about a second at 1000 trials),
# so what only changes slowly is asked for less often than the once-a-second poll.
LIST_EVERY_S = 5.0  # the study list, for the selector (GET /v1/studies carries every model)
HISTORY = 1000  # timings kept, for `merit`'s benchmark of the page
MODEL_EVERY_S = 3.0  # the study's model and the slice; counts and best come from the trials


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
    points: list[dict[str, float]]
    predictions: list[dict[str, Any]]
    made_at: float  # time.monotonic()


@dataclass
class _Shared:
    """State read by the poller and written by callbacks (guarded by Dashboard._lock)."""

    preferred_study: str | None = None
    names: list[str] | None = None  # the study list, as last read
    listed_at: float = -math.inf
    study: dict[str, Any] | None = None  # the chosen study (with its model), as last read
    study_at: float = -math.inf
    model_complete: int = -1  # complete trials when the study was last read
    slice: _SlicePrediction | None = None
    wanted: tuple[str, str, int] | None = None  # (study, parameter, complete) to read anew
    signature: str | None = None
    history: list[Timing] = field(default_factory=list)
    model_reads: list[float] = field(default_factory=list)  # seconds per model read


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
        source: MeritClient,
        study: str | None = None,
        interval: float = 1.0,
        follow: bool = False,
    ) -> None:
        self.server = server
        self.source = source
        self.interval = interval
        # With follow, a study created after the page started is shown as soon as it appears.
        self.follow = follow
        self._seen: set[str] | None = None
        self.page: Page = build_page(server, source.server)
        self.scene = Scene(server)
        self._lock = threading.Lock()
        self._shared = _Shared(preferred_study=study)
        self._wake = threading.Event()
        self._model_wake = threading.Event()
        self._stop = threading.Event()
        self._threads: list[threading.Thread] = []
        self.page.study.on_update(lambda _event: self._wake.set())
        self.page.slice_parameter.on_update(lambda _event: self._wake.set())

    @property
    def timings(self) -> list[Timing]:
        """Give the timings of the refreshes so far (the newest last, at most HISTORY)."""
        with self._lock:
            return list(self._shared.history)

    @property
    def model_reads(self) -> list[float]:
        """Give the seconds each model read took (the newest last, at most HISTORY)."""
        with self._lock:
            return list(self._shared.model_reads)

    def start(self) -> None:
        """Start the polling thread and the model thread."""
        for target, name in ((self._loop, "merit-poll"), (self._model_loop, "merit-model")):
            thread = threading.Thread(target=target, name=name, daemon=True)
            thread.start()
            self._threads.append(thread)

    def stop(self) -> None:
        """Stop both threads and wait for them."""
        self._stop.set()
        self._wake.set()
        self._model_wake.set()
        for thread in self._threads:
            thread.join(timeout=10)

    def _model_loop(self) -> None:
        """Re-read the model when the poller saw new trials, at most every MODEL_EVERY_S."""
        while not self._stop.is_set():
            self._model_wake.wait()
            self._model_wake.clear()
            with self._lock:
                wanted, self._shared.wanted = self._shared.wanted, None
            if wanted is None:
                continue
            # A failure is the poller's to show; the next new trial asks again.
            with contextlib.suppress(ServerUnreachableError, MeritAPIError):
                self._read_model(*wanted)
            self._wake.set()
            self._stop.wait(MODEL_EVERY_S)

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
                f"**server unreachable** at {self.source.server}: retrying every "
                f"{self.interval:g} s (is `merit serve` running?)"
            )
            return timing
        except MeritAPIError as error:
            self.page.status.content = f"**server error** from {self.source.server}: {error}"
            return timing
        timing.fetch = time.perf_counter() - start
        start = time.perf_counter()
        timing.changed = self._render(*fetched)
        timing.render = time.perf_counter() - start
        timing.trials = len(fetched[1])
        with self._lock:
            self._shared.history = [*self._shared.history[-(HISTORY - 1) :], timing]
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
        new = [n for n in names if self._seen is not None and n not in self._seen]
        self._seen = set(names)
        if self.follow and new:
            # viser's setter takes `str | ndarray`, which mypy reads as a read-only property.
            self.page.study.options = options
            self.page.study.value = new[-1]  # type: ignore[misc]
        elif tuple(self.page.study.options) != options:
            chosen = self._choose_study(names)
            self.page.study.options = options
            # viser's setter takes `str | ndarray`, which mypy reads as a read-only property.
            self.page.study.value = chosen or NO_STUDY  # type: ignore[misc]
        name = self._choose_study(names)
        if name is None:
            return None, [], None
        trials = self.source.trials(name)
        study = views.with_trials(self._model(name, trials), trials)
        return study, trials, self._slice(study, trials)

    def _parameter(self, study: Mapping[str, Any]) -> str:
        """Give the slice's parameter, after offering the study's parameters in its selector."""
        names = views.parameter_names(study)
        if tuple(self.page.slice_parameter.options) != tuple(names):
            self.page.slice_parameter.options = tuple(names)
            self.page.slice_parameter.value = names[0]  # type: ignore[misc]
        return str(self.page.slice_parameter.value)

    def _model(self, name: str, trials: Sequence[Mapping[str, Any]]) -> dict[str, Any]:
        """Give the study with its model: read now when there is none to show, else as cached.

        New trials only ask the model thread to read it again, so this poll is not held up.
        """
        complete = sum(1 for t in trials if t.get("state") == "complete")
        with self._lock:
            cached, seen, prediction = (
                self._shared.study,
                self._shared.model_complete,
                self._shared.slice,
            )
        parameter = self._parameter(cached) if cached and cached.get("name") == name else ""
        missing = (
            cached is None
            or cached.get("name") != name
            # The first told trial brings the first model: show it without waiting.
            or (complete > 0 and not cached.get("model"))
            or (
                bool(cached.get("model"))
                and (prediction is None or prediction.ident != (name, parameter))
            )
        )
        if missing:
            self._read_model(name, parameter, complete)
        elif seen != complete:
            with self._lock:
                self._shared.wanted = (name, parameter, complete)
            self._model_wake.set()
        with self._lock:
            study = self._shared.study
        assert study is not None
        return study

    def _read_model(self, name: str, parameter: str, complete: int) -> None:
        """Read the study (with its model) and the slice's predictions into the shared state."""
        start = time.perf_counter()
        study = self.source.get_study(name)
        if parameter not in views.parameter_names(study):
            parameter = views.parameter_names(study)[0]
        prediction = None
        if study.get("model"):
            points = views.slice_points(study, parameter)
            predictions = self.source.predict(name, points)
            prediction = _SlicePrediction((name, parameter), points, predictions, time.monotonic())
        with self._lock:
            self._shared.study, self._shared.study_at = study, time.monotonic()
            self._shared.model_complete = complete
            if prediction is not None:
                self._shared.slice = prediction
            spent = time.perf_counter() - start
            self._shared.model_reads = [*self._shared.model_reads[-(HISTORY - 1) :], spent]

    def _slice(
        self, study: Mapping[str, Any], trials: Sequence[Mapping[str, Any]]
    ) -> views.MeritSlice | None:
        """Give the merit slice from the last predictions, with the trials as they are now."""
        parameter = self._parameter(study)
        with self._lock:
            prediction = self._shared.slice
        if not study.get("model") or prediction is None:
            return None
        if prediction.ident != (study.get("name"), parameter):
            return None  # another parameter was just chosen: drawn once the model thread read it
        return views.merit_slice(parameter, prediction.points, prediction.predictions, trials)

    def _render(
        self,
        study: Mapping[str, Any] | None,
        trials: Sequence[Mapping[str, Any]],
        merit_slice: views.MeritSlice | None,
    ) -> bool:
        """Assign the views to the handles; give whether anything but the status changed."""
        page = self.page
        stamp = time.strftime("%H:%M:%S")
        page.status.content = f"REST server {self.source.server}: reachable, updated {stamp}"
        signature = None if study is None else _signature(study, trials)
        with self._lock:
            made_at = self._shared.slice.made_at if self._shared.slice else None
            read_at = self._shared.study_at
        key = f"{signature}|{page.slice_parameter.value}|{made_at}|{read_at}|{merit_slice is None}"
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
    source = connect(args.server, token=args.token)
    server = viser.ViserServer(host=args.host, port=args.port, label="Merit", verbose=False)
    dashboard = Dashboard(
        server, source, study=args.study, interval=args.interval, follow=args.follow
    )
    dashboard.start()
    # viser takes the next free port when the asked one is busy: print the one it got.
    print(
        f"dashboard at http://{args.host}:{server.get_port()} reading {source.server}", flush=True
    )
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
