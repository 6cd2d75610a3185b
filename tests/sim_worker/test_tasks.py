"""The pd and grasp tasks: seeded, bounded returns, good beats bad, demonstrations by region."""

from __future__ import annotations

import math

import mujoco
import numpy as np
import pytest

from sim_worker.tasks import Episode, get_task
from sim_worker.tasks.grasp import (
    DEMONSTRATIONS,
    HANDLE_BOTTOM,
    STALL_TORQUE,
    GraspTask,
    grasp_region,
    hand_rotation,
)
from sim_worker.tasks.pd import PARAMETERS as PD_PARAMETERS
from sim_worker.tasks.pd import PDTask


@pytest.fixture(scope="module")
def pd() -> PDTask:
    return PDTask()


@pytest.fixture(scope="module")
def grasp() -> GraspTask:
    return GraspTask()


# Gains near the optimum found by a Nelder-Mead search on the task (see the README), and gains
# that let gravity win (soft) or chatter (derivative gains at their bounds).
PD_GOOD = [11000.0, 20000.0, 7400.0, 8000.0, 220.0, 240.0, 50.0, 70.0]
PD_SOFT = [200.0, 200.0, 200.0, 100.0, 10.0, 10.0, 10.0, 5.0]
PD_CHATTER = [p.high for p in PD_PARAMETERS]

SIDE_EDGE = {"x": 0.055, "y": 0.0, "z": 0.0, "azimuth": 0.0, "elevation": 0.0, "roll": 0.0}
TOP_EDGE = {"x": 0.0, "y": 0.0, "z": 0.055, "azimuth": 0.0, "elevation": math.pi / 2, "roll": 0.0}
FACE = {"x": 0.0, "y": 0.02, "z": 0.0, "azimuth": math.pi / 2, "elevation": 0.0, "roll": 0.0}


def test_get_task_names_and_unknown() -> None:
    assert get_task("pd").name == "pd"
    with pytest.raises(ValueError, match="choose one of pd, pd-log, grasp"):
        get_task("cartpole")


def test_the_log_gain_variant_starts_from_the_same_gains_on_a_log_scale(pd: PDTask) -> None:
    log = get_task("pd-log")
    assert log.name == "pd-log" and log.metadata["task"] == "pd"  # drawn as the PD arm
    for linear, logged in zip(pd.parameters, log.parameters, strict=True):
        assert logged["log"] is True and logged["high"] == linear["high"]
        assert logged["low"] == pytest.approx(linear["high"] / 1000)
    # The same clusters, clipped into the log box (a gain below its lowest is raised to it).
    ours = log.initial_points(np.random.default_rng(0))
    theirs = pd.initial_points(np.random.default_rng(0))
    for a, b in zip(ours, theirs, strict=True):
        for p in log.parameters:
            assert a[p["name"]] == max(b[p["name"]], p["low"])


@pytest.mark.parametrize("name", ["pd", "grasp"])
def test_task_contract(name: str, pd: PDTask, grasp: GraspTask) -> None:
    task = pd if name == "pd" else grasp
    names = [p["name"] for p in task.parameters]
    assert len(names) == (8 if name == "pd" else 6) and len(set(names)) == len(names)
    assert all(p["low"] < p["high"] for p in task.parameters)
    assert task.metadata["task"] == name
    points = task.initial_points(np.random.default_rng(0))
    assert len(points) == (30 if name == "pd" else 25)
    for point in points:
        task.vector(point)  # raises when a point is out of bounds or misnamed
    assert points == task.initial_points(np.random.default_rng(0))


def test_vector_rejects_bad_params(pd: PDTask) -> None:
    params = pd.as_params(PD_GOOD)
    with pytest.raises(ValueError, match="outside its bounds"):
        pd.vector({**params, "kp_elbow": -1.0})
    with pytest.raises(ValueError, match="missing"):
        pd.vector({k: v for k, v in params.items() if k != "kd_elbow"})


def test_episode_rejects_a_return_outside_the_unit_interval() -> None:
    with pytest.raises(ValueError, match=r"\[0, 1\]"):
        Episode(float("nan"))
    with pytest.raises(ValueError, match=r"\[0, 1\]"):
        Episode(1.5)


def test_pd_is_reproducible_with_a_seed(pd: PDTask) -> None:
    params = pd.as_params(PD_GOOD)
    a = pd.run_episode(params, np.random.default_rng(3))
    b = pd.run_episode(params, np.random.default_rng(3))
    c = pd.run_episode(params, np.random.default_rng(4))
    assert a == b
    assert a.reward != c.reward  # the encoder noise is seeded, so a new seed changes the return


