"""`merit bench gym`: gymnasium's MuJoCo tasks with small structured policies, Merit through its
REST API with two workers against Optuna's GPSampler and random search.

Every task is a policy of at most 12 parameters in a box and one deterministic episode: the
environment is reset with a fixed seed of the task's (the same for every optimizer and seed),
the policy has no randomness, so the same parameters give the same return, bit for bit. The
reward an optimizer sees is the episode's return divided by the task's `scale`, which puts a
good episode near 1 in size (see TASKS for each task's policy, bounds and scale).

How each optimizer runs, `--episodes` episodes per (task, optimizer, seed):
- merit: a real `merit serve` (started here on a temporary SQLite file and a free port), one
  study per (task, seed) with the server's default settings and the study's seed = the seed,
  and TWO worker threads that each loop ask -> episode -> tell through `app.client`
  until the budget is asked, as a user's cluster would. So up to two trials are pending at an
  ask, and which worker tells first depends on timing: Merit's runs are not reproducible to the
  last bit, the others' are.
- optuna-gp: `optuna.samplers.GPSampler(seed=seed)` with its defaults (10 random start-up
  trials), in-process, with two "workers" too: two trials are asked before the first is told,
  and after each tell one more is asked, so every ask after the first sees one pending trial,
  as Merit's does (study.ask / study.tell).
- random: uniform points in the box (`benchmarks.peer_adapters.RandomSearch`), sequential
  (pending trials change nothing).

Episodes are counted in ask order (trial id for Merit). Measures, mean and standard error over
seeds at 60 and 100 episodes: the best reward found so far, and the mean reward of the
episodes so far (every episode costs). Goals (measured, not tuned for): on every task Merit's
mean best at 60 episodes >= the best peer's, and no seed of Merit's best at 60 is below random
search's median best at 60 (also reported at 100).

Each run is checkpointed under `--cache` (default `.cache/merit-bench/gym/`, outside git), so
a rerun resumes; a checkpoint counts only for the task as defined now, the same episodes or
more, and the same optimizer version: a package's version, or for Merit a digest of
app/optimizer's source and settings (`benchmarks.peer_adapters.peer_version`), so a changed
optimizer reruns Merit only. Writes `OUT/gym.json` and `OUT/gym.png` (default `results/gym/`).
"""

from __future__ import annotations

import argparse
import collections
import json
import math
import os
import sys
import tempfile
import threading
import time
import traceback
from collections.abc import Callable, Sequence
from dataclasses import asdict, dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from benchmarks._common import environment, git_revision, save_figure, say, write_json

BUDGETS = (60, 100)
GOAL_BUDGET = 60
OPTIMIZERS = ("merit", "optuna-gp", "random")
COLOURS = {"merit": "black", "optuna-gp": "tab:red", "random": "tab:gray"}
WORKERS = 2  # Merit's worker threads, and Optuna's trials in flight
DEFAULT_CACHE = Path(".cache/merit-bench/gym")
ASK_TIMEOUT_S = 600.0

Policy = Callable[[np.ndarray, np.ndarray, int], np.ndarray]


# ---- policies ----------------------------------------------------------------------------


def _linear(indices: Sequence[int] | None, limit: float) -> Policy:
    """Gives a = clip(K . obs[indices], -limit, limit) (one action)."""
    chosen = None if indices is None else np.asarray(indices)

    def policy(theta: np.ndarray, obs: np.ndarray, step: int) -> np.ndarray:
        state = obs if chosen is None else obs[chosen]
        return np.clip(np.array([float(theta @ state)]), -limit, limit)

    return policy


# Reacher-v5's links: the upper arm 0.1 long, the forearm to the fingertip 0.11.
_L1, _L2 = 0.1, 0.11


def _reacher_pd(theta: np.ndarray, obs: np.ndarray, step: int) -> np.ndarray:
    """Joint-space PD toward the target: the joint angles that put the fingertip on the target
    (two-link inverse kinematics, elbow positive), tau_i = kp_i (q*_i - q_i) - kd_i qdot_i."""
    kp, kd = theta[:2], theta[2:4]
    q = np.arctan2(obs[2:4], obs[0:2])
    tx, ty = obs[4], obs[5]
    c2 = np.clip((tx * tx + ty * ty - _L1**2 - _L2**2) / (2 * _L1 * _L2), -1.0, 1.0)
    q2 = math.acos(c2)
    q1 = math.atan2(ty, tx) - math.atan2(_L2 * math.sin(q2), _L1 + _L2 * math.cos(q2))
    error = np.array([q1, q2]) - q
    error = (error + np.pi) % (2 * np.pi) - np.pi  # the short way round
    return np.clip(kp * error - kd * obs[6:8], -1.0, 1.0)


