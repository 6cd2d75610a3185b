"""`merit dashboard`: a viser page that polls the REST API about once a second.

Each browser tab gets a page of its own (its handles created once, when it connects), so what
one viewer picks is its own; dashboard/access.py decides who may connect. One polling thread
owns every update of the pages: it brings the trials of each study viewed up to date (once,
however many tabs show it; after the first read only what changed, source.TrialLog), computes
the views (pure functions in views.py and geometry.py) and assigns them to each tab's handles,
grouped in ``server.atomic()``, when the trials, the model or the tab's choices changed. What
costs the server a model — the study with its hyperparameters, the slice's and the contour's
predictions, about a second each at 1000 trials — is re-read by a second thread, at most every
MODEL_EVERY_S, so the page keeps its one-second pace on a big study; a third has the
matplotlib images (parallel coordinates, contour, dashboard/plots.py) drawn in the painter's
process and a fourth moves the replays. GUI callbacks run in viser's thread pool and only wake
the poller; state shared between threads sits behind one lock.
"""

from __future__ import annotations

import argparse
import contextlib
import math
import signal
import threading
import time
from collections.abc import Callable, Sequence
from dataclasses import dataclass, field
from datetime import datetime
from typing import Any

import numpy as np
import viser
import viser.uplot as uplot
from pydantic import TypeAdapter

from app.client import MeritAPIError, MeritClient, ServerUnreachableError
from app.client.models import Prediction, Recommendation, Study, Trial, Value
from dashboard import geometry, plots, views
from dashboard.access import Gate, gated, view_of
from dashboard.page import (
    EXPLAIN_CONFIDENCE,
    EXPLAIN_CONTOUR,
    EXPLAIN_IMPORTANCE,
    EXPLAIN_PARALLEL,
    EXPLAIN_RETURN,
    EXPLAIN_SHIFT,
    EXPLAIN_SLICE,
    NO_STUDY,
    NOTHING_YET,
    SLICE_SERIES,
    Page,
    build_page,
    slice_scales,
)
from dashboard.replay import Replay, Replayer, pick_trial, replay_task
from dashboard.scene import Scene
from dashboard.source import TrialLog, connect

_EMPTY = np.zeros(0)
NO_NUMERIC = "(no numeric parameter)"  # the slice's selector on a study of choices only
NO_PAIR = "(fewer than two parameters)"  # the contour's selectors then
# With many trials every model answer costs the server a refit (about a second at 1000 trials),
# so what only changes slowly is asked for less often than the once-a-second poll.
LIST_EVERY_S = 5.0  # the study list, for the selectors
HISTORY = 1000  # timings kept, for `merit`'s benchmark of the page
MODEL_EVERY_S = 3.0  # the study's model and the slice; counts and best come from the trials
# An image is drawn again for new trials no sooner than this, nor than twice its last drawing
# took (10,000 lines of parallel coordinates take about 3 s), so its process leaves the
# server and the poller their cores.
REDRAW_EVERY_S = 1.0
REDRAW_FACTOR = 2.0
PLAY_FPS = 20.0  # frames a playing replay is redrawn per second of wall time
PLAY_SPEED = 0.5  # simulated seconds per wall second: a 1.5 s episode plays in 3 s
PLAY_HOLD_S = 1.0  # a replay rests this long (simulated) on its last frame before it loops
_STUDIES = TypeAdapter(list[Study])
_NO_TRIALS = TrialLog("")  # what a viewer without a study is shown
_PREDICTIONS = TypeAdapter(list[Prediction])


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
    points: list[dict[str, Value]]
    predictions: list[Prediction]
    made_at: float  # time.monotonic()


@dataclass(frozen=True)
class _ContourPrediction:
    """The server's predictions on a contour's grid (views.contour_points), row by row."""

    study: Study  # as read with its model: the incumbent the others are held at
    x: np.ndarray  # (gx,)
    y: np.ndarray  # (gy,)
    predictions: list[Prediction]  # gy·gx
    made_at: float  # time.monotonic()


@dataclass(frozen=True)
class _StudyRead:
    """A study as last read with its model (and the point to deploy), and how many complete
    trials it had then."""

    study: Study
    recommendation: Recommendation | None
    read_at: float  # time.monotonic()
    complete: int


@dataclass(frozen=True)
class _Image:
    """An image drawn by the plot thread: what it was drawn from (a digest), its pixels (None
    when drawing failed), when and in how long."""

    source: str
    pixels: np.ndarray | None
    drawn_at: float  # time.monotonic()
    spent: float  # s

    def due(self, now: float) -> bool:
        """Whether it may be drawn again for newer trials."""
        return now - self.drawn_at >= max(REDRAW_EVERY_S, REDRAW_FACTOR * self.spent)