def test_pd_good_gains_beat_soft_and_chattering_ones(pd: PDTask) -> None:
    rng = np.random.default_rng(0)
    good = pd.run_episode(pd.as_params(PD_GOOD), rng)
    soft = pd.run_episode(pd.as_params(PD_SOFT), rng)
    chatter = pd.run_episode(pd.as_params(PD_CHATTER), rng)
    assert good.reward > 0.5
    assert soft.reward < 0.05 and soft.info["tracking_error"] > 0.1
    assert chatter.reward < 0.2
    # The return is the exponential of the two documented costs.
    cost = good.info["tracking_cost"] + good.info["gain_cost"]
    assert good.reward == pytest.approx(math.exp(-cost))


def test_pd_returns_are_finite_and_in_the_unit_interval(pd: PDTask) -> None:
    rng = np.random.default_rng(1)
    low = np.array([p.low for p in PD_PARAMETERS])
    high = np.array([p.high for p in PD_PARAMETERS])
    corners = [low, high, np.r_[high[:4], low[4:]], np.r_[low[:4], high[4:]]]
    samples = [low + rng.uniform(size=8) * (high - low) for _ in range(12)]
    rewards = [pd.run_episode(pd.as_params(x), rng).reward for x in corners + samples]
    assert all(math.isfinite(r) and 0.0 <= r <= 1.0 for r in rewards)
    # Most of the gain box is poor (the paper's picture): random gains stay well below the good.
    assert np.median(rewards) < 0.3


def test_pd_initial_points_form_clusters(pd: PDTask) -> None:
    span = np.array([p.high - p.low for p in PD_PARAMETERS])
    x = np.array([pd.vector(p) for p in pd.initial_points(np.random.default_rng(5))]) / span
    groups = x.reshape(6, 5, 8)
    within = np.mean([np.linalg.norm(g - g.mean(axis=0), axis=1).mean() for g in groups])
    centres = groups.mean(axis=1)
    between = np.mean(
        [np.linalg.norm(a - b) for i, a in enumerate(centres) for b in centres[i + 1 :]]
    )
    assert within < 0.15 < between


def test_pd_heartbeat_is_called_during_an_episode(pd: PDTask) -> None:
    calls: list[int] = []
    pd.run_episode(
        pd.as_params(PD_GOOD), np.random.default_rng(0), heartbeat=lambda: calls.append(1)
    )
    assert len(calls) >= 2


def test_hand_rotation_matches_its_documented_axes() -> None:
    # Azimuth 0, elevation 0: the hand comes from +x, so its approach axis (z) points along −x.
    r = hand_rotation(0.0, 0.0, 0.0)
    np.testing.assert_allclose(r[:, 2], [-1.0, 0.0, 0.0], atol=1e-12)
    np.testing.assert_allclose(r[:, 1], [0.0, 1.0, 0.0], atol=1e-12)  # closes along the normal
    # From above: the approach axis points down.
    np.testing.assert_allclose(hand_rotation(0.3, math.pi / 2, 0.2)[:, 2], [0, 0, -1], atol=1e-12)
    # Orthogonal to the blade (azimuth π/2): the approach axis is the blade normal.
    np.testing.assert_allclose(hand_rotation(math.pi / 2, 0.0, 0.0)[:, 2], [0, -1, 0], atol=1e-12)
    r = hand_rotation(1.0, 0.4, -0.7)
    np.testing.assert_allclose(r.T @ r, np.eye(3), atol=1e-12)


def test_grasp_demonstrations_hit_their_three_regions(grasp: GraspTask) -> None:
    for seed in (0, 1):
        regions = [grasp_region(p) for p in grasp.initial_points(np.random.default_rng(seed))]
        assert {r: regions.count(r) for r in set(regions)} == DEMONSTRATIONS
        assert regions == [k for k, n in DEMONSTRATIONS.items() for _ in range(n)]


def test_grasp_is_reproducible_with_a_seed(grasp: GraspTask) -> None:
    a = grasp.run_episode(SIDE_EDGE, np.random.default_rng(2))
    b = grasp.run_episode(SIDE_EDGE, np.random.default_rng(2))
    assert a == b


def test_grasp_good_pose_lifts_and_face_pose_fails(grasp: GraspTask) -> None:
    rng = np.random.default_rng(0)
    edge = [grasp.run_episode(SIDE_EDGE, rng) for _ in range(4)]
    assert all(e.info["success"] for e in edge)
    assert np.mean([e.reward for e in edge]) > 0.8
    assert all(e.info["lift_height"] > 0.07 for e in edge)
    # Against the blade's face the fingers cannot reach round: a collision on the approach.
    face = grasp.run_episode(FACE, rng)
    assert face.reward == 0.0 and not face.info["success"]
    assert "approach" in face.info["reason"]