def _cpg(joints: int, dt: float) -> Policy:
    """Gives an open-loop central pattern generator: a_i = clip(b_i + A_i sin(2 pi f t + phi_i)),
    phi_0 = 0; theta = (A_1..A_n, b_1..b_n, phi_2..phi_n, f), t = step * dt."""

    def policy(theta: np.ndarray, obs: np.ndarray, step: int) -> np.ndarray:
        amplitude, offset = theta[:joints], theta[joints : 2 * joints]
        phase = np.concatenate([[0.0], theta[2 * joints : 3 * joints - 1]])
        frequency = theta[3 * joints - 1]
        t = step * dt
        return np.clip(offset + amplitude * np.sin(2 * np.pi * frequency * t + phase), -1.0, 1.0)

    return policy


@dataclass(frozen=True)
class Task:
    """One gymnasium task: its policy's parameters and box, the reset seed and reward scale."""

    env_id: str
    policy: str  # what the parameters mean, for the results
    names: tuple[str, ...]
    low: tuple[float, ...]
    high: tuple[float, ...]
    scale: float  # reward = episode return / scale
    reset_seed: int = 0
    max_steps: int | None = None  # None: the environment's own limit
    act: Policy = field(default=_reacher_pd, compare=False, repr=False)

    @property
    def bounds(self) -> np.ndarray:
        """Gives the box, shape (d, 2)."""
        return np.column_stack([self.low, self.high])

    def spec(self) -> dict[str, Any]:
        """Gives the task's definition as JSON (a checkpoint counts only for the same one)."""
        out = asdict(self)
        out.pop("act")
        return out


def _cpg_names(joints: Sequence[str]) -> tuple[str, ...]:
    return (
        tuple(f"amp_{j}" for j in joints)
        + tuple(f"offset_{j}" for j in joints)
        + tuple(f"phase_{j}" for j in joints[1:])
        + ("freq_hz",)
    )


def _cpg_box(
    joints: int, amplitude: float, offset: float, freq: tuple[float, float]
) -> tuple[tuple[float, ...], tuple[float, ...]]:
    low = (0.0,) * joints + (-offset,) * joints + (-math.pi,) * (joints - 1) + (freq[0],)
    high = (amplitude,) * joints + (offset,) * joints + (math.pi,) * (joints - 1) + (freq[1],)
    return low, high


_SWIMMER_BOX = _cpg_box(2, 1.0, 0.5, (0.1, 1.5))


def _hopper_linear(theta: np.ndarray, obs: np.ndarray, step: int) -> np.ndarray:
    """a_j = clip(b_j + kq_j q_j + kv_j qdot_j + kt_j torso_angle, -1, 1) for the three joints."""
    b, kq, kv, kt = theta[0:3], theta[3:6], theta[6:9], theta[9:12]
    return np.clip(b + kq * obs[2:5] + kv * obs[8:11] + kt * obs[1], -1.0, 1.0)


TASKS: dict[str, Task] = {
    task.env_id: task
    for task in (
        Task(
            "InvertedPendulum-v5",
            "linear state feedback a = clip(K . obs, -3, 3) on obs = (cart x, pole angle, "
            "cart velocity, pole angular velocity); return = steps balanced (<= 1000)",
            ("k_x", "k_angle", "k_xdot", "k_angledot"),
            (-10.0,) * 4,
            (10.0,) * 4,
            scale=1000.0,
            act=_linear(None, 3.0),
        ),
        Task(
            "InvertedDoublePendulum-v5",
            "linear state feedback a = clip(K . s, -1, 1) on the six state entries of the "
            "observation s = obs[0, 1, 2, 5, 6, 7] = (cart x, sin theta1, sin theta2, cart "
            "velocity, theta1dot, theta2dot); the cosines and the constraint force are left "
            "out (a constant near 1 and zero); return <= about 9350 over 1000 steps",
            ("k_x", "k_sin1", "k_sin2", "k_xdot", "k_dot1", "k_dot2"),
            (-5.0,) * 6,
            (5.0,) * 6,
            scale=10000.0,
            act=_linear((0, 1, 2, 5, 6, 7), 1.0),
        ),
        Task(
            "Reacher-v5",
            "joint-space PD toward the target: q* from two-link inverse kinematics of the "
            "target (elbow positive), tau = clip(kp (q* - q) - kd qdot, -1, 1) per joint; "
            "return = -(distance + 0.1 |tau|^2) summed over 50 steps",
            ("kp_shoulder", "kp_elbow", "kd_shoulder", "kd_elbow"),
            (0.0, 0.0, 0.0, 0.0),
            (5.0, 5.0, 0.5, 0.5),
            scale=10.0,
            act=_reacher_pd,
        ),
        Task(
            "Swimmer-v5",
            "open-loop CPG a_i = clip(offset_i + amp_i sin(2 pi f t + phase_i), -1, 1) on the "
            "two joints, phase of the first 0, t = step * 0.04 s; return = forward progress "
            "over 500 steps (capped from 1000 for time: 0.1 s an episode)",
            _cpg_names(("j1", "j2")),
            _SWIMMER_BOX[0],
            _SWIMMER_BOX[1],
            scale=100.0,
            max_steps=500,
            act=_cpg(2, 0.04),
        ),
        Task(
            "Hopper-v5",
            "structured linear feedback per joint j of thigh, leg, foot: a_j = clip(b_j + "
            "kq_j q_j + kv_j qdot_j + kt_j torso_angle, -1, 1) (q_j, qdot_j the joint's own "
            "angle and velocity, obs[2:5], obs[8:11]; torso angle obs[1]); return = healthy "
            "steps + forward progress - control cost, over at most 1000 steps",
            tuple(f"{k}_{j}" for k in ("b", "kq", "kv", "kt") for j in ("thigh", "leg", "foot")),
            (-1.0,) * 3 + (-5.0,) * 3 + (-1.0,) * 3 + (-5.0,) * 3,
            (1.0,) * 3 + (5.0,) * 3 + (1.0,) * 3 + (5.0,) * 3,
            scale=1000.0,
            act=_hopper_linear,
        ),
    )
}


