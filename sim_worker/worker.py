"""`merit worker {pd,grasp}`: ask the server for a policy, run it in MuJoCo, tell the return.

The worker is a client: it talks to the server only through `app.client` and imports
neither SQLAlchemy nor `app`, so it can run on another machine. It creates the study (with the
task's parameters, settings, initial points and metadata) when it does not exist, then loops
ask → episode → tell. An episode that raises becomes a failed trial with the reason and the
worker goes on; Ctrl-C (or SIGTERM) fails the trial in hand and exits cleanly.
"""

from __future__ import annotations

import argparse
import os
import signal
import socket
import sys
import time
import traceback
from dataclasses import dataclass, field
from pathlib import Path
from typing import TYPE_CHECKING, Any

import httpx
import numpy as np

from app.client import MeritAPIError, MeritClient

if TYPE_CHECKING:
    from sim_worker.tasks import Task

HEARTBEAT_SECONDS = 5.0  # at most one heartbeat this often, however often the episode calls
INTERRUPTED = "the worker was interrupted (Ctrl-C or SIGTERM) during the episode"


@dataclass
class LoopResult:
    """What a worker loop did: the trials it told and failed, and its best episode."""

    told: list[int] = field(default_factory=list)
    failed: list[int] = field(default_factory=list)
    best_reward: float = float("-inf")
    best_trial: int | None = None
    best_params: dict[str, float] | None = None
    interrupted: bool = False


class NoStudyError(LookupError):
    """The study does not exist and the worker may not create it (`--no-create`)."""


def ensure_study(
    client: MeritClient,
    task: Task,
    study: str,
    rng: np.random.Generator,
    create: bool = True,
    created: list[str] | None = None,
) -> dict[str, Any]:
    """Give the study `study`, creating it for `task` (with its initial points) if it is missing,
    unless `create` is False (NoStudyError then). A name this call created goes into `created`."""
    try:
        return client.get_study(study)
    except MeritAPIError as error:
        if error.status_code != 404:
            raise
    if not create:
        raise NoStudyError(
            f"there is no study {study!r} on the server, and --no-create forbids making one "
            "(is the name misspelt? `merit studies list` shows them)"
        )
    try:
        made = client.create_study(
            study,
            task.parameters,
            settings=task.settings,
            initial_points=task.initial_points(rng),
            metadata=task.metadata,
        )
    except MeritAPIError as error:
        if error.status_code != 409:
            raise
        # Another worker created it between our look and our create: use theirs.
        return client.get_study(study)
    if created is not None:
        created.append(study)
    return made


def _check_study(study: dict[str, Any], task: Task) -> None:
    """Raise ValueError when an existing study's parameters are not the task's."""
    names = [p["name"] for p in study.get("parameters", [])]
    expected = [p["name"] for p in task.parameters]
    if sorted(names) != sorted(expected):
        raise ValueError(
            f"study {study.get('name')!r} has the parameters {names}, but task {task.name!r} "
            f"needs {expected}: choose another --study name"
        )


class _Heartbeat:
    """Extends a trial's lease when the episode calls it, at most every HEARTBEAT_SECONDS."""

    def __init__(self, client: MeritClient, study: str, trial_id: int) -> None:
        self.client, self.study, self.trial_id = client, study, trial_id
        self.last = time.monotonic()
        self.sent = 0

    def __call__(self) -> None:
        now = time.monotonic()
        if now - self.last < HEARTBEAT_SECONDS:
            return
        self.last = now
        try:
            self.client.heartbeat(self.study, self.trial_id)
            self.sent += 1
        except (MeritAPIError, httpx.TransportError, OSError) as error:
            # A missed heartbeat only risks the lease; the episode's result is still worth telling.
            print(f"heartbeat for trial {self.trial_id} failed: {error}", file=sys.stderr)