@pytest.mark.parametrize("pose", [SIDE_EDGE, TOP_EDGE], ids=["side edge", "top edge"])
def test_grasp_edge_pinch_holds_the_paddle_without_slipping(grasp: GraspTask, pose: dict) -> None:
    # A Barrett hand pinching an 0.17 kg bat's blade does not let it slip: under the pose noise
    # the paddle moves less than 1 mm and 1 degree in the hand while lifted 10 cm and held. The
    # soft grip this replaced (torque-source fingers, point contacts, creeping friction) let it
    # move 3.7 mm and 3.2 degrees on the side edge.
    rng = np.random.default_rng(1)
    for e in [grasp.run_episode(pose, rng) for _ in range(4)]:
        assert e.info["success"], e.info["reason"]
        assert e.info["slip"] < 0.001
        assert e.info["rotation"] < math.radians(1.0)
        assert e.info["finger_motion"] < 0.05
        assert e.reward > 0.85


def test_grasp_fingers_stall_at_a_barrett_force_and_hold(grasp: GraspTask) -> None:
    data = mujoco.MjData(grasp.model)
    result = grasp.simulate(grasp.vector(SIDE_EDGE), np.random.default_rng(0), data=data)
    assert result["success"]
    m = grasp.model
    force = np.zeros(6)
    normal = {1: 0.0, 2: 0.0, 3: 0.0}
    for i, c in enumerate(data.contact[: data.ncon]):
        bodies = {
            mujoco.mj_id2name(m, mujoco.mjtObj.mjOBJ_BODY, m.geom_bodyid[g])
            for g in (c.geom1, c.geom2)
        }
        if "paddle" in bodies:
            mujoco.mj_contactForce(m, data, i, force)
            for k in normal:
                if any(b.startswith(f"finger{k}_") for b in bodies if b):
                    normal[k] += force[0]
    # Fingers 1 and 2 each press with about the Barrett's 15 N; the opposing finger, held by its
    # worm gear, carries both (the motors stall, the gear holds beyond the stall torque).
    assert 8.0 < normal[1] < 25.0 and 8.0 < normal[2] < 25.0
    assert normal[3] == pytest.approx(normal[1] + normal[2], rel=0.2)
    proximal = data.actuator_force[0::2]
    assert proximal[0] == pytest.approx(STALL_TORQUE[0], rel=0.2)
    assert proximal[2] > 1.5 * STALL_TORQUE[0]


def test_grasp_at_the_middle_of_the_handle_scores_low(grasp: GraspTask) -> None:
    # The hand spans more than the 7 cm of handle above the stand (the paper: handle grasps
    # succeed a few times, with low reward, because of the hand's size).
    rng = np.random.default_rng(0)
    rewards = [
        grasp.run_episode(
            {"x": 0.0, "y": 0.0, "z": -0.125, "azimuth": a, "elevation": 0.0, "roll": 0.0}, rng
        ).reward
        for a in np.linspace(-math.pi, math.pi, 6, endpoint=False)
    ]
    assert np.mean(rewards) < 0.3


def test_grasp_misses_and_collisions_return_zero(grasp: GraspTask) -> None:
    rng = np.random.default_rng(0)
    # Grasp centre in empty air beside the blade: nothing is lifted.
    air = grasp.run_episode({**SIDE_EDGE, "x": 0.12, "z": 0.10}, rng)
    assert air.reward == 0.0 and air.info["reason"] == "the paddle dropped"
    # From below through the table.
    below = {**SIDE_EDGE, "x": 0.0, "z": HANDLE_BOTTOM + 0.005, "elevation": -0.3}
    assert grasp.run_episode(below, rng).reward == 0.0


def test_grasp_returns_are_finite_and_in_the_unit_interval(grasp: GraspTask) -> None:
    rng = np.random.default_rng(4)
    low = np.array([p["low"] for p in grasp.parameters])
    high = np.array([p["high"] for p in grasp.parameters])
    rewards = [
        grasp.run_episode(grasp.as_params(low + rng.uniform(size=6) * (high - low)), rng).reward
        for _ in range(15)
    ]
    assert all(math.isfinite(r) and 0.0 <= r <= 1.0 for r in rewards)


def test_grasp_widths_are_fitted_on_the_demonstrated_poses(grasp: GraspTask) -> None:
    widths = grasp.settings["widths"]
    assert len(widths) == 6 and all(0.0 < w < 1.0 for w in widths)
    low = np.array([p["low"] for p in grasp.parameters])
    span = np.array([p["high"] for p in grasp.parameters]) - low
    X = np.array([grasp.vector(p) for p in grasp.initial_points(np.random.default_rng(0))]) - low
    spread = (X / span).std(axis=0)
    np.testing.assert_allclose(widths, 1.06 * spread * 25**-0.2, atol=1e-4)  # Silverman's rule