@dataclass
class _Shared:
    """State read by the poller and written by callbacks (guarded by Dashboard._lock)."""

    names: list[str] | None = None  # the study list, as last read
    created: dict[str, datetime | None] = field(default_factory=dict)  # by name, from the list
    listed_at: float = -math.inf
    logs: dict[str, TrialLog] = field(default_factory=dict)  # the viewed studies' trials
    studies: dict[str, _StudyRead] = field(default_factory=dict)  # the viewed ones, with model
    slices: dict[tuple[str, str], _SlicePrediction] = field(default_factory=dict)
    wanted: set[tuple[str, str, int]] = field(default_factory=set)  # (study, parameter, complete)
    # The contours' predictions by (study, x, y), and those the model thread is to make.
    contours: dict[tuple[str, str, str], _ContourPrediction] = field(default_factory=dict)
    wanted_contours: set[tuple[str, str, str]] = field(default_factory=set)
    # Images drawn by the plot thread, by ("parallel", study) or ("contour", study, x, y), and
    # the ones to draw, the newest ask per image.
    images: dict[tuple[str, ...], _Image] = field(default_factory=dict)
    jobs: dict[tuple[str, ...], tuple[str, Callable[[], np.ndarray]]] = field(default_factory=dict)
    history: list[Timing] = field(default_factory=list)
    model_reads: list[float] = field(default_factory=list)  # seconds per model read


@dataclass(eq=False)
class Viewer:
    """One browser tab: its own page and scene, so that its choices (study, slice parameter)
    are its own; or, for tests and benchmarks without a browser, the server's page, which every
    tab sees (`Dashboard.add_server_viewer`)."""

    key: int | str  # viser's client id, or "server"
    page: Page
    scene: Scene
    preferred_study: str | None = None  # asked for in the page's address (?study=…)
    signature: str | None = None  # of what its page shows now
    table: views.TrialTable | None = None  # the trial table as last drawn, for its download
    table_study: str | None = None
    # The episode replay: which (study, trial id) it shows, and the playhead. The poller loads
    # a replay, the player thread moves it and a viewer's slider scrubs it: one lock for all.
    replay_key: tuple[str, int] | None = None
    playing: bool = True
    play_time: float = 0.0  # simulated seconds
    replay_lock: threading.RLock = field(default_factory=threading.RLock)
    shown: dict[str, int] = field(default_factory=dict)  # id() of the image each handle shows


@dataclass(frozen=True)
class Fetched:
    """What one viewer is shown: its study (with counts and best from the trials), the study's
    trials as last read, and the merit slice; no study yet: None and an empty log."""

    study: Study | None
    log: TrialLog
    merit_slice: views.MeritSlice | None

    @property
    def trials(self) -> tuple[Trial, ...]:
        """Gives the study's trials, in number order."""
        return self.log.trials


def _request_headers(server: viser.ViserServer, client: viser.ClientHandle) -> Any:
    """Gives the headers of a tab's websocket request, None where viser hides them (it does not
    expose them; its websocket server keeps each client's connection)."""
    connections = getattr(getattr(server, "_websock_server", None), "_live_connections", {})
    request = getattr(connections.get(client.client_id), "request", None)
    return getattr(request, "headers", None)


