"""Episode replays for the 3-D view: which trial a viewer replays, and its frames from MuJoCo.

A trial's episode is simulated again from its parameters and its seed: the worker tells
`info["episode_seed"]` (`[seed, trial id]`, the stream its episode's noise came from), so the
replay is the told episode, with the same return. A trial told before the worker stored it is
replayed with the worker's default seed 0 (`[0, trial id]`): the same policy, other sensor and
placement noise, so its return may differ a little; the page says which.

The dashboard imports nothing of the worker (pyproject's package contracts), so the frames
come from `python -m sim_worker.replay` in a process of its own, started and waited for by one
thread of a pool: neither viser's event loop nor the poller waits for MuJoCo, and the
simulation does not hold this process's GIL. Replays are kept per (study, trial id).
"""

from __future__ import annotations

import json
import math
import subprocess
import sys
import threading
from collections import OrderedDict
from collections.abc import Callable, Mapping, Sequence
from concurrent.futures import ThreadPoolExecutor
from dataclasses import dataclass
from typing import Any

import numpy as np

from app.client.models import Study, Trial

REPLAY_MODES = ("best", "latest", "trial number")
DEFAULT_SEED = 0  # `merit worker --seed`'s default
GRASP_NAMES = frozenset({"x", "y", "z", "azimuth", "elevation", "roll"})
SIMULATE_TIMEOUT_S = 120.0
CACHED = 32  # replays kept, the least recently asked for dropped first
SHAPES = ("sphere", "capsule", "ellipsoid", "cylinder", "box")


def replay_task(study: Study) -> str | None:
    """Give the worker task that can replay the study's episodes ("pd", "pd-log", "grasp"),
    None for a study of any other robot (its metadata's task, and the task's parameters)."""
    task = (study.metadata or {}).get("task")
    names = {p.name for p in study.parameters}
    if task == "pd" and len(names) == 8 and all(n.startswith(("kp_", "kd_")) for n in names):
        return "pd-log" if any(p.log for p in study.parameters) else "pd"
    if task == "grasp" and names == GRASP_NAMES:
        return "grasp"
    return None


def pick_trial(
    study: Study, trials: Sequence[Trial], mode: str, number: int | None = None
) -> Trial | None:
    """Give the trial to replay: the best complete one (`study.best`, the lowest for a cost),
    the latest told, or the one with the per-study `number`; None when there is none (yet)."""
    if mode == "trial number":
        return next((t for t in trials if t.number == number), None)
    if mode == "latest":
        complete = [t for t in trials if t.told]
        if not complete:
            return None
        return max(complete, key=lambda t: (t.told_at is not None, t.told_at or 0, t.id))
    best = study.best
    return best if best is not None and best.told else None


def episode_seed(trial: Trial) -> tuple[list[int], bool]:
    """Give the seed of a trial's episode and whether the worker stored it (else the default
    seed's stream for the trial, `[0, trial id]`)."""
    stored = (trial.info or {}).get("episode_seed")
    if (
        isinstance(stored, list)
        and stored
        and all(isinstance(s, int) and not isinstance(s, bool) and s >= 0 for s in stored)
    ):
        return [int(s) for s in stored], True
    return [DEFAULT_SEED, trial.id], False


@dataclass(frozen=True)
class Shape:
    """A MuJoCo geom as the scene draws it: `size` is MuJoCo's (a radius, half-lengths)."""

    name: str
    kind: str  # one of SHAPES
    size: tuple[float, float, float]
    color: tuple[int, int, int]
    opacity: float
    moving: bool


