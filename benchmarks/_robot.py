"""The episodic loop of the robot benchmarks: the task's initial trials, then Merit's modes.

In-process (no server): `app.optimizer.Optimizer` with the task's own settings and initial
points, one MuJoCo episode per trial, every suggestion's μ, σ, merit, confidence share and
shift recorded with its return and info.
"""

from __future__ import annotations

import time
import warnings
from dataclasses import dataclass, field
from typing import Any

import numpy as np
from tqdm import tqdm

from app.optimizer import Optimizer
from benchmarks._common import stream
from sim_worker.tasks import Task

INITIAL_KEY = 1  # stream keys after [seed, run]
_OPTIMIZER_KEY = 2
_EPISODE_KEY = 3


@dataclass
class Run:
    """One run of a robot benchmark: per trial, what was suggested and what it returned."""

    seed: int
    run: int
    n_initial: int
    rewards: list[float] = field(default_factory=list)
    means: list[float] = field(default_factory=list)
    stds: list[float] = field(default_factory=list)
    merits: list[float] = field(default_factory=list)
    confidence_shares: list[float] = field(default_factory=list)
    shifts: list[float] = field(default_factory=list)
    merit_at_infinity: list[float] = field(default_factory=list)
    infos: list[dict[str, Any]] = field(default_factory=list)
    seconds_optimizer: float = 0.0
    seconds_episodes: float = 0.0

    def to_dict(self) -> dict[str, Any]:
        """Give the run as JSON-ready data."""
        return dict(self.__dict__)


def run_task(
    task: Task, seed: int, run: int, trials: int, progress: bool = True, position: int = 0
) -> Run:
    """Give one run: the task's initial trials then `trials` mode-search trials."""
    initial = task.initial_points(stream(seed, run, INITIAL_KEY))
    names = [p["name"] for p in task.parameters]
    optimizer = Optimizer(
        [(p["low"], p["high"]) for p in task.parameters],
        seed=stream(seed, run, _OPTIMIZER_KEY),
        settings=task.settings,
        initial_points=[[point[n] for n in names] for point in initial],
    )
    result = Run(seed=seed, run=run, n_initial=len(initial))
    episodes = stream(seed, run, _EPISODE_KEY)
    total = len(initial) + trials
    bar = tqdm(
        range(total),
        desc=f"{task.name} run {run}",
        unit="trial",
        disable=not progress,
        position=position,
    )
    for k in bar:
        start = time.process_time()
        suggestion = optimizer.suggest()
        # M at infinity (σa above the prior mean) exists once a model is fitted.
        at_infinity = optimizer.hyperparameters["merit_at_infinity"] if k > 0 else float("nan")
        result.seconds_optimizer += time.process_time() - start
        start = time.process_time()
        episode = task.run_episode(task.as_params(suggestion.x), episodes)
        result.seconds_episodes += time.process_time() - start
        optimizer.tell(suggestion.x, episode.reward)
        result.rewards.append(episode.reward)
        result.means.append(suggestion.mean)
        result.stds.append(suggestion.std)
        result.merits.append(suggestion.merit)
        result.confidence_shares.append(suggestion.confidence_share)
        result.shifts.append(suggestion.shift)
        result.merit_at_infinity.append(float(at_infinity))
        result.infos.append(episode.info)
        best = max(result.rewards)
        bar.set_postfix(ret=f"{episode.reward:.3f}", best=f"{best:.3f}")
    return result


def _run_named(name: str, seed: int, run: int, trials: int, progress: bool) -> Run:
    """Give one run of the task called `name` (a process of its own builds its own model)."""
    from sim_worker.tasks import get_task

    return run_task(get_task(name), seed, run, trials, progress, position=run)


def run_many(
    name: str, seed: int, runs: int, trials: int, jobs: int = 1, progress: bool = True
) -> list[Run]:
    """Give `runs` independent runs of a task, `jobs` of them at a time in separate processes.

    Each run has its own seeded streams, so the results do not depend on `jobs`.
    """
    if jobs <= 1:
        return [_run_named(name, seed, r, trials, progress) for r in range(runs)]
    from concurrent.futures import ProcessPoolExecutor

    with ProcessPoolExecutor(max_workers=jobs) as pool:
        futures = [pool.submit(_run_named, name, seed, r, trials, progress) for r in range(runs)]
        return [f.result() for f in futures]


def mean_std(rows: list[list[float]]) -> tuple[np.ndarray, np.ndarray]:
    """Give the mean and standard deviation over runs, trial by trial (NaN-aware)."""
    data = np.array(rows, dtype=float)  # (runs, trials)
    with warnings.catch_warnings():
        # A trial with no value in any run (no shift before the first) stays NaN, unplotted.
        warnings.simplefilter("ignore", RuntimeWarning)
        return np.nanmean(data, axis=0), np.nanstd(data, axis=0)
