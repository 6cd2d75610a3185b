"""The 3D transforms: hand frames from grasp trials, the PD arm's kinematics, the cloud."""

from __future__ import annotations

import math
from typing import Any

import numpy as np
import pytest
from scipy.spatial.transform import Rotation

from app.client.models import Study, Trial
from dashboard import geometry


def _study(data: dict[str, Any]) -> Study:
    """The study of these JSON fields (a name if they give none)."""
    return Study.model_validate({"name": "s", **data})


def _trials(rows: list[dict[str, Any]]) -> list[Trial]:
    """The trials of these JSON fields, numbered (and given ids) in order if they have none."""
    return [
        Trial.model_validate({"id": i + 1, "number": i, "params": {}, **row})
        for i, row in enumerate(rows)
    ]


GRASP: dict[str, Any] = {
    "name": "grasp",
    "parameters": [{"name": n, "low": -1.0, "high": 1.0}
                   for n in ("x", "y", "z", "roll", "pitch", "yaw")],
    "metadata": {"task": "grasp", "object": {"blade_radius": 0.08, "handle_length": -1}},
}  # fmt: skip


def _pose(id_, state, reward, xyz, rpy):
    params = dict(zip(("x", "y", "z", "roll", "pitch", "yaw"), [*xyz, *rpy], strict=True))
    return {"id": id_, "state": state, "reward": reward, "params": params}


def test_hand_frames_place_rotate_colour_and_mark_every_pose():
    trials = [
        _pose(1, "complete", 0.2, (0.1, 0.0, 0.0), (0.0, 0.0, 0.0)),
        _pose(2, "complete", 0.8, (0.0, 0.2, 0.0), (0.0, 0.0, math.pi / 2)),
        _pose(3, "pending", None, (0.0, 0.0, 0.3), (math.pi / 2, 0.0, 0.0)),
        _pose(4, "failed", None, (0.0, 0.0, 0.0), (0.0, 0.0, 0.0)),
        {"id": 5, "state": "complete", "reward": 0.9, "params": {"x": 0.0}},  # no full pose
    ]
    frames = geometry.hand_frames(_study(GRASP), _trials(trials))
    assert frames.positions.shape == (4, 3) and frames.wxyzs.shape == (4, 4)
    np.testing.assert_allclose(frames.positions[2], [0.0, 0.0, 0.3])
    # A yaw of 90° is the quaternion (cos 45°, 0, 0, sin 45°).
    np.testing.assert_allclose(frames.wxyzs[1], [math.sqrt(0.5), 0, 0, math.sqrt(0.5)], atol=1e-12)
    np.testing.assert_allclose(frames.wxyzs[2], [math.sqrt(0.5), math.sqrt(0.5), 0, 0], atol=1e-12)
    assert frames.best == 1
    np.testing.assert_array_equal(frames.pending, [False, False, True, False])
    assert tuple(frames.colors[2]) == geometry.PENDING_COLOR
    assert tuple(frames.colors[3]) == geometry.FAILED_COLOR
    # Viridis: a higher return is brighter.
    assert frames.colors[1].astype(int).sum() > frames.colors[0].astype(int).sum()


def test_hand_poses_kept_between_polls_give_the_frames_worked_out_afresh():
    rng = np.random.default_rng(0)
    rows = [_pose(i, "complete" if i % 3 else "pending", float(rng.uniform()) if i % 3 else None,
                  rng.uniform(-1, 1, 3), rng.uniform(-1, 1, 3)) for i in range(1, 31)]  # fmt: skip
    rows.insert(5, {"id": 99, "state": "complete", "reward": 0.5, "params": {"x": 0.0}})
    trials, study = _trials(rows), _study(GRASP)
    poses = geometry.HandPoses()
    for end in (4, 12, len(trials)):  # the trials told so far, at three polls
        kept, fresh = poses.frames(study, trials[:end]), geometry.hand_frames(study, trials[:end])
        for name in ("positions", "wxyzs", "colors", "pending"):
            np.testing.assert_array_equal(getattr(kept, name), getattr(fresh, name))
        assert kept.best == fresh.best
    other = _study({**GRASP, "name": "other"})  # another study: worked out anew
    assert len(poses.frames(other, trials[:3]).positions) == 3


def test_the_best_hand_frame_of_a_cost_is_its_lowest():
    trials = _trials([_pose(1, "complete", 0.2, (0, 0, 0), (0, 0, 0)),
                      _pose(2, "complete", 0.8, (0, 0, 0), (0, 0, 0))])  # fmt: skip
    assert geometry.hand_frames(_study({**GRASP, "direction": "minimize"}), trials).best == 0
    assert geometry.hand_frames(_study(GRASP), trials).best == 1