@dataclass(frozen=True)
class Replay:
    """One episode's frames: the geoms' poses every `frame_s` of simulated time."""

    study: str
    trial_id: int
    number: int | None
    task: str
    told: float | None  # the return the worker told
    reward: float  # the return of the replayed episode
    seed: tuple[int, ...]
    seeded: bool  # the worker stored the seed: this is the told episode
    reason: str | None  # why the replayed episode failed, if it did (grasp)
    frame_s: float
    shapes: tuple[Shape, ...]
    time: np.ndarray  # (F,) s
    positions: np.ndarray  # (F, G, 3) world frame
    wxyzs: np.ndarray  # (F, G, 4)
    qpos: np.ndarray  # (F, nq)
    qpos_names: tuple[str, ...]

    @property
    def frames(self) -> int:
        """Gives the number of frames."""
        return len(self.time)

    @property
    def duration(self) -> float:
        """Gives the simulated time from the first frame to the last (s)."""
        return float(self.time[-1]) if len(self.time) else 0.0

    def index(self, t: float) -> int:
        """Gives the frame shown at time `t` (s): the last at or before it."""
        i = int(np.searchsorted(self.time, t + 1e-9, side="right")) - 1
        return min(max(i, 0), self.frames - 1)

    def readout(self, i: int) -> str:
        """Gives one line on frame `i`: the time and the joints that matter for the task."""
        q = dict(zip(self.qpos_names, self.qpos[i], strict=True))
        text = f"t = {self.time[i]:.2f} s of {self.duration:.2f} s"
        if self.task.startswith("pd"):
            w = q.get("shoulder.qw", 1.0)
            shoulder = 2.0 * math.acos(max(-1.0, min(1.0, abs(w))))
            text += (
                f" · elbow {q.get('elbow', math.nan):.3f} rad"
                f" · shoulder turned {shoulder:.3f} rad from upright"
            )
        elif self.task == "grasp":
            fingers = [q.get(f"finger{k}_proximal", math.nan) for k in (1, 2, 3)]
            lift = (
                self.positions[i, self._shape("blade"), 2]
                - self.positions[0, self._shape("blade"), 2]
            )
            text += " · fingers " + " / ".join(f"{f:.2f}" for f in fingers) + " rad"
            text += f" · paddle raised {100 * lift:.1f} cm"
        return text

    def _shape(self, name: str) -> int:
        return next((k for k, s in enumerate(self.shapes) if s.name == name), 0)

    def caption(self) -> str:
        """Gives what the replay is: which trial, its returns, its seed."""
        told = "–" if self.told is None else f"{self.told:.3g}"
        text = (
            f"Trial {self.number} re-simulated in MuJoCo: told return {told}, "
            f"replayed {self.reward:.3g}"
        )
        if self.seeded:
            text += f" (seed {list(self.seed)}, the told episode)."
        else:
            text += (
                f" (the worker stored no seed: the default seed {list(self.seed)}, so the noise "
                "and the return may differ from the told episode's)."
            )
        if self.reason:
            text += f" The episode failed: {self.reason}."
        return text


def _rgb(rgba: Sequence[float]) -> tuple[int, int, int]:
    red, green, blue = (round(255 * float(c)) for c in rgba[:3])
    return (red, green, blue)


def parse_replay(answer: Mapping[str, Any], study: str, trial: Trial, seeded: bool) -> Replay:
    """Gives the Replay of `python -m sim_worker.replay`'s JSON answer."""
    shapes = tuple(
        Shape(
            name=str(g["name"]),
            kind=str(g["type"]),
            size=(
                float(g["size"][0]),
                float(g["size"][1]),
                float(g["size"][2]),
            ),
            color=_rgb(g["rgba"]),
            opacity=float(g["rgba"][3]),
            moving=bool(g["moving"]),
        )
        for g in answer["geoms"]
    )
    g = len(shapes)
    return Replay(
        study=study,
        trial_id=trial.id,
        number=trial.number,
        task=str(answer["task"]),
        told=trial.reward if trial.told else None,
        reward=float(answer["reward"]),
        seed=tuple(int(s) for s in answer["seed"]),
        seeded=seeded,
        reason=(answer.get("info") or {}).get("reason"),
        frame_s=float(answer["frame_s"]),
        shapes=shapes,
        time=np.asarray(answer["time"], dtype=float),
        positions=np.asarray(answer["position"], dtype=float).reshape(-1, g, 3),
        wxyzs=np.asarray(answer["wxyz"], dtype=float).reshape(-1, g, 4),
        qpos=np.asarray(answer["qpos"], dtype=float),
        qpos_names=tuple(str(n) for n in answer["qpos_names"]),
    )


