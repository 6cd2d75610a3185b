"""The episodic loop of the robot benchmarks: the task's initial trials, then Merit's modes.

In-process (no server): `app.optimizer.Optimizer` with the task's own settings and initial
points, one MuJoCo episode per trial, every suggestion's μ, σ, merit, confidence share and
shift recorded with its return and info.
"""

from __future__ import annotations

import argparse
import json
import shlex
import time
import warnings
from collections.abc import Callable, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np
from tqdm import tqdm

from app.optimizer import Optimizer
from benchmarks._common import environment, say, stream, write_json
from sim_worker.tasks import Task

INITIAL_KEY = 1  # stream keys after [seed, run]
_OPTIMIZER_KEY = 2
_EPISODE_KEY = 3
CHECKPOINT_EVERY = 5


@dataclass
class Run:
    """One run of a robot benchmark: per trial, what was suggested and what it returned."""

    seed: int
    run: int
    n_initial: int
    params: list[dict[str, float]] = field(default_factory=list)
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
    task: Task,
    seed: int,
    run: int,
    trials: int,
    progress: bool = True,
    position: int = 0,
    checkpoint: Path | None = None,
) -> Run:
    """Give one run: the task's initial trials then `trials` mode-search trials."""
    initial = task.initial_points(stream(seed, run, INITIAL_KEY))
    names = [p["name"] for p in task.parameters]
    typed = any(p.get("log") for p in task.parameters)
    optimizer = Optimizer(
        None if typed else [(p["low"], p["high"]) for p in task.parameters],
        seed=stream(seed, run, _OPTIMIZER_KEY),
        settings=task.settings,
        initial_points=[[point[n] for n in names] for point in initial],
        parameters=task.parameters if typed else None,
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
        params = task.as_params(suggestion.x)
        episode = task.run_episode(params, episodes)
        result.seconds_episodes += time.process_time() - start
        optimizer.tell(suggestion.x, episode.reward)
        result.params.append(params)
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
        if checkpoint is not None and (k + 1) % CHECKPOINT_EVERY == 0:
            write_json(checkpoint, result.to_dict())
    if checkpoint is not None:
        write_json(checkpoint, result.to_dict())
    return result


def checkpoint_path(out: Path, name: str, run: int) -> Path:
    """Give the file where run `run` of task `name` saves its progress."""
    return out / "tmp" / f"{name}-run{run}.json"


def load_checkpoints(out: Path, name: str, runs: int) -> list[Run]:
    """Give the runs saved so far (possibly unfinished), cut to the shortest of them."""
    loaded = []
    for run in range(runs):
        path = checkpoint_path(out, name, run)
        if path.exists():
            data = json.loads(path.read_text())
            loaded.append(Run(**{k: _nan(v) for k, v in data.items()}))
    if not loaded:
        raise FileNotFoundError(f"no checkpoints of {name!r} under {out / 'tmp'}")
    length = min(len(r.rewards) for r in loaded)
    for saved in loaded:
        for key, value in saved.__dict__.items():
            if isinstance(value, list):
                setattr(saved, key, value[:length])
    return loaded


def _nan(value: Any) -> Any:
    """Give a checkpoint's list with JSON nulls back as NaN (the JSON writer turns NaN to null)."""
    if isinstance(value, list) and value and not isinstance(value[0], dict):
        return [float("nan") if v is None else v for v in value]
    return value


def _run_named(name: str, seed: int, run: int, trials: int, progress: bool, out: Path) -> Run:
    """Give one run of the task called `name` (a process of its own builds its own model)."""
    from sim_worker.tasks import get_task

    path = checkpoint_path(out, name, run)
    return run_task(get_task(name), seed, run, trials, progress, run, checkpoint=path)


def run_many(
    name: str,
    seed: int,
    runs: int,
    trials: int,
    out: Path,
    jobs: int = 1,
    progress: bool = True,
) -> list[Run]:
    """Give `runs` independent runs of a task, `jobs` of them at a time in separate processes.

    Each run has its own seeded streams, so the results do not depend on `jobs`. Every run
    saves its progress under out/tmp/ (see `load_checkpoints`) every CHECKPOINT_EVERY trials.
    """
    if jobs <= 1:
        return [_run_named(name, seed, r, trials, progress, out) for r in range(runs)]
    import multiprocessing
    import os
    from concurrent.futures import ProcessPoolExecutor

    # One BLAS thread per run: several runs with a multi-threaded BLAS each oversubscribe the
    # cores (spinning threads made every trial ~50x slower on 2 cores). The variables must be
    # set before numpy loads, hence fresh ("spawn") processes that inherit them.
    for variable in ("OPENBLAS_NUM_THREADS", "OMP_NUM_THREADS", "MKL_NUM_THREADS"):
        os.environ.setdefault(variable, "1")
    context = multiprocessing.get_context("spawn")
    with ProcessPoolExecutor(max_workers=jobs, mp_context=context) as pool:
        futures = [
            pool.submit(_run_named, name, seed, r, trials, progress, out) for r in range(runs)
        ]
        return [f.result() for f in futures]


def robot_parser(
    name: str, description: str, runs: int, count_flag: str, count: int, count_help: str
) -> argparse.ArgumentParser:
    """Give the options every robot benchmark shares: runs, its trial count, seed, output."""
    parser = argparse.ArgumentParser(prog=f"merit bench {name}", description=description)
    parser.add_argument("--runs", type=int, default=runs, help="independent runs (%(default)s)")
    parser.add_argument(count_flag, type=int, default=count, help=f"{count_help} (%(default)s)")
    parser.add_argument("--seed", type=int, default=0, help="base seed (%(default)s)")
    parser.add_argument("--out", default="results", help=f"folder for {name}.json and {name}.png")
    parser.add_argument("--quiet", action="store_true", help="no progress bars")
    parser.add_argument(
        "--from-checkpoints",
        action="store_true",
        help="summarise the runs saved under OUT/tmp/ so far instead of running",
    )
    parser.add_argument(
        "--jobs", type=int, default=1, help="runs at a time, in separate processes (%(default)s)"
    )
    return parser


def run_and_record(
    task: Task,
    args: argparse.Namespace,
    argv: Sequence[str] | None,
    trials: int,
    settings: dict[str, Any],
    summarise: Callable[[list[Run]], dict[str, Any]],
    plot: Callable[[list[Run], Path], Path],
    paper: dict[str, Any],
) -> dict[str, Any]:
    """Give the summary of a robot benchmark's runs, written with them to OUT/NAME.json and .png.

    The runs come from `run_many`, or from the saved checkpoints with --from-checkpoints.
    """
    command = f"merit bench {task.name} " + shlex.join(argv or [])
    say(f"{command}: {settings}")
    out = Path(args.out)
    if args.from_checkpoints:
        runs = load_checkpoints(out, task.name, args.runs)
        settings["from_checkpoints"] = f"{len(runs[0].rewards)} trials per run saved so far"
    else:
        runs = run_many(task.name, args.seed, args.runs, trials, out, args.jobs, not args.quiet)
    summary = summarise(runs)
    write_json(
        out / f"{task.name}.json",
        {
            "benchmark": task.name,
            "command": command,
            "settings": settings,
            "task": task.metadata,
            "paper": paper,
            "summary": summary,
            "environment": environment(),
            "runs": [r.to_dict() for r in runs],
        },
    )
    plot(runs, out / f"{task.name}.png")
    return summary


def mean_std(rows: list[list[float]]) -> tuple[np.ndarray, np.ndarray]:
    """Give the mean and standard deviation over runs, trial by trial (NaN-aware)."""
    data = np.array(rows, dtype=float)  # (runs, trials)
    with warnings.catch_warnings():
        # A trial with no value in any run (no shift before the first) stays NaN, unplotted.
        warnings.simplefilter("ignore", RuntimeWarning)
        return np.nanmean(data, axis=0), np.nanstd(data, axis=0)