class Episodes:
    """Runs deterministic episodes; one environment per task, made once and reset every time."""

    def __init__(self) -> None:
        self._envs: dict[str, Any] = {}

    def run(self, task: Task, theta: np.ndarray) -> tuple[float, int]:
        """Gives the episode's return and its number of steps for the policy parameters."""
        import gymnasium

        env = self._envs.get(task.env_id)
        if env is None:
            env = self._envs[task.env_id] = gymnasium.make(task.env_id)
        theta = np.asarray(theta, dtype=float)
        obs, _ = env.reset(seed=task.reset_seed)
        total, steps = 0.0, 0
        limit = task.max_steps or math.inf
        while steps < limit:
            action = task.act(theta, np.asarray(obs, dtype=float), steps)
            obs, reward, terminated, truncated, _ = env.step(action)
            total += float(reward)
            steps += 1
            if terminated or truncated:
                break
        return total, steps

    def close(self) -> None:
        """Closes every environment."""
        for env in self._envs.values():
            env.close()
        self._envs.clear()


# ---- runs --------------------------------------------------------------------------------


@dataclass(frozen=True)
class RunSpec:
    """One run: a task, an optimizer, a seed and the episode budget, and its checkpoint."""

    task: str
    optimizer: str
    seed: int
    episodes: int
    checkpoint: Path


def version(optimizer: str) -> str:
    """Gives what an optimizer's results depend on (see peer_version)."""
    from benchmarks.peer_adapters import peer_version

    return peer_version(optimizer)


def checkpoint_path(cache: Path, task: str, optimizer: str, seed: int) -> Path:
    """Gives where the run (task, optimizer, seed) keeps its episodes."""
    return cache / task / f"{optimizer}-seed{seed}.json"


def load_checkpoint(spec: RunSpec, current: str | None = None) -> dict[str, Any] | None:
    """Gives a finished run's record when its checkpoint holds the episodes asked for, of the
    task as it is defined now, made by the optimizer's current version; else None."""
    if not spec.checkpoint.exists():
        return None
    try:
        record: dict[str, Any] = json.loads(spec.checkpoint.read_text())
    except ValueError:
        return None
    if record.get("error") is not None or len(record.get("rewards", [])) < spec.episodes:
        return None
    if record.get("task_spec") != json.loads(json.dumps(TASKS[spec.task].spec())):
        return None
    if record.get("version") != (current or version(spec.optimizer)):
        return None
    return record


def _new_record(spec: RunSpec, made_by: str) -> dict[str, Any]:
    return {
        "task": spec.task,
        "task_spec": TASKS[spec.task].spec(),
        "optimizer": spec.optimizer,
        "seed": spec.seed,
        "episodes": spec.episodes,
        "version": made_by,
        "error": None,
    }


def run_peer(spec: RunSpec) -> dict[str, Any]:
    """Gives the record of one in-process run (optuna-gp or random) and writes its checkpoint."""
    task = TASKS[spec.task]
    record = _new_record(spec, version(spec.optimizer))
    episodes = Episodes()
    start = time.perf_counter()
    try:
        if spec.optimizer == "random":
            record.update(_random(task, spec, episodes))
        elif spec.optimizer == "optuna-gp":
            record.update(_optuna(task, spec, episodes))
        else:
            raise ValueError(f"unknown in-process optimizer {spec.optimizer!r}")
    except Exception as error:  # one crashed run loses itself, not the benchmark
        record["error"] = f"{type(error).__name__}: {error}\n{traceback.format_exc(limit=-8)}"
    finally:
        episodes.close()
    record["wall_s"] = time.perf_counter() - start
    write_json(spec.checkpoint, record)
    return record