def test_hand_frames_without_complete_trials_have_no_best():
    frames = geometry.hand_frames(
        _study(GRASP), _trials([_pose(1, "pending", None, (0, 0, 0), (0, 0, 0))])
    )
    assert frames.best is None and frames.pending.tolist() == [True]
    assert geometry.hand_frames(_study(GRASP), _trials([])).positions.shape == (0, 3)


def test_pose_layout_reads_explicit_metadata_then_names_then_order():
    names = ["a", "b", "c", "d", "e", "f"]
    explicit = {"pose": {"position": ["d", "e", "f"], "rotation": ["a", "b", "c"],
                         "rotation_kind": "rotvec"}}  # fmt: skip
    layout = geometry.pose_layout(names, explicit)
    assert layout == geometry.PoseLayout(("d", "e", "f"), ("a", "b", "c"), "rotvec")
    named = geometry.pose_layout(["hand_yaw", "hand_x", "hand_y", "hand_z", "roll", "pitch"], {})
    assert named == geometry.PoseLayout(("hand_x", "hand_y", "hand_z"),
                                        ("roll", "pitch", "hand_yaw"), "rpy")  # fmt: skip
    assert geometry.pose_layout(names, {}) == geometry.PoseLayout(
        ("a", "b", "c"), ("d", "e", "f"), "rotvec"
    )
    assert geometry.pose_layout(names[:5], {}) is None


def test_rotation_vector_layout_turns_by_the_vector_norm():
    study = {**GRASP, "parameters": [{"name": n, "low": -4, "high": 4} for n in "abcdef"],
             "metadata": {"task": "grasp"}}  # fmt: skip
    trial = {"id": 1, "state": "complete", "reward": 0.5,
             "params": {"a": 0, "b": 0, "c": 0, "d": 0.0, "e": math.pi, "f": 0.0}}  # fmt: skip
    frames = geometry.hand_frames(_study(study), _trials([trial]))
    np.testing.assert_allclose(np.abs(frames.wxyzs[0]), [0, 0, 1, 0], atol=1e-12)


def test_paddle_geometry_takes_valid_stored_values_and_defaults_the_rest():
    g = geometry.paddle_geometry(GRASP["metadata"])
    assert g["blade_radius"] == 0.08
    assert g["handle_length"] == geometry.DEFAULT_PADDLE["handle_length"]
    assert geometry.paddle_geometry({}) == geometry.DEFAULT_PADDLE


PD_METADATA = {
    "task": "pd",
    "arm": {
        "pedestal_height": 0.3,
        "link_lengths": {"upper_arm": 0.45, "forearm": 0.48},
        "wrist_offset": 0.5,
        "home": {"shoulder_quaternion": [1.0, 0.0, 0.0, 0.0], "elbow": 0.0},
    },
    "reference": {"frequency": 2.0, "shoulder_amplitude": [0.1, 0.1, 0.08],
                  "shoulder_phase": [0.0, math.pi / 2, math.pi], "elbow_amplitude": 0.15},
}  # fmt: skip


def test_arm_at_zero_angles_stands_straight_up_from_the_pedestal():
    arm = geometry.arm_model(PD_METADATA)
    np.testing.assert_allclose(
        geometry.home_points(arm), [[0, 0, 0.3], [0, 0, 0.75], [0, 0, 1.25]], atol=1e-12
    )


def test_elbow_bend_keeps_link_lengths_and_turns_the_forearm_about_y():
    arm = geometry.arm_model(PD_METADATA)
    pts = geometry.arm_points(arm, Rotation.from_euler("y", 0.3), math.pi / 2)
    assert np.linalg.norm(pts[1] - pts[0]) == pytest.approx(0.45)
    assert np.linalg.norm(pts[2] - pts[1]) == pytest.approx(0.5)
    # The elbow hinge is about y: the whole arm stays in the x-z plane.
    np.testing.assert_allclose(pts[:, 1], 0.0, atol=1e-12)
    # Shoulder pitch 0.3 then elbow 90°: the forearm points along pitch 0.3 + 90°.
    direction = (pts[2] - pts[1]) / 0.5
    np.testing.assert_allclose(direction, [math.sin(0.3 + math.pi / 2), 0,
                                           math.cos(0.3 + math.pi / 2)], atol=1e-12)  # fmt: skip


def test_reference_path_is_one_closed_period_within_reach():
    arm = geometry.arm_model(PD_METADATA)
    path = geometry.reference_path(arm, samples=50)
    assert path.shape == (50, 3)
    np.testing.assert_allclose(path[0], path[-1], atol=1e-9)
    reach = np.linalg.norm(path - arm.base, axis=1)
    assert np.all(reach <= 0.45 + 0.5 + 1e-9)
    # The motion is 3-D (phases differ), not a line: the path spans all three axes.
    assert np.all(np.ptp(path, axis=0) > 1e-3)


