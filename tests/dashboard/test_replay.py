"""Episode replays: which trial, its seed, and frames that come from MuJoCo (a real simulation
in its own process, as the dashboard runs it), cached per trial."""

from __future__ import annotations

import threading

import numpy as np
import pytest
from scipy.spatial.transform import Rotation

from app.client.models import Study, Trial
from dashboard import geometry
from dashboard.replay import Replayer, episode_seed, pick_trial, replay_task, simulate
from sim_worker.tasks import get_task
from sim_worker.tasks.pd import reference

PD = get_task("pd")
PD_METADATA = PD.metadata
PD_STUDY = Study(name="arm", parameters=PD.parameters, metadata=PD_METADATA)
GAINS = dict(
    zip(
        [p["name"] for p in PD.parameters],
        [11000.0, 20000.0, 7400.0, 8000.0, 220.0, 240.0, 50.0, 70.0],
        strict=True,
    )
)


def _pd_trial(trial_id: int = 11, seed: int = 3) -> Trial:
    """A told pd trial as the server gives it, with the return its seeded episode had."""
    episode = PD.run_episode(GAINS, np.random.default_rng([seed, trial_id]))
    info = {**episode.info, "episode_seed": [seed, trial_id]}
    return Trial(id=trial_id, number=4, state="complete", params=GAINS, reward=episode.reward,
                 info=info)  # fmt: skip


def _study(name: str = "s", **fields) -> Study:
    return Study.model_validate({"name": name, **fields})


def test_the_replay_of_a_pd_trial_comes_from_mujoco_from_its_start_pose():
    trial = _pd_trial()
    replay = simulate("pd", "arm", trial)
    assert replay.seeded and replay.seed == (3, 11)
    assert replay.reward == trial.reward  # the told episode, re-simulated exactly
    assert replay.qpos_names == (
        "shoulder.qw",
        "shoulder.qx",
        "shoulder.qy",
        "shoulder.qz",
        "elbow",
    )
    # The first frame is the episode's start: the elbow at the home posture the study stores,
    # the shoulder where the 2 Hz reference starts.
    home = PD_METADATA["arm"]["home"]
    assert replay.time[0] == 0.0 and replay.qpos[0, 4] == pytest.approx(home["elbow"])
    np.testing.assert_allclose(replay.qpos[0, :4], reference(1).shoulder[0], atol=1e-6)
    # The joint angles change over time: the arm tracks the reference.
    elbow = replay.qpos[:, 4]
    assert np.ptp(elbow) > 0.2 and np.count_nonzero(np.abs(np.diff(elbow)) > 1e-4) > 50
    # The bodies are the model's geoms, and the wrist's sits where the arm's kinematics put it.
    kinds = {s.name: (s.kind, s.moving) for s in replay.shapes}
    assert kinds["upper_arm"] == ("capsule", True) and kinds["pedestal"] == ("cylinder", False)
    wrist = [s.name for s in replay.shapes].index("wrist")
    arm = geometry.arm_model(PD_METADATA)
    for frame in (0, 40):
        shoulder = Rotation.from_quat(replay.qpos[frame, :4], scalar_first=True)
        expected = geometry.arm_points(arm, shoulder, replay.qpos[frame, 4])[-1]
        np.testing.assert_allclose(replay.positions[frame, wrist], expected, atol=1e-5)
    assert not np.allclose(replay.positions[0, wrist], replay.positions[40, wrist], atol=0.01)
    assert replay.readout(0) != replay.readout(40) and "elbow 1.200 rad" in replay.readout(0)
    assert replay.index(0.0) == 0 and replay.index(replay.duration + 1) == replay.frames - 1


def test_a_trial_without_a_stored_seed_is_replayed_with_the_default_one_and_says_so():
    trial = _pd_trial().model_copy(update={"info": {}})
    assert episode_seed(trial) == ([0, 11], False)
    replay = simulate("pd", "arm", trial)
    assert not replay.seeded and "stored no seed" in replay.caption()


def test_which_studies_replay_and_which_trial():
    assert replay_task(PD_STUDY) == "pd"
    log = get_task("pd-log")
    assert replay_task(_study(parameters=log.parameters, metadata=log.metadata)) == "pd-log"
    grasp = get_task("grasp")
    assert replay_task(_study(parameters=grasp.parameters, metadata=grasp.metadata)) == "grasp"
    assert replay_task(_study(parameters=[{"name": "kp", "low": 0, "high": 1}])) is None
    other = [{"name": "kp", "low": 0, "high": 1}]
    assert replay_task(_study(parameters=other, metadata={"task": "pd"})) is None
    rows = [
        {
            "id": 1,
            "number": 0,
            "state": "complete",
            "reward": 0.2,
            "told_at": "2026-01-01T00:00:02",
        },
        {
            "id": 2,
            "number": 1,
            "state": "complete",
            "reward": 0.9,
            "told_at": "2026-01-01T00:00:01",
        },
        {"id": 3, "number": 2, "state": "pending", "reward": None},
    ]
    trials = [Trial.model_validate(row) for row in rows]
    study = _study(best=rows[1])

    def picked(mode: str, number: int | None = None) -> int | None:
        trial = pick_trial(study, trials, mode, number)
        return None if trial is None else trial.id

    assert picked("best") == 2
    assert picked("latest") == 1  # told last
    assert picked("trial number", 2) == 3
    assert picked("trial number", 7) is None
    assert pick_trial(_study(best=None), [], "best") is None


def test_the_replayer_simulates_in_the_background_once_per_trial():
    ready = threading.Event()
    replayer = Replayer(on_ready=ready.set)
    trial = _pd_trial()
    try:
        assert replayer.get("pd", "arm", trial) is None  # simulating
        assert ready.wait(120)
        first = replayer.get("pd", "arm", trial)
        assert first is not None and not isinstance(first, str)
        assert replayer.get("pd", "arm", trial) is first  # from the cache
        ready.clear()
        bad = trial.model_copy(update={"id": 12, "params": {"kp": 1.0}})
        assert replayer.get("pd", "arm", bad) is None
        assert ready.wait(120)
        assert "the replay's simulation failed" in str(replayer.get("pd", "arm", bad))
    finally:
        replayer.close()


def test_closing_the_replayer_ends_a_simulation_under_way():
    import sys
    import time

    ready = threading.Event()
    slow = [sys.executable, "-c", "import time; time.sleep(60)"]
    replayer = Replayer(on_ready=ready.set, command=slow)
    trial = Trial(id=1, number=0, state="complete", params=GAINS, reward=0.5)
    assert replayer.get("pd", "arm", trial) is None
    deadline = time.monotonic() + 30
    while replayer._process is None and time.monotonic() < deadline:
        time.sleep(0.05)
    start = time.monotonic()
    replayer.close()
    assert ready.wait(10) and time.monotonic() - start < 10  # not the minute it would sleep