def _random(task: Task, spec: RunSpec, episodes: Episodes) -> dict[str, Any]:
    from benchmarks.peer_adapters import RandomSearch

    peer = RandomSearch(task.bounds, spec.seed, 0)
    xs, returns, steps = [], [], []
    for _ in range(spec.episodes):
        x = peer.ask()
        ret, n = episodes.run(task, x)
        peer.tell(x, ret / task.scale)
        xs.append(x)
        returns.append(ret)
        steps.append(n)
    return _trials(task, xs, returns, steps)


def _optuna(task: Task, spec: RunSpec, episodes: Episodes) -> dict[str, Any]:
    import optuna

    optuna.logging.set_verbosity(optuna.logging.WARNING)
    study = optuna.create_study(
        direction="maximize", sampler=optuna.samplers.GPSampler(seed=spec.seed)
    )
    space: dict[str, optuna.distributions.BaseDistribution] = {
        n: optuna.distributions.FloatDistribution(lo, hi)
        for n, lo, hi in zip(task.names, task.low, task.high, strict=True)
    }
    xs: list[np.ndarray] = []
    returns: list[tuple[int, float, int]] = []
    seconds: list[float] = []
    pending: collections.deque[Any] = collections.deque()
    asked = 0
    told = 0
    while told < spec.episodes:
        while len(pending) < WORKERS and asked < spec.episodes:
            t0 = time.perf_counter()
            trial = study.ask(space)
            seconds.append(time.perf_counter() - t0)
            pending.append(trial)
            xs.append(np.array([trial.params[n] for n in task.names]))
            asked += 1
        trial = pending.popleft()
        x = np.array([trial.params[n] for n in task.names])
        ret, n = episodes.run(task, x)
        study.tell(trial, ret / task.scale)
        returns.append((trial.number, ret, n))
        told += 1
    by_number = sorted(returns)  # trial.number is the ask order
    record = _trials(task, xs, [r for _, r, _ in by_number], [n for _, _, n in by_number])
    record["ask_seconds"] = seconds
    return record


def _trials(
    task: Task, xs: Sequence[np.ndarray], returns: Sequence[float], steps: Sequence[int]
) -> dict[str, Any]:
    return {
        "x": np.array(xs),
        "returns": list(returns),
        "rewards": [r / task.scale for r in returns],
        "steps": list(steps),
    }


def _merit_worker(
    url: str,
    study: str,
    task: Task,
    budget: int,
    lock: threading.Lock,
    counter: list[int],
    out: list[dict[str, Any]],
    index: int,
) -> None:
    """One worker: ask -> episode -> tell until the study's budget of asks is spent."""
    from app.client import MeritClient

    episodes = Episodes()
    try:
        with MeritClient(url, timeout=ASK_TIMEOUT_S) as client:
            while True:
                with lock:
                    if counter[0] >= budget:
                        return
                    counter[0] += 1
                t0 = time.perf_counter()
                answer = client.ask(study, worker=f"gym-worker-{index}")
                ask_s = time.perf_counter() - t0
                x = np.array([answer["params"][n] for n in task.names])
                ret, n = episodes.run(task, x)
                t1 = time.perf_counter()
                client.tell(study, answer["trial_id"], ret / task.scale, info={"return": ret})
                tell_s = time.perf_counter() - t1
                out.append(
                    {
                        "trial_id": int(answer["trial_id"]),
                        "x": x,
                        "return": ret,
                        "steps": n,
                        "worker": index,
                        "initial": bool(answer.get("initial")),
                        "mean": answer.get("mean"),
                        "std": answer.get("std"),
                        "merit": answer.get("merit"),
                        "ask_s": ask_s,
                        "tell_s": tell_s,
                    }
                )
    finally:
        episodes.close()


