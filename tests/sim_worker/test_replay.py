"""A replay re-runs the told episode in MuJoCo: the same return, the bodies' shapes and poses."""

from __future__ import annotations

import io
import json
import math
import subprocess
import sys

import numpy as np
import pytest

from sim_worker.replay import FRAME_S, main, replay
from sim_worker.tasks import get_task
from sim_worker.tasks.pd import HOME_ELBOW, PDTask, reference

PD_GOOD = dict(
    zip(
        [p.name for p in PDTask().policy_parameters],
        [11000.0, 20000.0, 7400.0, 8000.0, 220.0, 240.0, 50.0, 70.0],
        strict=True,
    )
)
HANDLE = {"x": 0.0, "y": 0.0, "z": -0.12, "azimuth": 0.3, "elevation": 0.0, "roll": 0.0}


def test_a_pd_replay_moves_the_arm_from_its_start_and_repeats_the_told_return() -> None:
    told = get_task("pd").run_episode(PD_GOOD, np.random.default_rng([4, 17]))
    frames = replay("pd", PD_GOOD, [4, 17])
    assert frames["reward"] == told.reward  # the same seed: the same episode, bit for bit
    qpos = np.asarray(frames["qpos"])  # (F, 5): shoulder quaternion, elbow
    assert frames["qpos_names"] == [
        "shoulder.qw",
        "shoulder.qx",
        "shoulder.qy",
        "shoulder.qz",
        "elbow",
    ]
    # 1.5 s at a frame every 20 ms, the first at t = 0 (the start of the reference).
    assert len(qpos) == 76 and frames["time"][0] == 0.0
    assert frames["time"][1] == pytest.approx(FRAME_S)
    start = reference(1)
    np.testing.assert_allclose(qpos[0, :4], start.shoulder[0], atol=1e-6)
    assert qpos[0, 4] == pytest.approx(HOME_ELBOW)
    # The joints follow the 2 Hz reference: they move, by about its amplitude (0.15 rad).
    assert np.ptp(qpos[:, 4]) > 0.2
    assert np.abs(np.diff(qpos[:, 4])).max() > 1e-3
    shapes = {g["name"]: g for g in frames["geoms"]}
    assert shapes["upper_arm"]["type"] == "capsule" and shapes["upper_arm"]["moving"]
    assert shapes["pedestal"]["type"] == "cylinder" and not shapes["pedestal"]["moving"]
    assert "floor" not in shapes
    wrist = [g["name"] for g in frames["geoms"]].index("wrist")
    path = np.asarray(frames["position"])[:, wrist]  # (F, 3)
    assert np.linalg.norm(path[1:] - path[0], axis=1).max() > 0.05


def test_a_grasp_replay_closes_the_hand_and_lifts_the_paddle() -> None:
    told = get_task("grasp").run_episode(HANDLE, np.random.default_rng([0, 3]))
    frames = replay("grasp", HANDLE, [0, 3])
    assert frames["reward"] == told.reward and told.reward > 0
    names = [g["name"] for g in frames["geoms"]]
    blade = np.asarray(frames["position"])[:, names.index("blade")]
    assert blade[-1, 2] - blade[0, 2] > 0.07  # lifted
    finger = frames["qpos_names"].index("finger1_proximal")
    closing = np.asarray(frames["qpos"])[:, finger]
    assert closing[-1] - closing[0] > 0.3  # the fingers closed on it


def test_the_module_answers_json_on_stdin_and_refuses_what_it_cannot_replay() -> None:
    out = io.StringIO()
    assert main(io.StringIO(json.dumps({"task": "cartpole", "params": {}, "seed": [0]})), out) == 1
    assert "no replay for task 'cartpole'" in json.loads(out.getvalue())["error"]
    request = json.dumps({"task": "pd-log", "params": PD_GOOD, "seed": [1, 2]})
    done = subprocess.run(
        [sys.executable, "-m", "sim_worker.replay"],
        input=request,
        capture_output=True,
        text=True,
        timeout=120,
        check=True,
    )
    answer = json.loads(done.stdout)
    assert answer["task"] == "pd-log" and math.isfinite(answer["reward"])
