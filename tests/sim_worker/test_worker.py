"""The worker end to end against a real `merit serve`: episodes, a raising episode, Ctrl-C."""

from __future__ import annotations

import os
import signal
import subprocess
import sys
import textwrap
import time
from collections.abc import Mapping
from pathlib import Path
from typing import Any

import numpy as np
import pytest

from app.client import MeritClient
from sim_worker.tasks import Episode, Heartbeat
from sim_worker.tasks.pd import PDTask
from sim_worker.worker import INTERRUPTED, ensure_study, run_loop

REPO = Path(__file__).resolve().parents[2]


class RaisingPD(PDTask):
    """The real PD task, except that its second episode raises (a task bug, a robot fault)."""

    def __init__(self) -> None:
        super().__init__()
        self.calls = 0

    def run_episode(
        self,
        params: Mapping[str, float],
        rng: np.random.Generator,
        heartbeat: Heartbeat | None = None,
    ) -> Episode:
        self.calls += 1
        if self.calls == 2:
            raise RuntimeError("the arm's encoder stopped answering")
        return super().run_episode(params, rng, heartbeat)


def _by_state(trials: list[dict[str, Any]], state: str) -> list[dict[str, Any]]:
    return [t for t in trials if t["state"] == state]


def test_worker_creates_the_study_and_tells_its_episodes(merit_server: Any) -> None:
    task = PDTask()
    with MeritClient(merit_server.url) as client:
        study = ensure_study(client, task, "pd-e2e", np.random.default_rng(0))
        assert study["metadata"]["task"] == "pd"
        assert study["metadata"]["arm"]["link_lengths"]["upper_arm"] == 0.45
        assert len(study["initial_points"]) == 30
        # A second worker finds the study instead of creating another.
        assert ensure_study(client, task, "pd-e2e", np.random.default_rng(1))["name"] == "pd-e2e"
        result = run_loop(client, task, "pd-e2e", episodes=4, seed=7, worker="w1", progress=False)
        trials = client.trials("pd-e2e")
    assert len(result.told) == 4 and not result.failed and not result.interrupted
    complete = _by_state(trials, "complete")
    assert [t["id"] for t in complete] == result.told
    expected = task.initial_points(np.random.default_rng(0))[:4]
    for trial, point in zip(complete, expected, strict=True):
        assert 0.0 <= trial["reward"] <= 1.0
        assert {"tracking_error", "gain_cost"} <= set(trial["info"])
        assert trial["info"]["episode_seed"] == [7, trial["id"]]  # what the dashboard replays
        assert trial["params"] == pytest.approx(point)  # the initial points come first, in order
        assert trial["worker"] == "w1"
    # The told return is the episode replayed from (seed, trial id): reproducible.
    first = complete[0]
    replay = task.run_episode(first["params"], np.random.default_rng([7, first["id"]]))
    assert first["reward"] == pytest.approx(replay.reward)
    assert result.best_reward == max(t["reward"] for t in complete)


def test_an_episode_that_raises_becomes_a_failed_trial_and_the_worker_goes_on(
    merit_server: Any,
) -> None:
    task = RaisingPD()
    with MeritClient(merit_server.url) as client:
        ensure_study(client, task, "pd-raise", np.random.default_rng(0))
        result = run_loop(client, task, "pd-raise", episodes=3, seed=0, progress=False)
        trials = client.trials("pd-raise")
    assert len(result.failed) == 1 and len(result.told) == 2
    (failed,) = _by_state(trials, "failed")
    assert failed["id"] == result.failed[0]
    assert "RuntimeError" in failed["reason"] and "encoder stopped answering" in failed["reason"]
    assert len(_by_state(trials, "complete")) == 2
    assert not _by_state(trials, "pending")


# `merit worker pd` itself (app.cli.main), with its episodes slowed so that SIGINT lands in one:
# the marker file says "an episode is running now".
SLOW_WORKER = textwrap.dedent(
    """
    import sys, time
    from pathlib import Path
    import sim_worker.tasks.pd as pd
    from app.cli import main

    marker = Path(sys.argv[1])
    real = pd.PDTask.run_episode

    def slow(self, params, rng, heartbeat=None):
        episode = real(self, params, rng, heartbeat)
        marker.write_text("in an episode")
        time.sleep(30.0)
        return episode

    pd.PDTask.run_episode = slow
    sys.exit(main(sys.argv[2:]))
    """
)


def _env() -> dict[str, str]:
    env = {k: v for k, v in os.environ.items() if not k.startswith("MERIT_")}
    env["PYTHONPATH"] = str(REPO)
    return env