def run_merit(spec: RunSpec, url: str, made_by: str) -> dict[str, Any]:
    """Gives the record of one Merit run through the server at url, and writes its checkpoint."""
    from app.client import MeritClient

    task = TASKS[spec.task]
    record = _new_record(spec, made_by)
    start = time.perf_counter()
    try:
        from benchmarks.peer_adapters import merit_settings

        name = f"gym-{spec.task}-seed{spec.seed}-{time.strftime('%Y%m%d%H%M%S')}-{os.getpid()}"
        with MeritClient(url, timeout=ASK_TIMEOUT_S) as client:
            client.create_study(
                name,
                [
                    {"name": n, "low": lo, "high": hi}
                    for n, lo, hi in zip(task.names, task.low, task.high, strict=True)
                ],
                settings=merit_settings() or None,
                metadata={"benchmark": "gym", "task": spec.task},
                seed=spec.seed,
            )
        lock = threading.Lock()
        counter = [0]
        done: list[dict[str, Any]] = []
        errors: list[BaseException] = []

        def work(index: int) -> None:
            try:
                _merit_worker(url, name, task, spec.episodes, lock, counter, done, index)
            except BaseException as error:  # carried to the run's record
                errors.append(error)

        threads = [threading.Thread(target=work, args=(i,)) for i in range(WORKERS)]
        for thread in threads:
            thread.start()
        for thread in threads:
            thread.join()
        if errors:
            raise errors[0]
        with MeritClient(url, timeout=ASK_TIMEOUT_S) as client:
            study = client.get_study(name)
        done.sort(key=lambda t: t["trial_id"])
        record.update(
            _trials(
                task,
                [t["x"] for t in done],
                [t["return"] for t in done],
                [t["steps"] for t in done],
            )
        )
        record["study"] = name
        record["asks"] = [
            {k: v for k, v in t.items() if k not in ("x", "return", "steps")} for t in done
        ]
        record["model"] = study.get("model")
        record["best_trial"] = (study.get("best") or {}).get("id")
    except Exception as error:
        record["error"] = f"{type(error).__name__}: {error}\n{traceback.format_exc(limit=-8)}"
    record["wall_s"] = time.perf_counter() - start
    write_json(spec.checkpoint, record)
    return record


def _merit_digest() -> str:
    """Gives Merit's version as the source on disk says now (not the cached one)."""
    from benchmarks.peer_adapters import peer_version

    peer_version.cache_clear()
    return version("merit")


def run_all(specs: list[RunSpec], quiet: bool) -> None:
    """Runs every spec without a valid checkpoint, one at a time: the in-process peers
    directly, Merit's through one `merit serve` started for them on a temporary SQLite file."""
    from tqdm import tqdm

    todo = [s for s in specs if load_checkpoint(s) is None]
    if not quiet:
        say(
            f"{len(specs) - len(todo)} of {len(specs)} runs found in checkpoints; "
            f"running {len(todo)}"
        )
    if not todo:
        return
    for var in ("OMP_NUM_THREADS", "OPENBLAS_NUM_THREADS", "MKL_NUM_THREADS"):
        os.environ.setdefault(var, "1")
    with tqdm(total=len(todo), desc="gym runs", unit="run", disable=quiet) as bar:

        def report(spec: RunSpec, record: dict[str, Any]) -> None:
            if record["error"] is not None:
                bar.write(
                    f"{spec.task}/{spec.optimizer}/seed {spec.seed} failed: {record['error']}",
                    file=sys.stderr,
                )
            elif not quiet:
                rewards = np.array(record["rewards"])
                early = min(GOAL_BUDGET, rewards.size)
                bar.write(
                    f"{spec.task} {spec.optimizer} seed {spec.seed}: best "
                    f"{rewards[:early].max():.4g} at {early}, "
                    f"{rewards.max():.4g} at {rewards.size}, {record['wall_s']:.0f} s",
                    file=sys.stderr,
                )
            bar.set_postfix_str(f"{spec.task}/{spec.optimizer}/seed {spec.seed}")
            bar.update()

        for spec in [s for s in todo if s.optimizer != "merit"]:
            report(spec, run_peer(spec))
        merit = [s for s in todo if s.optimizer == "merit"]
        if merit:
            _run_merit_batch(merit, report)


def _run_merit_batch(
    specs: list[RunSpec], report: Callable[[RunSpec, dict[str, Any]], None]
) -> None:
    """Runs Merit's specs against one server started here on a temporary SQLite file; the
    runs are labelled with the digest of app/optimizer the server started with."""
    from benchmarks.service import running_server

    with tempfile.TemporaryDirectory(prefix="merit-bench-gym-") as folder:
        before = _merit_digest()
        with running_server(f"sqlite:///{folder}/gym.db", None) as url:
            if _merit_digest() != before:
                raise RuntimeError("app/optimizer changed while the server started; run again")
            for spec in specs:
                report(spec, run_merit(spec, url, before))


# ---- summary -----------------------------------------------------------------------------


def _mean_se(values: np.ndarray) -> dict[str, float]:
    n = values.shape[0]
    se = float(np.std(values, ddof=1) / math.sqrt(n)) if n > 1 else math.nan
    return {"mean": float(np.mean(values)), "se": se}


