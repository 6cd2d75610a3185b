"""The 3D view: handles created once, then shown, hidden and updated in place.

Three layers under the scene root, one visible at a time: ``/grasp`` (the paddle and every
tried hand pose), ``/pd`` (the arm at home, the reference hand path and the best trial's
tracking) and ``/cloud`` (trials over the first three parameters, in the unit cube).
"""

from __future__ import annotations

from collections.abc import Callable, Mapping, Sequence
from typing import Any

import numpy as np
import viser

from dashboard import geometry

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
        # Anything else: trials over the first three parameters.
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
        self._task = ""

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
        for handle in (self.arm, self.joints, self.reference, self.note):
            handle.visible = task == "pd"

    def update(self, study: Mapping[str, Any], trials: Sequence[Mapping[str, Any]]) -> None:
        """Bring the layer of ``study``'s task up to date with its trials."""
        task = geometry.task_of(study)
        if (
            task == "grasp"
            and geometry.pose_layout(
                [p["name"] for p in study.get("parameters", [])], study.get("metadata") or {}
            )
            is None
        ):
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

    def _update_grasp(
        self, study: Mapping[str, Any], trials: Sequence[Mapping[str, Any]], shown: bool
    ) -> None:
        """Update the hand frames, their colours by return, the best and the pending ones."""
        if shown:
            self._paddle(study.get("metadata") or {})
        frames = geometry.hand_frames(study, trials) if shown else None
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
        for part in self._paddle_parts:
            part.visible = shown

    def _update_pd(
        self, study: Mapping[str, Any], trials: Sequence[Mapping[str, Any]], shown: bool
    ) -> None:
        """Update the arm at home, the reference hand path and the best trial's tracking."""
        if not shown:
            self.tracking.visible = False
            return
        arm = geometry.arm_model(study.get("metadata") or {})
        points = geometry.home_points(arm)
        # The pedestal from the floor to the shoulder, then the upper arm and the forearm.
        self.arm.points = geometry.path_segments(np.vstack([np.zeros(3), points]))
        self.joints.points = points
        self.joints.colors = _rgb(len(points), (40, 40, 40))
        self.reference.points = geometry.path_segments(geometry.reference_path(arm))
        best = study.get("best") or {}
        info = best.get("info") or {}
        path = geometry.tracked_path(arm, info)
        if path is not None:
            self.tracking.points = geometry.path_segments(path)
        self.tracking.visible = path is not None
        # Centred above the arm, so the panel on the right does not cover it.
        self.note.position = np.array([0.0, 0.0, float(points[:, 2].max()) + 0.3])
        self.note.text = geometry.tracking_note(best, path is not None)

    def _update_cloud(
        self, study: Mapping[str, Any], trials: Sequence[Mapping[str, Any]], shown: bool
    ) -> None:
        """Update the point cloud of trials over the first three parameters."""
        cloud = geometry.trial_cloud(study, trials) if shown else None
        has = cloud is not None and len(cloud.points) > 0
        if has:
            assert cloud is not None
            self.cloud.points = cloud.points
            self.cloud.colors = cloud.colors
        self.cloud.visible = has