def test_ctrl_c_fails_the_trial_in_hand_and_exits_cleanly(
    merit_server: Any, tmp_path: Path
) -> None:
    script = tmp_path / "slow_worker.py"
    script.write_text(SLOW_WORKER)
    marker = tmp_path / "in-episode"
    command = [sys.executable, str(script), str(marker), "worker", "pd"]
    command += ["--server", merit_server.url, "--study", "pd-sigint", "--episodes", "5"]
    process = subprocess.Popen(
        command, env=_env(), stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True
    )
    try:
        deadline = time.monotonic() + 60.0
        while not marker.exists():
            assert process.poll() is None, process.communicate()
            assert time.monotonic() < deadline, "the worker never started an episode"
            time.sleep(0.05)
        process.send_signal(signal.SIGINT)
        _, stderr = process.communicate(timeout=30)
    finally:
        if process.poll() is None:
            process.kill()
    assert process.returncode == 130
    assert "Traceback" not in stderr
    with MeritClient(merit_server.url) as client:
        trials = client.trials("pd-sigint")
    (trial,) = trials
    assert trial["state"] == "failed" and trial["reason"] == INTERRUPTED


def test_merit_worker_command_runs_and_reports(merit_server: Any, tmp_path: Path) -> None:
    command = [sys.executable, "-m", "app.cli", "worker", "grasp", "--server", merit_server.url]
    command += ["--episodes", "3", "--seed", "1", "--name", "cli"]
    done = subprocess.run(
        command, env=_env(), capture_output=True, text=True, timeout=120, cwd=tmp_path
    )
    assert done.returncode == 0, done.stderr
    assert "3 told, 0 failed" in done.stdout
    with MeritClient(merit_server.url) as client:
        study = client.get_study("grasp")
        trials = client.trials("grasp")
    assert study["metadata"]["object"]["blade"]["radius"] == 0.075
    assert study["settings"]["preset"] == "grasp" or study["settings"].get("widths") is None
    assert [t["state"] for t in trials] == ["complete"] * 3
    assert all({"success", "reason"} <= set(t["info"]) for t in trials)


def test_render_saves_a_picture_of_the_best_episode(tmp_path: Path) -> None:
    code = textwrap.dedent(
        """
        import sys
        import numpy as np
        from sim_worker.tasks import get_task
        task = get_task("pd")
        params = task.initial_points(np.random.default_rng(0))[0]
        print(task.render(params, sys.argv[1], np.random.default_rng(0)))
        """
    )
    path = tmp_path / "pd.png"
    env = {**_env(), "MUJOCO_GL": os.environ.get("MUJOCO_GL", "egl")}
    done = subprocess.run(
        [sys.executable, "-c", code, str(path)], env=env, capture_output=True, text=True
    )
    if done.returncode != 0:
        pytest.skip(f"offscreen rendering is not available here: {done.stderr.strip()[-300:]}")
    import matplotlib.image

    pixels = matplotlib.image.imread(path)
    assert pixels.shape[:2] == (480, 640)
    assert pixels.std() > 0.01  # a picture, not a blank frame


def test_the_worker_imports_neither_sqlalchemy_nor_the_server() -> None:
    code = (
        "import sys, sim_worker.worker, sim_worker.tasks.pd, sim_worker.tasks.grasp\n"
        "print(sorted(m for m in sys.modules if m.split('.')[0] in ('sqlalchemy', 'app')\n"
        "    and m != 'app' and m.split('.')[:2] != ['app', 'client']))"
    )
    done = subprocess.run([sys.executable, "-c", code], env=_env(), capture_output=True, text=True)
    assert done.returncode == 0, done.stderr
    assert done.stdout.strip() == "[]"


def test_a_heartbeat_to_an_unreachable_server_does_not_abort_the_episode(
    capsys: pytest.CaptureFixture[str],
) -> None:
    from sim_worker.worker import HEARTBEAT_SECONDS, _Heartbeat

    # Port 9 (discard) on loopback: nothing listens, the connection is refused at once.
    client = MeritClient("http://127.0.0.1:9", retries=0, timeout=2.0)
    heartbeat = _Heartbeat(client, "pd", 1)
    heartbeat.last -= 2 * HEARTBEAT_SECONDS
    heartbeat()
    assert heartbeat.sent == 0
    assert "heartbeat for trial 1 failed" in capsys.readouterr().err


class _CountingClient:
    """Answers asks with the next trial id and accepts every tell; records nothing else."""

    def __init__(self) -> None:
        self.asked = 0

    def ask(self, study: str, worker: str | None = None) -> dict[str, Any]:
        self.asked += 1
        return {"trial_id": self.asked, "params": {"gain": 0.5}}

    def tell(self, study: str, trial_id: int, reward: float, info: Any = None) -> dict[str, Any]:
        return {}


class _Flat(PDTask):
    """The PD task's contract with an instant, constant episode."""

    def run_episode(
        self, params: Mapping[str, float], rng: np.random.Generator, heartbeat: Any = None
    ) -> Episode:
        return Episode(reward=0.5)


@pytest.mark.parametrize("pace", [0.0, 0.25])
def test_the_loop_waits_its_pace_after_each_tell(monkeypatch: Any, pace: float) -> None:
    waits: list[float] = []
    monkeypatch.setattr("sim_worker.worker.time.sleep", waits.append)
    client = _CountingClient()
    result = run_loop(client, _Flat(), "s", episodes=3, seed=0, progress=False, pace=pace)  # type: ignore[arg-type]
    assert len(result.told) == 3
    assert waits == ([pace] * 3 if pace else [])