class Dashboard:
    """The live page: a viser server, a page per viewer, and the poller that keeps them current.

    Every browser tab that connects gets a page and a 3D scene of its own (built on its
    `client.gui` and `client.scene`): what one viewer picks changes nothing for another, and the
    server's shared page, which every connection is sent, holds nothing of any study.
    """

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
        self.preferred_study = study
        # With follow, a study created after the page started is shown as soon as it appears.
        self.follow = follow
        self._seen: set[str] | None = None
        self._lock = threading.Lock()
        self._viewers: dict[int | str, Viewer] = {}
        self._shared = _Shared()
        self._wake = threading.Event()
        self._model_wake = threading.Event()
        self._plot_wake = threading.Event()
        self._stop = threading.Event()
        self._threads: list[threading.Thread] = []
        self._replayer = Replayer(on_ready=self._wake.set)
        self._painter = plots.Painter()
        server.gui.set_panel_label("Merit")
        server.on_client_connect(self._connect)
        server.on_client_disconnect(self._disconnect)

    def _connect(self, client: viser.ClientHandle) -> None:
        """Builds the new tab's page and scene, on the study its address asked for."""
        headers = _request_headers(self.server, client)
        view = view_of(headers) if headers is not None else None
        page = build_page(client.gui, self.source.server)
        if view is not None and view.trial is not None:
            # ?trial=N: that trial's episode, by its number in the study.
            page.replay_mode.value = "trial number"  # type: ignore[misc]
            page.replay_number.value = view.trial  # type: ignore[misc]
        scene = Scene(client.scene, lambda: [client.camera])
        self._add(Viewer(client.client_id, page, scene, view.study if view else None))

    def _disconnect(self, client: viser.ClientHandle) -> None:
        with self._lock:
            self._viewers.pop(client.client_id, None)

    def add_server_viewer(self) -> Viewer:
        """Gives a viewer on the server's page, which every tab sees: for tests and benchmarks
        that read the page's handles without a browser."""
        server = self.server

        def cameras() -> list[Any]:
            return [server.initial_camera, *(c.camera for c in server.get_clients().values())]

        page = build_page(server.gui, self.source.server)
        return self._add(Viewer("server", page, Scene(server.scene, cameras)))

    def _add(self, viewer: Viewer) -> Viewer:
        page = viewer.page
        controls = (page.study, page.slice_parameter, page.table_state, page.table_order)
        for control in (*controls, page.contour_x, page.contour_y):
            control.on_update(lambda _event: self._wake.set())
        page.table_page.on_update(lambda _event: self._wake.set())
        page.replay_mode.on_update(lambda _event: self._wake.set())
        page.replay_number.on_update(lambda _event: self._wake.set())

        @page.replay_play.on_click
        def _play(_event: viser.GuiEvent) -> None:
            with viewer.replay_lock:
                viewer.playing = not viewer.playing
                page.replay_play.label = "Pause" if viewer.playing else "Play"

        @page.replay_time.on_update
        def _scrub(event: viser.GuiEvent) -> None:
            # Set by the player thread (no client) or dragged by the viewer, who then holds it.
            with viewer.replay_lock:
                replay = viewer.scene.replay
                if event.client is not None:
                    viewer.playing = False
                    page.replay_play.label = "Play"
                    viewer.play_time = float(page.replay_time.value)
                if replay is not None:
                    index = replay.index(float(page.replay_time.value))
                    if index != viewer.scene.frame:
                        viewer.scene.show_frame(index)
                        page.replay_readout.content = replay.readout(index)

        @page.download.on_click
        def _download(event: viser.GuiEvent) -> None:
            # What the table selects (every page), for the viewer who clicked.
            if event.client is not None and viewer.table is not None:
                name = f"{viewer.table_study or 'trials'}-trials.csv"
                event.client.send_file_download(
                    name, viewer.table.csv.encode(), save_immediately=True
                )

        with self._lock:
            self._viewers[viewer.key] = viewer
        self._wake.set()
        return viewer

    @property
    def viewers(self) -> list[Viewer]:
        """Gives the viewers connected now."""
        with self._lock:
            return list(self._viewers.values())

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
        """Start the threads: the poller, the model reader, the replay player and the plotter."""
        for target, name in (
            (self._loop, "merit-poll"),
            (self._model_loop, "merit-model"),
            (self._play_loop, "merit-play"),
            (self._plot_loop, "merit-plot"),
        ):
            thread = threading.Thread(target=self._run, args=(target,), name=name, daemon=True)
            thread.start()
            self._threads.append(thread)

    def _run(self, loop: Callable[[], None]) -> None:
        """Run one thread's loop. An error once stop() was called ends it quietly: the caller
        may close the client while a read is still under way (at 10,000 trials a model read can
        outlast the wait for the threads), and the read then fails with "client has been
        closed"."""
        try:
            loop()
        except Exception:
            if not self._stop.is_set():
                raise

    def stop(self) -> None:
        """Stop the threads and wait for them, then the replay and the painter processes."""
        self._stop.set()
        self._wake.set()
        self._model_wake.set()
        self._plot_wake.set()
        for thread in self._threads:
            thread.join(timeout=30)
        self._replayer.close()
        self._painter.close()

    def _play_loop(self) -> None:
        """Move every playing replay on by the wall time passed, PLAY_FPS times a second."""
        last = time.monotonic()
        while not self._stop.wait(1.0 / PLAY_FPS):
            now = time.monotonic()
            step, last = PLAY_SPEED * (now - last), now
            for viewer in self.viewers:
                # A tab that closes meanwhile refuses updates to its handles: skip it.
                with viewer.replay_lock, contextlib.suppress(RuntimeError):
                    replay = viewer.scene.replay
                    if replay is None or not viewer.playing:
                        continue
                    viewer.play_time += step
                    if viewer.play_time > replay.duration + PLAY_HOLD_S:
                        viewer.play_time = 0.0
                    shown = min(viewer.play_time, replay.duration)
                    # The slider's callback (_scrub) draws the frame.
                    frame = round(shown / replay.frame_s) * replay.frame_s
                    viewer.page.replay_time.value = frame  # type: ignore[misc]

    def _model_loop(self) -> None:
        """Re-read the models the poller saw new trials for, at most every MODEL_EVERY_S."""
        while not self._stop.is_set():
            self._model_wake.wait()
            self._model_wake.clear()
            with self._lock:
                wanted, self._shared.wanted = self._shared.wanted, set()
                contours, self._shared.wanted_contours = self._shared.wanted_contours, set()
            if not wanted and not contours:
                continue
            for name, parameter, complete in sorted(wanted):
                if self._stop.is_set():
                    return
                # A failure is the poller's to show; the next new trial asks again.
                with contextlib.suppress(ServerUnreachableError, MeritAPIError):
                    self._read_model(name, parameter, complete)
            # Only the contours a viewer still shows: one may have picked another pair since.
            shown = {
                (str(v.page.study.value), str(v.page.contour_x.value), str(v.page.contour_y.value))
                for v in self.viewers
            }
            for name, x, y in sorted(contours & shown):
                if self._stop.is_set():
                    return
                with contextlib.suppress(ServerUnreachableError, MeritAPIError, ValueError):
                    self._read_contour(name, x, y)
            self._wake.set()
            self._stop.wait(MODEL_EVERY_S)

    def _read_contour(self, name: str, x: str, y: str) -> None:
        """Predict the contour of (x, y) on its grid, in one request, through the best trial of
        the study as last read with its model."""
        with self._lock:
            read = self._shared.studies.get(name)
            made = self._shared.contours.get((name, x, y))
        if read is None or read.study.model is None:
            return
        if made is not None and made.made_at >= read.read_at:
            return  # asked again by a poll while it was being predicted: it is fresh
        xs, ys, points = views.contour_points(read.study, x, y)
        predictions = _PREDICTIONS.validate_python(self.source.predict(name, points))
        made = _ContourPrediction(read.study, xs, ys, predictions, time.monotonic())
        with self._lock:
            self._shared.contours[(name, x, y)] = made

    def _plot_loop(self) -> None:
        """Draw the images asked for (matplotlib takes seconds for thousands of trials, in the
        painter's process), newest ask first, so the poller never waits for one."""
        while not self._stop.is_set():
            self._plot_wake.wait()
            self._plot_wake.clear()
            while not self._stop.is_set():
                with self._lock:
                    if not self._shared.jobs:
                        break
                    key, (source, draw) = self._shared.jobs.popitem()
                image: np.ndarray | None
                start = time.monotonic()
                try:
                    image = draw()
                except Exception as error:  # a plot must not stop the page
                    if self._stop.is_set():
                        return
                    print(f"dashboard: could not draw {key}: {error!r}", flush=True)
                    image = None
                drawn = _Image(source, image, time.monotonic(), time.monotonic() - start)
                with self._lock:
                    self._shared.images[key] = drawn
                self._wake.set()

    def _loop(self) -> None:
        """Refresh every interval (from one start to the next: a refresh that took long is
        followed at once), or at once when a control changes."""
        while not self._stop.is_set():
            start = time.monotonic()
            self.refresh()
            self._wake.wait(max(0.0, self.interval - (time.monotonic() - start)))
            self._wake.clear()

    def refresh(self) -> Timing:
        """Read the server once for the studies viewed and bring every viewer's page up to
        date; give how long it took."""
        timing = Timing()
        viewers = self.viewers
        start = time.perf_counter()
        try:
            fetched = self._fetch(viewers)
        except ServerUnreachableError:
            self._status(
                viewers,
                f"**server unreachable** at {self.source.server}: retrying every "
                f"{self.interval:g} s (is `merit serve` running?)",
            )
            return timing
        except MeritAPIError as error:
            self._status(viewers, f"**server error** from {self.source.server}: {error}")
            return timing
        timing.fetch = time.perf_counter() - start
        start = time.perf_counter()
        for viewer, shown in fetched:
            timing.changed |= self._render(viewer, shown)
            timing.trials = max(timing.trials, len(shown.trials))
            with contextlib.suppress(RuntimeError):  # a tab that closed meanwhile
                self._update_plots(viewer, shown)
            with contextlib.suppress(RuntimeError):  # a tab that closed meanwhile
                self._update_replay(viewer, shown.study, shown.trials)
        timing.render = time.perf_counter() - start
        with self._lock:
            self._shared.history = [*self._shared.history[-(HISTORY - 1) :], timing]
        return timing

    @staticmethod
    def _status(viewers: Sequence[Viewer], text: str) -> None:
        for viewer in viewers:
            viewer.page.status.content = text

    def _choose_study(self, viewer: Viewer, names: list[str]) -> str | None:
        """Give the study a viewer is shown: the one it selected, else the one its address
        asked for, else the dashboard's --study, else the first."""
        current = viewer.page.study.value
        if current in names:
            return str(current)
        for preferred in (viewer.preferred_study, self.preferred_study):
            if preferred in names:
                return preferred
        return names[0] if names else None

    def _study_names(self, viewers: Sequence[Viewer]) -> list[str]:
        """Give the studies' names, re-read every LIST_EVERY_S or when a selection is unknown."""
        now = time.monotonic()
        with self._lock:
            names, listed_at = self._shared.names, self._shared.listed_at
        # A selection not in the list (NO_STUDY included: nothing to show yet) asks again now.
        unknown = names is not None and any(v.page.study.value not in names for v in viewers)
        if names is None or now - listed_at > LIST_EVERY_S or unknown:
            studies = _STUDIES.validate_python(self.source.studies())
            names = [s.name for s in studies]
            with self._lock:
                self._shared.names, self._shared.listed_at = names, now
                self._shared.created = {s.name: s.created_at for s in studies}
        return names

    def _select(self, viewer: Viewer, names: list[str], new: list[str]) -> str | None:
        """Offer the studies in the viewer's selector; give the one it is to show."""
        study = viewer.page.study
        options = tuple(names) if names else (NO_STUDY,)
        if self.follow and new:
            # viser's setter takes `str | ndarray`, which mypy reads as a read-only property.
            study.options = options
            study.value = new[-1]  # type: ignore[misc]
        elif tuple(study.options) != options:
            chosen = self._choose_study(viewer, names)
            study.options = options
            study.value = chosen or NO_STUDY  # type: ignore[misc]
        return self._choose_study(viewer, names)

    def _log(self, name: str) -> TrialLog:
        """Give the study's trials brought up to date: only what changed since the last poll
        is read (all of them the first time, or when the study was made anew under its name)."""
        with self._lock:
            log = self._shared.logs.get(name)
            created = self._shared.created.get(name)
        if log is None or log.created_at != created:
            log = TrialLog(name, created)
        log.update(self.source)
        with self._lock:
            self._shared.logs[name] = log
        return log

    def _fetch(self, viewers: Sequence[Viewer]) -> list[tuple[Viewer, Fetched]]:
        """Give per viewer its study, that study's trials and its merit slice; each study's
        trials are read from the server once, however many viewers show it."""
        names = self._study_names(viewers)
        new = [n for n in names if self._seen is not None and n not in self._seen]
        self._seen = set(names)
        chosen = [(viewer, self._select(viewer, names, new)) for viewer in viewers]
        trials_of = {name: self._log(name) for _, name in chosen if name}
        fetched: list[tuple[Viewer, Fetched]] = []
        for viewer, name in chosen:
            if name is None:
                fetched.append((viewer, Fetched(None, _NO_TRIALS, None)))
                continue
            log = trials_of[name]
            with self._lock:
                cached = self._shared.studies.get(name)
            parameter = self._parameter(viewer, cached.study) if cached else ""
            study = views.with_trials(self._model(name, parameter, log), log.trials)
            parameter = self._parameter(viewer, study)
            merit_slice = self._slice(study, parameter, log.trials)
            fetched.append((viewer, Fetched(study, log, merit_slice)))
        # The contours some viewer shows: (study, x, y).
        pairs = {
            (name, str(viewer.page.contour_x.value), str(viewer.page.contour_y.value))
            for viewer, name in chosen
            if name
        }
        with self._lock:  # forget the studies, slices and images no viewer shows any more
            shared = self._shared
            shared.studies = {n: r for n, r in shared.studies.items() if n in trials_of}
            shared.logs = {n: log for n, log in shared.logs.items() if n in trials_of}
            shared.slices = {k: p for k, p in shared.slices.items() if k[0] in trials_of}
            shared.contours = {k: p for k, p in shared.contours.items() if k in pairs}
            shared.images = {
                k: i
                for k, i in shared.images.items()
                if (k[0] == "parallel" and k[1] in trials_of) or k[1:] in pairs
            }
        return fetched

    @staticmethod
    def _parameter(viewer: Viewer, study: Study) -> str:
        """Give the viewer's slice parameter, after offering the study's parameters in its
        selector."""
        names = views.parameter_names(study) or [NO_NUMERIC]
        selector = viewer.page.slice_parameter
        if tuple(selector.options) != tuple(names):
            selector.options = tuple(names)
            selector.value = names[0]  # type: ignore[misc]
        return str(selector.value)

    def _model(self, name: str, parameter: str, log: TrialLog) -> Study:
        """Give the study with its model: read now when there is none to show, else as cached.

        New trials only ask the model thread to read it again, so this poll is not held up.
        """
        complete = log.complete
        with self._lock:
            cached = self._shared.studies.get(name)
            prediction = self._shared.slices.get((name, parameter))
        if (
            cached is None
            # The first told trial brings the first model: show it without waiting.
            or (complete > 0 and cached.study.model is None)
            or (cached.study.model is not None and prediction is None)
        ):
            self._read_model(name, parameter, complete)
        elif cached.complete != complete:
            with self._lock:
                self._shared.wanted.add((name, parameter, complete))
            self._model_wake.set()
        with self._lock:
            return self._shared.studies[name].study

    def _read_model(self, name: str, parameter: str, complete: int) -> None:
        """Read the study (with its model) and the slice's predictions into the shared state."""
        start = time.perf_counter()
        study = Study.model_validate(self.source.get_study(name))
        recommendation = None
        if study.counts.complete:
            # With noisy returns the best told reward is often a lucky draw: the server's
            # recommendation is the told trial of the best posterior mean.
            with contextlib.suppress(MeritAPIError):
                answer = self.source.recommendation(name)
                recommendation = Recommendation.model_validate(answer)
        numeric = views.parameter_names(study)
        if parameter not in numeric:
            parameter = numeric[0] if numeric else NO_NUMERIC
        prediction = None
        if study.model is not None and numeric:
            points = views.slice_points(study, parameter)
            predictions = _PREDICTIONS.validate_python(self.source.predict(name, points))
            prediction = _SlicePrediction((name, parameter), points, predictions, time.monotonic())
        with self._lock:
            read = _StudyRead(study, recommendation, time.monotonic(), complete)
            self._shared.studies[name] = read
            if prediction is not None:
                self._shared.slices[prediction.ident] = prediction
            spent = time.perf_counter() - start
            self._shared.model_reads = [*self._shared.model_reads[-(HISTORY - 1) :], spent]

    def _slice(
        self, study: Study, parameter: str, trials: Sequence[Trial]
    ) -> views.MeritSlice | None:
        """Give the merit slice from the last predictions, with the trials as they are now."""
        with self._lock:
            prediction = self._shared.slices.get((study.name, parameter))
        if study.model is None or prediction is None:
            return None  # another parameter was just chosen: drawn once the model is read
        return views.merit_slice(parameter, prediction.points, prediction.predictions, trials)

    def _render(self, viewer: Viewer, shown: Fetched) -> bool:
        """Assign the views to the viewer's handles; give whether anything but the status
        changed."""
        page = viewer.page
        study, trials, merit_slice = shown.study, shown.trials, shown.merit_slice
        stamp = time.strftime("%H:%M:%S")
        page.status.content = f"REST server {self.source.server}: reachable, updated {stamp}"
        name = None if study is None else study.name
        parameter = str(page.slice_parameter.value)
        with self._lock:
            read = self._shared.studies.get(name) if name else None
            prediction = self._shared.slices.get((name, parameter)) if name else None
        # What is shown changes only with the trials (the log's version) or a read of the
        # model, the slice's predictions or the viewer's choices.
        made_at = prediction.made_at if prediction else None
        read_at = read.read_at if read else None
        choice = (page.table_state.value, page.table_order.value, page.table_page.value)
        key = (
            f"{name}|{shown.log.created_at}|{shown.log.version}|{parameter}|{made_at}|{read_at}|"
            f"{merit_slice is None}|{choice}"
        )
        if key == viewer.signature:
            return False
        viewer.signature = key
        with self.server.atomic():
            if study is None:
                page.summary.content = "No study on the server yet: start a worker."
                page.recent.content = "No trials yet."
                page.table_pages.content = ""
                viewer.table = None
                for plot in (page.returns, page.shifts, page.confidence, page.merit_slice):
                    plot.data = tuple(_EMPTY for _ in plot.data)
                for note, text in _notes(page):
                    note.content = f"{text}\n\n{NOTHING_YET}"
                page.importance.content = f"{EXPLAIN_IMPORTANCE}\n\n{NOTHING_YET}"
                page.legend.content = ""
                return True
            recommendation = read.recommendation if read is not None else None
            page.summary.content = views.summary_markdown(study, trials, recommendation)
            returns = views.return_series(study, trials)
            shifts = views.shift_series(trials)
            confidence = views.confidence_series(trials)
            page.returns.data = returns.as_data()
            page.shifts.data = shifts.as_data()
            page.confidence.data = confidence.as_data()
            page.merit_slice.axes = (
                uplot.Axis(label=_axis_label(study, parameter)),
                uplot.Axis(label="return"),
            )
            if merit_slice is not None:
                page.merit_slice.scales = slice_scales(merit_slice.y_range)
                page.merit_slice.data = merit_slice.as_data()
            else:
                page.merit_slice.data = tuple(_EMPTY for _ in range(SLICE_SERIES))
            # Each plot's sentence, and "nothing yet" while it has nothing to draw.
            empty = (
                len(returns.trial) == 0,
                len(shifts.trial) == 0,
                len(confidence.trial) == 0,
                merit_slice is None,
            )
            for (note, text), nothing in zip(_notes(page), empty, strict=True):
                note.content = f"{text}\n\n{NOTHING_YET}" if nothing else text
            page.importance.content = views.importance_markdown(study, EXPLAIN_IMPORTANCE)
            page.legend.content = geometry.color_legend(trials, study.minimize)
            table = views.trial_table(
                study,
                trials,
                str(page.table_state.value),
                str(page.table_order.value),
                int(page.table_page.value),
            )
            viewer.table, viewer.table_study = table, name
            page.recent.content = table.markdown
            page.table_pages.content = (
                f"page {table.page} of {table.pages} · {table.shown} trials shown"
            )
            viewer.scene.update(study, trials)
        return True

    def _image(
        self, key: tuple[str, ...], source: str, draw: Callable[[], np.ndarray]
    ) -> _Image | None:
        """Give the image `key` as last drawn (None when there is none yet), and ask the plot
        thread to draw it again when it was drawn from anything but `source` (for newer trials,
        once it is due)."""
        with self._lock:
            drawn = self._shared.images.get(key)
            if drawn is None or (drawn.source != source and drawn.due(time.monotonic())):
                self._shared.jobs[key] = (source, draw)
                self._plot_wake.set()
        return drawn

    @staticmethod
    def _show_image(viewer: Viewer, name: str, handle: Any, image: np.ndarray | None) -> None:
        """Put `image` in the handle (sent to the browser only when it is another one)."""
        if handle.visible != (image is not None):
            handle.visible = image is not None
        if image is not None and viewer.shown.get(name) != id(image):
            handle.image = image
            viewer.shown[name] = id(image)

    @staticmethod
    def _contour_pair(viewer: Viewer, study: Study) -> tuple[str, str] | None:
        """Give the viewer's two contour parameters (the first two until it picks others),
        after offering the study's parameters, choices included; None without two of them."""
        names = views.contour_names(study)
        page = viewer.page
        options = tuple(names) if len(names) >= 2 else (NO_PAIR,)
        for index, selector in enumerate((page.contour_x, page.contour_y)):
            if tuple(selector.options) != options:
                selector.options = options
                selector.value = options[min(index, len(options) - 1)]  # type: ignore[misc]
        if len(names) < 2:
            return None
        return str(page.contour_x.value), str(page.contour_y.value)

    def _update_plots(self, viewer: Viewer, shown: Fetched) -> None:
        """Show the viewer the parallel-coordinates plot and its contour, drawn by the plot
        thread (the last drawn meanwhile), or say what is missing."""
        page = viewer.page
        study, trials = shown.study, shown.trials
        if study is None:
            self._show_image(viewer, "parallel", page.parallel, None)
            self._show_image(viewer, "contour", page.contour, None)
            _write(page.parallel_note, f"{EXPLAIN_PARALLEL}\n\n{NOTHING_YET}")
            _write(page.contour_note, f"{EXPLAIN_CONTOUR}\n\n{NOTHING_YET}")
            return
        name = study.name
        minimize = study.minimize
        # Drawn from the complete trials only, which never change once complete: their count
        # (in this log, made anew with a study of the same name) says which ones they are.
        told = f"{shown.log.created_at}|{shown.log.complete}"
        paint = self._painter.draw
        parallel = self._image(
            ("parallel", name),
            told,
            lambda: paint(
                plots.parallel_image, views.parallel_coordinates(study, trials), minimize
            ),
        )
        self._show_image(viewer, "parallel", page.parallel, parallel.pixels if parallel else None)
        _write(
            page.parallel_note,
            EXPLAIN_PARALLEL if shown.log.complete else f"{EXPLAIN_PARALLEL}\n\n{NOTHING_YET}",
        )
        pair = self._contour_pair(viewer, study)
        image: np.ndarray | None = None
        if pair is None:
            note = "*This study has fewer than two parameters: no contour to draw.*"
        elif pair[0] == pair[1]:
            note = "*Choose two different parameters.*"
        elif study.model is None:
            note = NOTHING_YET
        else:
            x, y = pair
            with self._lock:
                made = self._shared.contours.get((name, x, y))
                read = self._shared.studies.get(name)
                if made is None or (read is not None and made.made_at < read.read_at):
                    self._shared.wanted_contours.add((name, x, y))
                    self._model_wake.set()
            note = f"*Predicting μ and the merit on a {views.CONTOUR_SIZE}² grid…*"
            if made is not None:
                drawn = self._image(
                    ("contour", name, x, y),
                    f"{made.made_at}|{told}",
                    lambda: paint(
                        plots.contour_image,
                        views.contour(made.study, made.x, made.y, x, y, made.predictions, trials),
                    ),
                )
                if drawn is not None:
                    image, note = drawn.pixels, ""
        self._show_image(viewer, "contour", page.contour, image)
        _write(page.contour_note, f"{EXPLAIN_CONTOUR}\n\n{note}" if note else EXPLAIN_CONTOUR)

    def _update_replay(self, viewer: Viewer, study: Study | None, trials: Sequence[Trial]) -> None:
        """Show the viewer the episode of the trial it asks for (simulated in the background
        the first time; the previous replay stays meanwhile), or say why there is none."""
        page = viewer.page
        task = replay_task(study) if study is not None else None
        controls = (page.replay_mode, page.replay_number, page.replay_play, page.replay_time)
        for control in controls:
            control.visible = task is not None
        page.replay_number.visible = task is not None and page.replay_mode.value == "trial number"
        if study is None or task is None:
            page.replay_note.content = (
                "No study yet."
                if study is None
                else "No replay for this study: only the worker's own tasks (pd, pd-log, "
                "grasp) can be re-simulated. The 3-D view shows its trials over its three most "
                "important parameters, coloured by return."
            )
            self._load_replay(viewer, None, None)
            return
        name = study.name
        shown = viewer.scene.replay
        if shown is not None and shown.study != name:
            self._load_replay(viewer, None, None)  # another study's episode: not while this loads
        mode = str(page.replay_mode.value)
        trial = pick_trial(study, trials, mode, int(page.replay_number.value))
        if trial is None or trial.state != "complete":
            if trial is None and mode == "trial number":
                note = f"This study has no trial {int(page.replay_number.value)}."
            elif trial is None:
                note = "Nothing to replay yet: the first told trial's episode will play here."
            else:
                note = (
                    f"Trial {trial.number} is {trial.state}: only a told "
                    "(complete) trial's episode is replayed."
                )
            page.replay_note.content = note
            self._load_replay(viewer, None, None)
            return
        key = (name, trial.id)
        if viewer.replay_key == key:
            return
        result = self._replayer.get(task, name, trial)
        if result is None:
            page.replay_note.content = f"Simulating trial {trial.number}'s episode in MuJoCo…"
            return
        if isinstance(result, str):
            page.replay_note.content = f"No replay of trial {trial.number}: {result}"
            self._load_replay(viewer, None, key)
            return
        page.replay_note.content = result.caption()
        self._load_replay(viewer, result, key)

    @staticmethod
    def _load_replay(viewer: Viewer, replay: Replay | None, key: tuple[str, int] | None) -> None:
        """Put `replay` in the viewer's scene from its first frame (None: the static view)."""
        with viewer.replay_lock:
            if replay is None and viewer.scene.replay is None:
                viewer.replay_key = key
                return
            viewer.replay_key = key
            viewer.play_time = 0.0
            page = viewer.page
            viewer.scene.show_replay(replay)
            if replay is None:
                page.replay_readout.content = ""
                return
            page.replay_time.max = max(replay.duration, replay.frame_s)
            page.replay_time.step = replay.frame_s
            page.replay_time.value = 0.0  # type: ignore[misc]
            page.replay_readout.content = replay.readout(0)


