"""The 3D view: handles created once, then shown, hidden and updated in place.

Three layers under the scene root, one visible at a time: ``/grasp`` (the paddle and every
tried hand pose), ``/pd`` (the arm at home, the reference hand path and the best trial's
tracking) and ``/cloud`` (trials over the three most important parameters, in the unit cube,
each axis labelled with its parameter and range). Over the
grasp and pd layers, ``/replay`` draws one episode's bodies from the MuJoCo model's geoms
(capsules, cylinders, boxes, spheres) and moves them frame by frame; while it is shown it
stands in for the static arm or paddle.
"""

from __future__ import annotations

from collections.abc import Callable, Mapping, Sequence
from typing import Any

import numpy as np
import viser

from app.client.models import Study, Trial
from dashboard import geometry
from dashboard.replay import Replay, Shape

# Where to look from, per layer (position, look-at): the paddle is 0.25 m long, the arm 1.3 m
# tall, the cloud a unit cube.
_CAMERAS = {
    "grasp": ((0.28, -0.32, 0.18), (0.0, 0.0, -0.03)),
    "pd": ((1.5, -1.6, 1.2), (0.2, 0.0, 0.6)),
    "generic": ((2.0, -1.6, 1.6), (0.5, 0.5, 0.5)),
}

# viser refuses empty arrays for some nodes: a hidden single point stands in for "nothing".
_NOTHING = np.zeros((1, 3))
_NOTHING_SEGMENTS = np.zeros((1, 2, 3))


def _rgb(n: int, color: tuple[int, int, int]) -> np.ndarray:
    """Give (n, 3) uint8 copies of one colour."""
    return np.tile(np.asarray(color, dtype=np.uint8), (max(n, 1), 1))