def test_arm_defaults_are_used_for_missing_or_broken_metadata():
    arm = geometry.arm_model({"arm": {"link_lengths": "long", "home": {"elbow": "bent"}}})
    assert arm.upper_arm == 0.45 and arm.forearm == 0.5 and arm.home_elbow == 1.2
    assert arm.base[2] == pytest.approx(0.317)


def test_tracked_path_reads_a_wrist_path_or_joint_positions():
    arm = geometry.arm_model(PD_METADATA)
    assert geometry.tracked_path(arm, {"tracking_error": 0.01}) is None
    wrist = [[0, 0, 1.0], [0, 0.1, 1.0], [0, 0.2, 0.9]]
    np.testing.assert_array_equal(geometry.tracked_path(arm, {"ee_trajectory": wrist}), wrist)
    joints = [[1, 0, 0, 0, 0.0], [1, 0, 0, 0, 0.0]]
    path = geometry.tracked_path(arm, {"joint_trajectory": joints})
    assert path is not None
    np.testing.assert_allclose(path, [[0, 0, 1.25], [0, 0, 1.25]], atol=1e-12)
    segments = geometry.path_segments(np.asarray(wrist, dtype=float))
    assert segments.shape == (2, 2, 3)
    np.testing.assert_array_equal(segments[1], [wrist[1], wrist[2]])


def test_trial_cloud_scales_the_first_three_parameters_into_the_unit_cube():
    study = {
        "parameters": [{"name": "u", "low": 0, "high": 10}, {"name": "v", "low": -1, "high": 1}]
    }
    trials = [{"id": 1, "state": "complete", "reward": 1.0, "params": {"u": 2.5, "v": 1.0}},
              {"id": 2, "state": "pending", "params": {"u": 10.0, "v": -1.0}}]  # fmt: skip
    cloud = geometry.trial_cloud(_study(study), _trials(trials))
    np.testing.assert_allclose(cloud.points, [[0.25, 1.0, 0.5], [1.0, 0.0, 0.5]])
    assert tuple(cloud.colors[1]) == geometry.PENDING_COLOR
    assert geometry.trial_cloud(_study(study), _trials([])).points.shape == (0, 3)


def test_task_of_falls_back_to_generic():
    assert geometry.task_of(_study({"metadata": {"task": "grasp"}})) == "grasp"
    assert geometry.task_of(_study({"metadata": {"task": "pd"}})) == "pd"
    assert geometry.task_of(_study({"metadata": None})) == "generic"
    assert geometry.task_of(_study({})) == "generic"


def test_tracking_note_says_what_is_drawn_and_how_well_the_best_tracks():
    (best,) = _trials([{"id": 7, "number": 7, "state": "complete", "reward": 0.61,
                        "info": {"tracking_error": 0.0123}}])  # fmt: skip
    note = geometry.tracking_note(best, has_path=False)
    assert "reference wrist path" in note and "red:" not in note
    assert note.endswith("best trial 7: return 0.61, mean tracking error 0.0123 rad")
    assert "red: the best trial's tracked wrist path" in geometry.tracking_note(best, True)
    assert geometry.tracking_note(None, False).endswith("no trial told yet")


def test_azimuth_elevation_roll_follow_the_grasp_workers_convention():
    # R = Rz(azimuth) Ry(−elevation) R0 Rz(roll); the hand's approach axis is its z.
    angles = np.array([[0.0, 0.0, 0.0], [0.0, math.pi / 2, 0.0], [math.pi / 2, 0.0, 0.0]])
    approach = geometry.pose_rotation("aer", angles).apply([0.0, 0.0, 1.0])
    # From the +x side moving along −x; from above moving down; from the +y side along −y.
    np.testing.assert_allclose(approach, [[-1, 0, 0], [0, 0, -1], [0, -1, 0]], atol=1e-12)
    # Roll turns the hand about its approach axis only.
    rolled = geometry.pose_rotation("aer", np.array([[0.3, 0.4, 1.0]]))
    plain = geometry.pose_rotation("aer", np.array([[0.3, 0.4, 0.0]]))
    np.testing.assert_allclose(rolled.apply([0, 0, 1]), plain.apply([0, 0, 1]), atol=1e-12)
    assert not np.allclose(rolled.apply([1, 0, 0]), plain.apply([1, 0, 0]))


def test_the_grasp_workers_metadata_is_read_as_it_is_written():
    tasks = pytest.importorskip("sim_worker.tasks")
    task = tasks.get_task("grasp")
    names = [p["name"] for p in task.parameters]
    layout = geometry.pose_layout(names, task.metadata)
    assert layout == geometry.PoseLayout(("x", "y", "z"), ("azimuth", "elevation", "roll"), "aer")
    paddle = geometry.paddle_geometry(task.metadata)
    blade, handle = task.metadata["object"]["blade"], task.metadata["object"]["handle"]
    assert paddle == {
        "blade_radius": blade["radius"],
        "blade_thickness": blade["thickness"],
        "handle_length": handle["length"],
        "handle_radius": handle["radius"],
    }