def summarise(records: list[dict[str, Any]], episodes: int) -> dict[str, Any]:
    """Gives one optimizer's measures on one task from its runs (seed order)."""
    records = sorted(records, key=lambda r: r["seed"])
    rewards = np.array([r["rewards"][:episodes] for r in records])  # (seeds, episodes)
    best = np.maximum.accumulate(rewards, axis=1)
    mean = np.cumsum(rewards, axis=1) / np.arange(1, episodes + 1)
    at: dict[str, Any] = {}
    per_seed: dict[str, Any] = {}
    for budget in sorted({b for b in BUDGETS if b <= episodes} | {episodes}):
        i = budget - 1
        at[str(budget)] = {
            "best_reward": _mean_se(best[:, i]),
            "mean_reward": _mean_se(mean[:, i]),
            "best_reward_median": float(np.median(best[:, i])),
        }
        per_seed[str(budget)] = {
            "best_reward": best[:, i].tolist(),
            "mean_reward": mean[:, i].tolist(),
        }
    out: dict[str, Any] = {
        "seeds": [r["seed"] for r in records],
        "version": records[0]["version"],
        "at": at,
        "per_seed": per_seed,
        "wall_s_per_run": _mean_se(np.array([r["wall_s"] for r in records])),
        "wall_s_total": float(sum(r["wall_s"] for r in records)),
        "curve_best": {
            "mean": best.mean(axis=0).tolist(),
            "se": (best.std(axis=0, ddof=1) / math.sqrt(len(records))).tolist()
            if len(records) > 1
            else [0.0] * episodes,
        },
    }
    if records[0].get("model") is not None or records[0]["optimizer"] == "merit":
        out["final_models"] = [r.get("model") for r in records]
        out["best_params_per_seed"] = [
            np.asarray(r["x"])[int(np.argmax(r["rewards"][:episodes]))].tolist() for r in records
        ]
    if records[0].get("ask_seconds"):
        out["ask_seconds_mean"] = float(
            np.mean(np.concatenate([r["ask_seconds"] for r in records]))
        )
    if records[0].get("asks"):
        out["ask_seconds_mean"] = float(np.mean([a["ask_s"] for r in records for a in r["asks"]]))
    return out


def goals(result: dict[str, Any]) -> dict[str, Any]:
    """Gives the two goals on one task: Merit's mean best at GOAL_BUDGET >= the best peer's,
    and no seed of Merit's best below random search's median best (at each budget)."""
    from benchmarks.peers import paired_difference

    optimizers = result["optimizers"]
    if "merit" not in optimizers or len(optimizers) < 2:
        return {}
    out: dict[str, Any] = {}
    for budget in optimizers["merit"]["at"]:
        merit = optimizers["merit"]
        others = {
            n: s["at"][budget]["best_reward"]["mean"]
            for n, s in optimizers.items()
            if n != "merit" and budget in s["at"]
        }
        if not others:
            continue
        rival = max(others, key=lambda n: others[n])
        entry: dict[str, Any] = {
            "merit_best": merit["at"][budget]["best_reward"]["mean"],
            "best_peer": rival,
            "best_peer_best": others[rival],
            "merit_at_least_best_peer": bool(
                merit["at"][budget]["best_reward"]["mean"] >= others[rival]
            ),
        }
        if merit["seeds"] == optimizers[rival]["seeds"]:
            entry["paired_vs_best_peer"] = paired_difference(
                merit["per_seed"][budget]["best_reward"],
                optimizers[rival]["per_seed"][budget]["best_reward"],
            )
        if "random" in optimizers and budget in optimizers["random"]["at"]:
            median = optimizers["random"]["at"][budget]["best_reward_median"]
            below = [
                seed
                for seed, value in zip(
                    merit["seeds"], merit["per_seed"][budget]["best_reward"], strict=True
                )
                if value < median
            ]
            entry["random_median_best"] = median
            entry["merit_seeds_below_random_median"] = below
            entry["no_merit_seed_below_random_median"] = not below
        out[budget] = entry
    return out


def collect(
    cache: Path, tasks: list[str], optimizers: list[str], seeds: list[int], episodes: int
) -> dict[str, Any]:
    """Gives the per-task summary of every valid checkpoint of the grid."""
    summary: dict[str, Any] = {}
    for task in tasks:
        result: dict[str, Any] = {
            "task": TASKS[task].spec(),
            "dim": len(TASKS[task].names),
            "optimizers": {},
            "missing": [],
        }
        for optimizer in optimizers:
            records = []
            for seed in seeds:
                spec = RunSpec(
                    task, optimizer, seed, episodes, checkpoint_path(cache, task, optimizer, seed)
                )
                record = load_checkpoint(spec)
                if record is None:
                    result["missing"].append({"optimizer": optimizer, "seed": seed})
                else:
                    records.append(record)
            if records:
                result["optimizers"][optimizer] = summarise(records, episodes)
        result["goals"] = goals(result)
        summary[task] = result
    return summary