class Scene:
    """The 3D handles of one viewer's page and the one method that brings them up to date."""

    def __init__(self, scene: viser.SceneApi, cameras: Callable[[], Sequence[Any]]) -> None:
        """`scene`: a browser tab's (`client.scene`), or the server's, which every tab sees;
        `cameras`: gives the cameras to point at the layer shown (the tab's, or the server's
        initial camera and every tab's)."""
        scene.set_up_direction("+z")
        self._cameras = cameras
        self.ground = scene.add_grid(
            "/ground", width=2.0, height=2.0, cell_size=0.1, section_size=0.5
        )
        # Grasp: the paddle is rebuilt only when its geometry changes (see _paddle).
        self._scene = scene
        self._paddle_key: tuple[float, ...] | None = None
        self._paddle_parts: list[Any] = []
        self._poses = geometry.HandPoses()
        self.hand_axes = scene.add_batched_axes(
            "/grasp/hands",
            batched_wxyzs=np.array([[1.0, 0.0, 0.0, 0.0]]),
            batched_positions=_NOTHING,
            axes_length=0.02,
            axes_radius=0.001,
            visible=False,
        )
        self.hand_points = scene.add_point_cloud(
            "/grasp/returns",
            _NOTHING,
            _rgb(1, geometry.FAILED_COLOR),
            point_size=0.007,
            point_shape="circle",
            visible=False,
        )
        self.pending_points = scene.add_point_cloud(
            "/grasp/pending",
            _NOTHING,
            _rgb(1, geometry.PENDING_COLOR),
            point_size=0.03,
            point_shape="sparkle",
            visible=False,
        )
        self.best_hand = scene.add_frame(
            "/grasp/best",
            axes_length=0.08,
            axes_radius=0.004,
            origin_radius=0.012,
            origin_color=geometry.BEST_COLOR,
            visible=False,
        )
        # PD: arm segments, joints, the reference hand path and the best trial's tracking.
        self.arm = scene.add_line_segments(
            "/pd/arm", _NOTHING_SEGMENTS, (60, 60, 60), thickness=0.03, visible=False
        )
        self.joints = scene.add_point_cloud(
            "/pd/joints",
            _NOTHING,
            (40, 40, 40),
            point_size=0.06,
            point_shape="circle",
            visible=False,
        )
        self.reference = scene.add_line_segments(
            "/pd/reference", _NOTHING_SEGMENTS, (120, 120, 220), thickness=0.006, visible=False
        )
        self.tracking = scene.add_line_segments(
            "/pd/tracking",
            _NOTHING_SEGMENTS,
            geometry.BEST_COLOR,
            thickness=0.008,
            visible=False,
        )
        self.note = scene.add_label(
            "/pd/note", "", position=(0.0, 0.0, 0.0), anchor="bottom-center", visible=False
        )
        # Anything else: trials over the three most important parameters, axes labelled.
        self.cube = scene.add_box(
            "/cloud/box",
            color=(120, 120, 120),
            dimensions=(1.0, 1.0, 1.0),
            wireframe=True,
            position=(0.5, 0.5, 0.5),
            visible=False,
        )
        self.cloud = scene.add_point_cloud(
            "/cloud/trials",
            _NOTHING,
            _rgb(1, geometry.FAILED_COLOR),
            point_size=0.02,
            point_shape="circle",
            visible=False,
        )
        # Each label at the middle of its axis's edge of the cube, just outside it.
        self.cloud_labels = [
            scene.add_label(
                f"/cloud/axis-{axis}", "", position=position, anchor="center-center", visible=False
            )
            for axis, position in (
                ("x", (0.5, -0.12, 0.0)),
                ("y", (-0.12, 0.5, 0.0)),
                ("z", (-0.12, -0.12, 0.5)),
            )
        ]
        # An episode's replay: the model's geoms, moved per frame (see show_replay).
        self.replay_root = scene.add_frame("/replay", show_axes=False, visible=False)
        self._replay_shapes: list[Any] = []
        self._replay_key: tuple[Shape, ...] | None = None
        self.replay: Replay | None = None
        self.frame = -1  # the replay's frame drawn, -1 for none
        self._note_of: tuple[Trial | None, bool] = (None, False)
        self._task = ""

    def _add_shape(self, index: int, shape: Shape) -> Any:
        """Add one geom as a viser node under /replay (at the origin; frames place it)."""
        name = f"/replay/{index}-{shape.name}"
        r, a, b = shape.size
        common: dict[str, Any] = {"opacity": shape.opacity if shape.opacity < 1 else None}
        if shape.kind == "capsule":
            vertices, faces = geometry.capsule_mesh(r, a)
            return self._scene.add_mesh_simple(name, vertices, faces, color=shape.color, **common)
        if shape.kind == "cylinder":
            return self._scene.add_cylinder(
                name, radius=r, height=2 * a, color=shape.color, **common
            )
        if shape.kind == "box":
            return self._scene.add_box(
                name, color=shape.color, dimensions=(2 * r, 2 * a, 2 * b), **common
            )
        scale = (1.0, a / r, b / r) if shape.kind == "ellipsoid" and r > 0 else 1.0
        return self._scene.add_icosphere(name, radius=r, color=shape.color, scale=scale, **common)

    def show_replay(self, replay: Replay | None) -> None:
        """Show `replay` at its first frame (its geoms built when they differ from the last
        one's), or, with None, hide the replay and bring back the static view."""
        self.replay, self.frame = replay, -1
        if replay is None:
            self.replay_root.visible = False
        else:
            if replay.shapes != self._replay_key:
                for handle in self._replay_shapes:
                    handle.remove()
                self._replay_shapes = [self._add_shape(i, s) for i, s in enumerate(replay.shapes)]
                self._replay_key = replay.shapes
            # A grasp is drawn in the paddle's frame: the replay's world is moved so that the
            # blade starts at the origin, among the tried hand poses.
            if replay.task == "grasp":
                blade = next((i for i, s in enumerate(replay.shapes) if s.name == "blade"), None)
                origin = replay.positions[0, blade] if blade is not None else np.zeros(3)
                self.replay_root.position = -origin
            else:
                self.replay_root.position = np.zeros(3)
            self.replay_root.visible = True
            self.show_frame(0, force=True)
        self._show(self._task or "generic")
        for part in self._paddle_parts:
            part.visible = self._task == "grasp" and replay is None
        self._write_note()

    def show_frame(self, index: int, force: bool = False) -> None:
        """Move the replay's geoms to frame `index` (the static ones only when `force`)."""
        replay = self.replay
        if replay is None or (index == self.frame and not force):
            return
        index = min(max(index, 0), replay.frames - 1)
        for g, (shape, handle) in enumerate(zip(replay.shapes, self._replay_shapes, strict=True)):
            if shape.moving or force:
                handle.position = replay.positions[index, g]
                handle.wxyz = replay.wxyzs[index, g]
        self.frame = index

    def _show(self, task: str) -> None:
        """Make only the layer of ``task`` visible and point the cameras at it."""
        if task != self._task:
            position, look_at = _CAMERAS[task]
            for camera in self._cameras():
                camera.position, camera.look_at = position, look_at
        self._task = task
        # The paddle floats in its own frame: a floor under it would only hide the handle.
        self.ground.visible = task != "grasp"
        self.cube.visible = task == "generic"
        replaying = self.replay is not None and self.replay_root.visible
        self.reference.visible = self.note.visible = task == "pd"
        # The replayed arm stands in for the static one.
        self.arm.visible = self.joints.visible = task == "pd" and not replaying

    def update(self, study: Study, trials: Sequence[Trial]) -> None:
        """Bring the layer of ``study``'s task up to date with its trials."""
        task = geometry.task_of(study)
        names = [p.name for p in study.parameters]
        if task == "grasp" and geometry.pose_layout(names, study.metadata or {}) is None:
            task = "generic"
        self._show(task)
        self._update_grasp(study, trials, task == "grasp")
        self._update_pd(study, trials, task == "pd")
        self._update_cloud(study, trials, task == "generic")

    def _paddle(self, metadata: Mapping[str, Any]) -> None:
        """Draw the paddle (blade in the x-z plane, handle down −z), once per geometry."""
        g = geometry.paddle_geometry(metadata)
        key = tuple(g.values())
        if key == self._paddle_key:
            return
        self._paddle_key = key
        for part in self._paddle_parts:
            part.remove()
        # The cylinder's axis is its local z: turn it onto y so the blade's face is x-z.
        face_y = (np.sqrt(0.5), np.sqrt(0.5), 0.0, 0.0)
        blade = self._scene.add_cylinder(
            "/grasp/paddle/blade",
            radius=g["blade_radius"],
            height=g["blade_thickness"],
            color=(190, 40, 40),
            wxyz=face_y,
        )
        handle = self._scene.add_cylinder(
            "/grasp/paddle/handle",
            radius=g["handle_radius"],
            height=g["handle_length"],
            color=(160, 110, 60),
            position=(0.0, 0.0, -g["blade_radius"] - 0.5 * g["handle_length"]),
        )
        self._paddle_parts = [blade, handle]

    def _update_grasp(self, study: Study, trials: Sequence[Trial], shown: bool) -> None:
        """Update the hand frames, their colours by return, the best and the pending ones."""
        if shown:
            self._paddle(study.metadata or {})
        frames = self._poses.frames(study, trials) if shown else None
        has = frames is not None and len(frames.positions) > 0
        if has:
            assert frames is not None
            self.hand_axes.batched_wxyzs = frames.wxyzs
            self.hand_axes.batched_positions = frames.positions
            self.hand_points.points = frames.positions
            self.hand_points.colors = frames.colors
            if frames.pending.any():
                self.pending_points.points = frames.positions[frames.pending]
                self.pending_points.colors = _rgb(int(frames.pending.sum()), geometry.PENDING_COLOR)
            if frames.best is not None:
                self.best_hand.position = frames.positions[frames.best]
                self.best_hand.wxyz = frames.wxyzs[frames.best]
        self.hand_axes.visible = has
        self.hand_points.visible = has
        self.pending_points.visible = has and bool(frames is not None and frames.pending.any())
        self.best_hand.visible = has and frames is not None and frames.best is not None
        replaying = self.replay is not None and self.replay_root.visible
        for part in self._paddle_parts:
            part.visible = shown and not replaying

    def _update_pd(self, study: Study, trials: Sequence[Trial], shown: bool) -> None:
        """Update the arm at home, the reference hand path and the best trial's tracking."""
        if not shown:
            self.tracking.visible = False
            return
        arm = geometry.arm_model(study.metadata or {})
        points = geometry.home_points(arm)
        # The pedestal from the floor to the shoulder, then the upper arm and the forearm.
        self.arm.points = geometry.path_segments(np.vstack([np.zeros(3), points]))
        self.joints.points = points
        self.joints.colors = _rgb(len(points), (40, 40, 40))
        self.reference.points = geometry.path_segments(geometry.reference_path(arm))
        best = study.best
        path = geometry.tracked_path(arm, (best.info if best is not None else None) or {})
        if path is not None:
            self.tracking.points = geometry.path_segments(path)
        self.tracking.visible = path is not None
        # Centred above the arm, so the panel on the right does not cover it.
        self.note.position = np.array([0.0, 0.0, float(points[:, 2].max()) + 0.3])
        self._note_of = (best, path is not None)
        self._write_note()

    def _write_note(self) -> None:
        """Write the pd label: what the arm and the paths are, the best trial's tracking."""
        best, has_path = self._note_of
        replaying = self.replay.number if self.replay is not None else None
        self.note.text = geometry.tracking_note(best, has_path, replaying)

    def _update_cloud(self, study: Study, trials: Sequence[Trial], shown: bool) -> None:
        """Update the point cloud of trials over the three most important parameters and the
        axes' labels (x, y, z: the most important first)."""
        cloud = geometry.trial_cloud(study, trials) if shown else None
        has = cloud is not None and len(cloud.points) > 0
        if has:
            assert cloud is not None
            self.cloud.points = cloud.points
            self.cloud.colors = cloud.colors
        self.cloud.visible = has
        labels = cloud.labels if cloud is not None else ()
        for axis, label in enumerate(self.cloud_labels):
            text = labels[axis] if axis < len(labels) else ""
            if label.text != text:
                label.text = text
            label.visible = bool(text)
