"""Tests of `merit bench gym`: deterministic episodes, and one tiny real run (a real
`merit serve`, two workers) that writes its summary and resumes from its checkpoints."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest

pytest.importorskip("gymnasium", reason="merit bench gym needs gymnasium[mujoco] (peers extra)")
pytest.importorskip("mujoco", reason="merit bench gym needs gymnasium[mujoco] (peers extra)")

from benchmarks import gym


def test_every_task_has_at_most_twelve_parameters_in_a_box() -> None:
    assert set(gym.TASKS) == {
        "InvertedPendulum-v5",
        "InvertedDoublePendulum-v5",
        "Reacher-v5",
        "Swimmer-v5",
        "Hopper-v5",
    }
    for task in gym.TASKS.values():
        assert 1 <= len(task.names) <= 12
        assert len(task.low) == len(task.high) == len(task.names)
        assert np.all(np.array(task.low) < np.array(task.high))
        assert task.scale > 0


@pytest.mark.parametrize("name", list(gym.TASKS))
def test_an_episode_is_deterministic(name: str) -> None:
    task = gym.TASKS[name]
    rng = np.random.default_rng(7)
    x = rng.uniform(task.bounds[:, 0], task.bounds[:, 1])
    first = gym.Episodes()
    twice = [first.run(task, x), first.run(task, x)]
    fresh = gym.Episodes().run(task, x)  # a new environment, as a new worker makes
    assert twice[0] == twice[1] == fresh
    assert np.isfinite(fresh[0]) and fresh[1] >= 1


def test_a_tiny_run_through_the_server_writes_its_summary_and_resumes(tmp_path: Path) -> None:
    out, cache = tmp_path / "out", tmp_path / "cache"
    argv = ["--tasks", "InvertedPendulum-v5", "--seeds", "2", "--episodes", "8"]
    argv += ["--optimizers", "merit", "random", "--out", str(out), "--cache", str(cache)]
    argv += ["--quiet"]
    assert gym.main(argv) == 0
    result = json.loads((out / "gym.json").read_text())
    assert result["benchmark"] == "gym"
    assert result["command"] == "merit bench gym " + " ".join(argv)
    assert result["settings"]["seeds"] == [0, 1] and result["settings"]["episodes"] == 8
    assert result["versions"]["merit"].startswith("source-sha256:")
    task = result["tasks"]["InvertedPendulum-v5"]
    assert task["missing"] == []
    for name in ("merit", "random"):
        summary = task["optimizers"][name]
        assert summary["seeds"] == [0, 1]
        assert len(summary["per_seed"]["8"]["best_reward"]) == 2
        assert len(summary["curve_best"]["mean"]) == 8
        assert 0.0 < summary["at"]["8"]["best_reward"]["mean"] <= 1.0
    goals = task["goals"]["8"]
    assert goals["best_peer"] == "random"
    assert isinstance(goals["no_merit_seed_below_random_median"], bool)
    assert (out / "gym.png").stat().st_size > 1000

    # Merit's checkpoint holds eight trials, told through the server, one per trial id; every
    # episode replays to the return it told.
    spec = gym.TASKS["InvertedPendulum-v5"]
    episodes = gym.Episodes()
    for name in ("merit", "random"):
        record = json.loads((cache / "InvertedPendulum-v5" / f"{name}-seed1.json").read_text())
        assert record["error"] is None and len(record["rewards"]) == 8
        for x, ret in zip(record["x"], record["returns"], strict=True):
            assert episodes.run(spec, np.array(x))[0] == ret
    asks = json.loads((cache / "InvertedPendulum-v5" / "merit-seed0.json").read_text())["asks"]
    assert len({a["trial_id"] for a in asks}) == 8
    assert {a["worker"] for a in asks} <= {0, 1}

    # A second run finds every run in its checkpoints and runs nothing.
    stamps = {p: p.stat().st_mtime_ns for p in cache.rglob("*.json")}
    assert gym.main(argv) == 0
    assert {p: p.stat().st_mtime_ns for p in cache.rglob("*.json")} == stamps

    # A summary of an empty cache measures nothing and leaves the earlier gym.json as it was.
    before = (out / "gym.json").read_bytes()
    empty = [*argv[: argv.index("--cache")], "--cache", str(tmp_path / "empty"), "--quiet"]
    assert gym.main([*empty, "--summarise-only"]) == 1
    assert (out / "gym.json").read_bytes() == before