def table(summary: dict[str, Any], episodes: int) -> str:
    """Gives the markdown table: per task and optimizer, best and mean reward at each budget."""
    budgets = [str(b) for b in sorted({b for b in BUDGETS if b <= episodes} | {episodes})]
    head = (
        ["task", "optimizer", "seeds"]
        + [f"best@{b}" for b in budgets]
        + [f"mean@{b}" for b in budgets]
        + ["s/run"]
    )
    lines = ["| " + " | ".join(head) + " |", "|" + "---|" * len(head)]
    for task, result in summary.items():
        optimizers = result["optimizers"]
        for name, s in optimizers.items():
            cells = [task, name, str(len(s["seeds"]))]
            for measure in ("best_reward", "mean_reward"):
                for b in budgets:
                    v = s["at"][b][measure]
                    top = max(o["at"][b][measure]["mean"] for o in optimizers.values())
                    text = f"{v['mean']:.3g} ± {v['se']:.2g}"
                    cells.append(f"**{text}**" if v["mean"] >= top else text)
            cells.append(f"{s['wall_s_per_run']['mean']:.3g}")
            lines.append("| " + " | ".join(cells) + " |")
    return "\n".join(lines)


def plot(summary: dict[str, Any], path: Path) -> Path:
    """Gives the path of the figure: best reward so far against episodes, per task."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    n = len(summary)
    fig, axes = plt.subplots(1, n, figsize=(4.2 * n, 3.8), squeeze=False)
    for ax, (task, result) in zip(axes[0], summary.items(), strict=True):
        for name, s in result["optimizers"].items():
            mean, se = np.array(s["curve_best"]["mean"]), np.array(s["curve_best"]["se"])
            t = np.arange(1, mean.size + 1)
            colour = COLOURS.get(name)
            ax.plot(
                t,
                mean,
                color=colour,
                lw=2.2 if name == "merit" else 1.2,
                label=f"{name} ({len(s['seeds'])})",
            )
            ax.fill_between(t, mean - se, mean + se, color=colour, alpha=0.15, lw=0)
        ax.axvline(GOAL_BUDGET, color="0.6", ls=":", lw=1)
        ax.set_title(f"{task} ({result['dim']} params)", fontsize=10)
        ax.set_xlabel("episode")
        ax.grid(alpha=0.3)
    axes[0][0].set_ylabel("best reward so far (return / scale)")
    axes[0][0].legend(fontsize=8, loc="lower right")
    fig.suptitle(
        "merit bench gym: best so far, mean ± s.e. over seeds; dotted: 60 episodes", fontsize=10
    )
    return save_figure(fig, path, dpi=110)


# ---- command -----------------------------------------------------------------------------


def build_parser() -> argparse.ArgumentParser:
    """Gives the parser of `merit bench gym`."""
    parser = argparse.ArgumentParser(
        prog="merit bench gym",
        description=(
            "gymnasium's MuJoCo tasks (InvertedPendulum, InvertedDoublePendulum, Reacher, Swimmer, "
            "Hopper, all -v5) with small deterministic policies (<= 12 parameters, fixed reset "
            "seed): Merit through a real `merit serve` with two worker threads, against Optuna's "
            "GPSampler (two trials in flight) and random search, on the same seeds. Reports the "
            "best and mean reward (return / task scale) at 60 and 100 episodes, mean ± s.e. over "
            "seeds, and the goals: Merit's mean best at 60 >= the best peer's on every task, no "
            "seed of Merit's below random's median. Runs are checkpointed under --cache and "
            "resumed; Merit reruns when app/optimizer's source changes. Writes OUT/gym.json and "
            "OUT/gym.png and prints the table."
        ),
    )
    parser.add_argument(
        "--tasks",
        nargs="+",
        choices=list(TASKS),
        default=list(TASKS),
        metavar="ENV",
        help=f"tasks to run (default: all of {', '.join(TASKS)})",
    )
    parser.add_argument(
        "--optimizers",
        nargs="+",
        choices=list(OPTIMIZERS),
        default=list(OPTIMIZERS),
        metavar="NAME",
        help=f"optimizers to run (default: all of {', '.join(OPTIMIZERS)})",
    )
    parser.add_argument("--seeds", type=int, default=5, help="seeds 0..N-1 (default: %(default)s)")
    parser.add_argument(
        "--episodes", type=int, default=100, help="episodes per run (default: %(default)s)"
    )
    parser.add_argument(
        "--out",
        type=Path,
        default=Path("results/gym"),
        help="results folder (default: %(default)s)",
    )
    parser.add_argument(
        "--cache",
        type=Path,
        default=DEFAULT_CACHE,
        help="checkpoints folder, outside git (default: %(default)s)",
    )
    parser.add_argument(
        "--merit-settings",
        default="",
        metavar="JSON",
        help="create Merit's studies with these settings instead of the defaults (a variant: "
        "its checkpoints are kept apart by version)",
    )
    parser.add_argument(
        "--summarise-only",
        action="store_true",
        help="run nothing: rebuild the summary from the checkpoints",
    )
    parser.add_argument("--quiet", action="store_true", help="no progress bar and per-run lines")
    return parser


def main(argv: list[str]) -> int:
    """Runs the benchmark and gives the process exit code."""
    args = build_parser().parse_args(argv)
    if args.seeds < 1 or args.episodes < 1:
        say("--seeds and --episodes must be at least 1")
        return 2
    try:
        import gymnasium  # noqa: F401
        import mujoco  # noqa: F401
    except ImportError as error:
        say(f"merit bench gym needs gymnasium[mujoco]: {error} (pip install -e '.[peers]')")
        return 1
    from benchmarks.peer_adapters import merit_settings, peer_version, set_merit_settings

    try:
        set_merit_settings(args.merit_settings)
    except ValueError as error:
        say(f"--merit-settings is not valid Merit settings: {error}")
        return 2
    peer_version.cache_clear()
    seeds = list(range(args.seeds))
    specs = [
        RunSpec(
            task, optimizer, seed, args.episodes, checkpoint_path(args.cache, task, optimizer, seed)
        )
        for optimizer in args.optimizers
        for task in args.tasks
        for seed in seeds
    ]
    if not args.quiet:
        say(
            f"gym: tasks {args.tasks}, optimizers {args.optimizers}, seeds 0..{args.seeds - 1}, "
            f"{args.episodes} episodes, cache {args.cache}"
        )
    start = time.perf_counter()
    if not args.summarise_only:
        run_all(specs, args.quiet)
    peer_version.cache_clear()
    summary = collect(args.cache, args.tasks, args.optimizers, seeds, args.episodes)
    if not any(r["optimizers"] for r in summary.values()):
        # Nothing measured (a --summarise-only on an empty cache): an earlier gym.json stays.
        say(
            f"no finished run in {args.cache} for these tasks, optimizers and seeds: nothing "
            f"to summarise, {args.out / 'gym.json'} left as it was"
        )
        return 1
    result = {
        "benchmark": "gym",
        "command": "merit bench gym " + " ".join(argv),
        "settings": {
            "tasks": args.tasks,
            "optimizers": args.optimizers,
            "seeds": seeds,
            "episodes": args.episodes,
            "budgets": [b for b in BUDGETS if b <= args.episodes],
            "merit_settings": merit_settings(),
            "merit": "a real `merit serve` (temporary SQLite file), one study per (task, seed) "
            "with seed = seed and these settings ({} = the defaults), two worker threads each "
            "asking -> running the episode -> telling through app.client",
            "optuna-gp": "optuna.samplers.GPSampler(seed=seed), defaults (10 start-up trials), "
            "in-process, two trials in flight (ask two, then tell the older, ask one more)",
            "random": "uniform in the box, numpy default_rng(seed), sequential",
            "reward": "episode return / task scale; episodes in ask order",
            "goals": "per task: Merit's mean best at 60 >= the best peer's; no seed of Merit's "
            "best at 60 below random's median best at 60 (also given at 100)",
        },
        "versions": {o: version(o) for o in args.optimizers},
        "tasks": summary,
        "all_goals_at_60": {
            "merit_at_least_best_peer": all(
                r["goals"].get(str(GOAL_BUDGET), {}).get("merit_at_least_best_peer", False)
                for r in summary.values()
            ),
            "no_merit_seed_below_random_median": all(
                r["goals"].get(str(GOAL_BUDGET), {}).get("no_merit_seed_below_random_median", False)
                for r in summary.values()
            ),
        },
        "wall_s_this_invocation": time.perf_counter() - start,
        "environment": {**environment(), **git_revision("app/optimizer", "benchmarks/gym.py")},
    }
    write_json(args.out / "gym.json", result)
    if any(r["optimizers"] for r in summary.values()):
        plot(summary, args.out / "gym.png")
    print(f"merit bench gym: seeds {seeds}, {args.episodes} episodes, reward = return / scale")
    print(table(summary, args.episodes))
    for task, r in summary.items():
        for budget, g in r["goals"].items():
            print(
                f"{task} @{budget}: Merit {g['merit_best']:.3g} vs {g['best_peer']} "
                f"{g['best_peer_best']:.3g} ({'>=' if g['merit_at_least_best_peer'] else '<'}); "
                f"seeds below random's median {g.get('random_median_best', float('nan')):.3g}: "
                f"{g.get('merit_seeds_below_random_median')}"
            )
        if r["missing"]:
            say(f"{task}: {len(r['missing'])} run(s) missing: {r['missing']}")
    if not args.quiet:
        say(f"wrote {args.out / 'gym.json'} and {args.out / 'gym.png'}")
    return 0