def run_loop(
    client: MeritClient,
    task: Task,
    study: str,
    episodes: int,
    seed: int,
    worker: str | None = None,
    progress: bool = True,
    pace: float = 0.0,
) -> LoopResult:
    """Give the result of `episodes` rounds of ask → episode → tell on `study`, waiting `pace`
    seconds after each tell (so that a person watching sees the trials come one by one)."""
    from tqdm import tqdm

    result = LoopResult()
    bar = tqdm(total=episodes, desc=f"{task.name} {study}", unit="episode", disable=not progress)
    try:
        for _ in range(episodes):
            suggestion = client.ask(study, worker=worker)
            trial_id = int(suggestion["trial_id"])
            params = {k: float(v) for k, v in suggestion["params"].items()}
            # One stream per trial: an episode can be replayed from (seed, trial id).
            rng = np.random.default_rng([seed, trial_id])
            try:
                episode = task.run_episode(
                    params, rng, heartbeat=_Heartbeat(client, study, trial_id)
                )
            except KeyboardInterrupt:
                # Not the policy's fault: its point is released to be tried again.
                _fail(client, study, trial_id, INTERRUPTED, retry=True)
                result.failed.append(trial_id)
                result.interrupted = True
                break
            except Exception as error:
                reason = f"the episode raised {type(error).__name__}: {error}"
                _fail(client, study, trial_id, reason[:1000])
                result.failed.append(trial_id)
                traceback.print_exc(file=sys.stderr)
                bar.update(1)
                continue
            try:
                # The episode's seed goes with its info, so the dashboard can replay it.
                info = {**episode.info, "episode_seed": [seed, trial_id]}
                client.tell(study, trial_id, episode.reward, info=info)
            except KeyboardInterrupt:
                # The tell may or may not have reached the server: fail unless it is stored.
                _fail(client, study, trial_id, INTERRUPTED, retry=True)
                result.interrupted = True
                break
            result.told.append(trial_id)
            if episode.reward > result.best_reward:
                result.best_reward, result.best_trial = episode.reward, trial_id
                result.best_params = params
            bar.update(1)
            bar.set_postfix(
                trial=trial_id, ret=f"{episode.reward:.3f}", best=f"{result.best_reward:.3f}"
            )
            if pace > 0:
                time.sleep(pace)
    except KeyboardInterrupt:
        # Interrupted while asking: no trial in hand; one asked may expire with its lease.
        result.interrupted = True
    finally:
        bar.close()
    return result


def _fail(client: MeritClient, study: str, trial_id: int, reason: str, retry: bool = False) -> None:
    """Mark a trial failed (the model counts it at its point, unless `retry` releases the
    point); a trial the server already holds as complete stays complete."""
    try:
        client.fail(study, trial_id, reason=reason, retry=retry)
    except MeritAPIError as error:
        if error.status_code != 409:
            raise


def _raise_interrupt(signum: int, frame: object) -> None:
    """Turn SIGTERM into KeyboardInterrupt so both stop the worker the same clean way."""
    raise KeyboardInterrupt


def run(args: argparse.Namespace) -> int:
    """Run `merit worker`: give 0 when every episode ran, 130 when interrupted."""
    if args.episodes < 0:
        print("--episodes must be 0 or more", file=sys.stderr)
        return 2
    if args.pace < 0:
        print("--pace must be 0 or more seconds", file=sys.stderr)
        return 2
    if args.render and not os.environ.get("MUJOCO_GL"):
        # Offscreen rendering on a machine without a display; must be set before mujoco loads.
        os.environ["MUJOCO_GL"] = "egl"
    from sim_worker.tasks import get_task

    signal.signal(signal.SIGTERM, _raise_interrupt)
    task = get_task(args.task)
    study = args.study or task.name
    worker = args.name or f"{socket.gethostname()}-{os.getpid()}"
    with MeritClient(args.server, token=args.token) as client:
        try:
            created: list[str] = []
            info = ensure_study(
                client,
                task,
                study,
                np.random.default_rng(args.seed),
                create=not args.no_create,
                created=created,
            )
            _check_study(info, task)
            if created:
                print(
                    f"created a new study {study!r} for task {task.name} on {args.server}",
                    file=sys.stderr,
                    flush=True,
                )
        except httpx.HTTPError as error:
            print(
                f"cannot reach the server at {args.server} ({error}): is `merit serve` running "
                "there? (--server URL or $MERIT_SERVER)",
                file=sys.stderr,
            )
            return 1
        except (MeritAPIError, ValueError, NoStudyError) as error:
            print(f"cannot use study {study!r} on {args.server}: {error}", file=sys.stderr)
            return 1
        except KeyboardInterrupt:
            return 130
        try:
            result = run_loop(
                client,
                task,
                study,
                args.episodes,
                args.seed,
                worker=worker,
                progress=not args.quiet,
                pace=args.pace,
            )
        except (MeritAPIError, httpx.HTTPError) as error:
            print(
                f"worker {worker} stopped: the server at {args.server} failed: {error}",
                file=sys.stderr,
            )
            return 1
    print(
        f"worker {worker}: study {study!r}, {len(result.told)} told, {len(result.failed)} failed, "
        f"best return {result.best_reward:.3f} (trial {result.best_trial})"
    )
    if args.render and result.best_params is not None and not result.interrupted:
        path = Path(args.render) / f"{study}-best-trial{result.best_trial}.png"
        rng = np.random.default_rng([args.seed, result.best_trial or 0])
        try:
            print(f"picture of the best episode: {task.render(result.best_params, str(path), rng)}")
        except Exception as error:
            print(f"could not render the best episode: {error}", file=sys.stderr)
    return 130 if result.interrupted else 0