def test_the_pd_workers_metadata_draws_its_arm_at_home():
    tasks = pytest.importorskip("sim_worker.tasks")
    metadata = tasks.get_task("pd").metadata
    arm = geometry.arm_model(metadata)
    assert arm.base[2] == metadata["arm"]["pedestal_height"]
    assert arm.forearm == metadata["arm"]["wrist_offset"]
    assert arm.home_elbow == metadata["arm"]["home"]["elbow"]
    np.testing.assert_allclose(arm.shoulder_amplitude, metadata["reference"]["shoulder_amplitude"])


def test_trial_cloud_places_choices_by_their_place_and_log_values_on_their_scale():
    study = {
        "parameters": [
            {"name": "kp", "low": 1.0, "high": 100.0, "log": True},
            {"name": "finger", "choices": ["a", "b", "c"]},
            {"name": "x", "low": 0.0, "high": 2.0},
        ]
    }
    trials = [{"params": {"kp": 10.0, "finger": "c", "x": 0.5}, "state": "complete", "reward": 1}]
    cloud = geometry.trial_cloud(_study(study), _trials(trials))
    assert np.allclose(cloud.points, [[0.5, 1.0, 0.25]])


def test_colours_span_each_studys_own_reward_range_with_a_legend():
    # Negative returns (a gymnasium task's) all looked the same on a fixed 0-1 scale.
    trials = [{"state": "complete", "reward": r} for r in (-250.0, -120.0, -3.5)]
    trials.append({"state": "pending", "reward": None})
    colors = geometry.trial_cloud(_study({"parameters": []}), _trials(trials)).colors
    assert len({tuple(c) for c in colors[:3]}) == 3
    assert tuple(colors[0]) == tuple(geometry.reward_colors(np.array([0.0]))[0])  # the worst
    assert tuple(colors[2]) == tuple(geometry.reward_colors(np.array([1.0]))[0])  # the best
    assert tuple(colors[3]) == geometry.PENDING_COLOR
    legend = geometry.color_legend(_trials(trials))
    assert "-250 to -3.5" in legend and "return -250 (worst)" in legend
    assert "-3.5 (best)" in legend and "linear-gradient" in legend
    # A cost: the lowest is the best, so it is the yellow end.
    cost = geometry.trial_cloud(
        _study({"parameters": [], "direction": "minimize"}), _trials(trials)
    ).colors
    assert tuple(cost[0]) == tuple(colors[2])
    assert "cost -3.5 (worst)" in geometry.color_legend(_trials(trials), minimize=True)
    assert "nothing yet, no trial is complete" in geometry.color_legend([])


def test_a_capsule_mesh_is_closed_round_and_as_long_as_mujocos():
    vertices, faces = geometry.capsule_mesh(0.02, 0.1)
    assert vertices[:, 2].min() == pytest.approx(-0.12) and vertices[:, 2].max() == pytest.approx(
        0.12
    )
    assert np.hypot(vertices[:, 0], vertices[:, 1]).max() == pytest.approx(0.02)
    triangles = vertices[faces]  # (F, 3, 3)
    normals = np.cross(triangles[:, 1] - triangles[:, 0], triangles[:, 2] - triangles[:, 0])
    assert np.all(np.einsum("ij,ij->i", normals, triangles.mean(axis=1)) >= -1e-12)  # outward


def test_trial_cloud_puts_the_three_most_important_parameters_on_labelled_axes():
    # Widths 0.5, 0.1, 0.25, 1.0: importance order b, c, a, d.
    study = {
        "parameters": [
            {"name": "a", "low": 0.0, "high": 1.0},
            {"name": "b", "low": 1.0, "high": 100.0, "log": True},
            {"name": "c", "choices": ["left", "right"]},
            {"name": "d", "low": -1.0, "high": 1.0},
        ],
        "model": {"widths": {"a": 0.5, "b": 0.1, "c": 0.25, "d": 1.0}},
    }
    trials = [{"state": "complete", "reward": 1.0,
               "params": {"a": 0.25, "b": 10.0, "c": "right", "d": 0.0}}]  # fmt: skip
    cloud = geometry.trial_cloud(_study(study), _trials(trials))
    assert cloud.names == ("b", "c", "a")
    np.testing.assert_allclose(cloud.points, [[0.5, 1.0, 0.25]])
    assert cloud.labels == ("b: 1 … 100, log", "c: left … right", "a: 0 … 1")
    # Without a model (no widths yet): the first three, in their declared order.
    assert geometry.trial_cloud(_study({**study, "model": None}), _trials(trials)).names == (
        "a",
        "b",
        "c",
    )