def simulate(
    task: str,
    study: str,
    trial: Trial,
    command: Sequence[str] | None = None,
    started: Callable[[subprocess.Popen[str] | None], None] | None = None,
) -> Replay:
    """Gives the replay of `trial`'s episode, simulated by `python -m sim_worker.replay` in a
    process of its own (blocks until it is done; `started` is given the process, then None once
    it ended); RuntimeError with a sentence if it fails."""
    seed, seeded = episode_seed(trial)
    request = json.dumps({"task": task, "params": trial.params, "seed": seed})
    command = list(command or [sys.executable, "-m", "sim_worker.replay"])
    try:
        process = subprocess.Popen(
            command,
            stdin=subprocess.PIPE,
            stdout=subprocess.PIPE,
            stderr=subprocess.PIPE,
            text=True,
        )
    except OSError as error:
        raise RuntimeError(f"the replay's simulation did not start: {error}") from error
    if started is not None:
        started(process)
    try:
        stdout, stderr = process.communicate(request, timeout=SIMULATE_TIMEOUT_S)
    except subprocess.TimeoutExpired as error:
        process.kill()
        process.communicate()
        raise RuntimeError(f"the replay's simulation did not finish: {error}") from error
    finally:
        if started is not None:
            started(None)
    try:
        answer = json.loads(stdout)
    except json.JSONDecodeError:
        answer = None
    if process.returncode != 0 or not isinstance(answer, dict) or "error" in answer:
        if "No module named" in stderr:
            raise RuntimeError(
                "replays need the worker's packages beside the dashboard "
                "(pip install 'merit[worker]': sim_worker and mujoco)"
            )
        detail = answer.get("error") if isinstance(answer, dict) else stderr.strip()[-300:]
        raise RuntimeError(f"the replay's simulation failed: {detail}")
    return parse_replay(answer, study, trial, seeded)


class Replayer:
    """Gives replays from a cache, simulating a missing one in the background (one at a time:
    the machine's cores are the workers' and the server's first) and calling `on_ready` when it
    is done, so the page can show it."""

    def __init__(self, on_ready: Callable[[], None], command: Sequence[str] | None = None) -> None:
        self._on_ready = on_ready
        self._command = command
        self._lock = threading.Lock()
        self._done: OrderedDict[tuple[str, int], Replay | str] = OrderedDict()
        self._running: set[tuple[str, int]] = set()
        self._pool = ThreadPoolExecutor(max_workers=1, thread_name_prefix="merit-replay-sim")
        self._process: subprocess.Popen[str] | None = None  # the simulation running, if any

    def get(self, task: str, study: str, trial: Trial) -> Replay | str | None:
        """Gives the trial's replay, or the sentence why there is none, or None while it is
        being simulated (asked for now if it was not yet)."""
        key = (study, trial.id)
        with self._lock:
            if key in self._done:
                self._done.move_to_end(key)
                return self._done[key]
            if key in self._running:
                return None
            self._running.add(key)
        self._pool.submit(self._run, key, task, study, trial)
        return None

    def _run(self, key: tuple[str, int], task: str, study: str, trial: Trial) -> None:
        result: Replay | str
        try:
            result = simulate(task, study, trial, self._command, self._started)
        except Exception as error:  # any failure is shown on the page, not raised
            result = str(error)
        with self._lock:
            self._running.discard(key)
            self._done[key] = result
            while len(self._done) > CACHED:
                self._done.popitem(last=False)
        self._on_ready()

    def _started(self, process: subprocess.Popen[str] | None) -> None:
        with self._lock:
            self._process = process

    def close(self) -> None:
        """Stops taking work and ends the simulation under way, so the dashboard exits at once."""
        self._pool.shutdown(wait=False, cancel_futures=True)
        with self._lock:
            process = self._process
        if process is not None and process.poll() is None:
            process.kill()
