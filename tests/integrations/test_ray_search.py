"""MeritSearch: the search space, save/restore and believers in process, then a real Tune run
of the PD task's episodes on a 2-CPU local Ray cluster, interrupted and restored."""

from __future__ import annotations

import json
import os
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

tune = pytest.importorskip("ray.tune", reason="the ray extra (ray[tune]) is not installed")

from app.integrations.ray import MeritSearch  # noqa: E402

ROOT = Path(__file__).resolve().parents[2]
SPACE = {
    "kp": tune.loguniform(1.0, 1e4),
    "n": tune.randint(1, 9),
    "finger": tune.choice(["a", "b", "c"]),
    "step": tune.quniform(0.0, 1.0, 0.25),
    "nested": {"x": tune.uniform(-1.0, 1.0)},
    "fixed": 3,
}


def _reward(config: dict) -> float:
    return -((np.log10(config["kp"]) - 2.0) ** 2) - abs(config["n"] - 3) + (config["finger"] == "b")


def _searcher(**kwargs: object) -> MeritSearch:
    return MeritSearch(space=SPACE, metric="reward", mode="max", seed=1, **kwargs)  # type: ignore[arg-type]


def test_configs_follow_the_space_and_the_best_is_learnt() -> None:
    search = _searcher()
    rewards = []
    for k in range(30):
        config = search.suggest(str(k))
        assert config is not None and config["fixed"] == 3
        assert 1.0 <= config["kp"] <= 1e4 and isinstance(config["kp"], float)
        assert config["n"] in range(1, 9) and isinstance(config["n"], int)
        assert config["finger"] in ("a", "b", "c") and config["step"] in (0.0, 0.25, 0.5, 0.75, 1.0)
        assert -1.0 <= config["nested"]["x"] <= 1.0
        rewards.append(_reward(config))
        search.on_trial_complete(str(k), {"reward": rewards[-1]})
    assert max(rewards) > 0.9  # kp near 100, n = 3, finger b


def test_restore_gives_the_same_next_trials_and_keeps_running_ones() -> None:
    a = _searcher()
    for k in range(12):
        config = a.suggest(str(k))
        a.on_trial_complete(str(k), {"reward": _reward(config)})
    running = a.suggest("12")  # still running when the state is saved
    state = a.get_state()
    b = _searcher()
    b.set_state(state)
    assert b.suggest("13") == a.suggest("13")
    b.on_trial_complete("12", {"reward": _reward(running)})
    assert len(b._told) == 13 and "12" not in b._pending


def test_running_trials_are_believers_and_errors_are_failures() -> None:
    search = _searcher()
    for k in range(12):
        config = search.suggest(str(k))
        search.on_trial_complete(str(k), {"reward": _reward(config)})
    together = [search.suggest(f"r{k}") for k in range(3)]
    assert len({json.dumps(c, sort_keys=True) for c in together}) == 3
    search.on_trial_complete("r0", error=True)
    search.on_trial_complete("r1", {"other": 1.0})  # no metric: a failure too
    assert search.optimizer.n_failed == 2


def test_spaces_merit_cannot_model_are_refused() -> None:
    with pytest.raises(ValueError, match="grid search"):
        MeritSearch(space={"x": tune.grid_search([1, 2])}, metric="r", mode="max")
    with pytest.raises(ValueError, match="cannot model 'x'"):
        MeritSearch(space={"x": tune.randn(0.0, 1.0)}, metric="r", mode="max")


def _tune(storage: Path, *args: str) -> dict:
    env = {**os.environ, "OPENBLAS_NUM_THREADS": "1", "PYTHONPATH": str(ROOT)}
    done = subprocess.run(
        [sys.executable, "-m", "tests.integrations._tune_pd", str(storage), *args],
        cwd=ROOT,
        env=env,
        capture_output=True,
        text=True,
        timeout=900,
    )
    assert done.returncode == 0, done.stderr[-2000:]
    return json.loads(done.stdout.strip().splitlines()[-1])


def test_a_tune_run_of_pd_episodes_survives_an_interruption(tmp_path: Path) -> None:
    """64 PD episodes, 2 at a time on a 2-CPU local cluster, SIGINT after 30: Tune saves the
    searcher, `Tuner.restore` finishes the run, and no trial is lost or run twice."""
    first = _tune(tmp_path, "start", "64", "30")
    before = {json.dumps(d["config"], sort_keys=True): d["reward"] for d in first["done"]}
    assert 30 <= len(before) < 64  # stopped by the interruption, not by the end of the run
    result = _tune(tmp_path, "restore", "64")
    done = result["done"]
    assert result["trials"] == 64 and len(done) == 64
    after = {json.dumps(d["config"], sort_keys=True): d["reward"] for d in done}
    assert len(after) == 64  # none run twice
    assert all(after.get(k) == v for k, v in before.items())  # none lost
    rewards = [d["reward"] for d in done]
    assert max(rewards) > max(rewards[:10])


def test_blas_threads_reach_the_optimizer_and_bad_counts_are_refused() -> None:
    assert _searcher(blas_threads=2).optimizer._blas.threads == 2
    assert _searcher().optimizer._blas.threads == 1  # one thread by default
    with pytest.raises(ValueError, match="blas_threads"):
        _searcher(blas_threads=0)