def _write(note: viser.GuiMarkdownHandle, text: str) -> None:
    """Set a note's text, sent to the browser only when it changes (every poll calls it)."""
    if note.content != text:
        note.content = text


def _axis_label(study: Study, name: str) -> str:
    """Gives the slice's x label: the parameter's name, and its scale when it is not linear."""
    log = any(p.name == name and p.log for p in study.parameters)
    return f"{name} (log scale)" if log else name


def _notes(page: Page) -> list[tuple[viser.GuiMarkdownHandle, str]]:
    """Gives each plot's explaining note with its sentence."""
    return [
        (page.returns_note, EXPLAIN_RETURN),
        (page.shifts_note, EXPLAIN_SHIFT),
        (page.confidence_note, EXPLAIN_CONFIDENCE),
        (page.slice_note, EXPLAIN_SLICE),
    ]


def _raise_interrupt(signum: int, frame: Any) -> None:
    """Turn SIGTERM into KeyboardInterrupt so `merit demo` can stop the dashboard cleanly."""
    raise KeyboardInterrupt


def run(args: argparse.Namespace) -> int:
    """Serve the dashboard until Ctrl-C or SIGTERM; give the exit status."""
    source = connect(args.server, token=args.token)
    # The page asks its viewers for the server's token, and serves only its own origin.
    with gated(Gate(args.token)):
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
