"""The paper's grasp-learning task (Sec. III-C): the 6-D pose of a three-fingered hand on a paddle.

Scene. A table-tennis paddle (blade: a disc of radius 0.075 m and thickness 0.010 m, 0.12 kg;
handle: a cylinder of radius 0.014 m and length 0.10 m, 0.05 kg) stands upright, handle down,
in a socket on a table. A Barrett-like hand — a palm and three two-link fingers, fingers 1 and
2 side by side and finger 3 opposing them — hangs from a mocap body through a weld, so the
worker moves it like an arm would. As on the Barrett BH8, each finger's motor closes it until
its torque stalls (about 15 N at the fingertip) and a non-backdrivable worm gear then holds
it; the fingers have rubber pads (μ = 1, torsional and rolling friction of a 1 cm contact
patch) and MuJoCo's noslip pass stops soft friction from creeping (see the constants).

Object frame (the paddle's, as the vision system reports it): origin at the blade's centre,
x in the blade's plane (horizontal), y along the blade's normal, z up the paddle from the handle
to the blade. The handle spans z ∈ [−0.175, −0.075]; the socket holds its lowest 0.03 m.

Hand frame: origin at the grasp centre, 0.06 m in front of the palm on the approach axis; z is
the approach direction (out of the palm), fingers 1 and 2 are spread along x, and the fingers
close along y.

Policy: x, y, z (m) of the grasp centre in the object frame, and the hand's orientation
R = Rz(azimuth) · Ry(−elevation) · R0 · Rz(roll). R0 is the hand coming from the object's +x
side, moving along −x, fingers spread along the object's z and closing along its y; azimuth
turns the side the hand comes from about the object's z, elevation lifts it towards coming from
above (π/2), roll turns the hand about its approach axis.

Episode. The paddle's pose is "estimated" with noise (σ = 3 mm per axis, 2° per axis, as from
stereo vision) and its placement varies (the stand moves ±5 mm, the paddle turns ±3° in the
socket); the hand starts 0.10 m back along its approach axis from the grasp pose computed from
the estimate, approaches in 0.3 s, closes its fingers in 0.4 s, lifts 0.10 m in 0.5 s and holds
0.3 s.

Return. 0 when the grasp fails: the hand starts inside something, touches the table or the
stand, or pushes the paddle more than 1 cm / 10° before its fingers close (a collision on the
approach), or the paddle is not lifted (its centre ends less than 7 cm higher) or drops.
Otherwise R = exp(−(slip / 2 cm + rotation / 0.2 rad + finger motion / 0.5 rad)) ∈ (0, 1], from
how much the paddle moves relative to the palm and how much the finger joints move, from the
start of the lift to the end of the hold. The scales are a pick-and-place tolerance: an object
that stays within a few millimetres and degrees in the hand scores about 0.7 or more, the level
the paper calls suitable for pick-and-place.
"""

from __future__ import annotations

import math
from collections.abc import Mapping
from dataclasses import dataclass
from typing import Any

import mujoco
import numpy as np

from app.client.tasks import GRASP_R0, grasp_orientation
from sim_worker.tasks._base import Episode, Heartbeat, Observer, Parameter, Task
from sim_worker.tasks._render import save_frame

# Paddle (m, kg): a standard table-tennis bat.
BLADE_RADIUS = 0.075
BLADE_THICKNESS = 0.010
BLADE_MASS = 0.12
HANDLE_RADIUS = 0.014
HANDLE_LENGTH = 0.10
HANDLE_MASS = 0.05
HANDLE_BOTTOM = -(BLADE_RADIUS + HANDLE_LENGTH)  # z of the handle's end in the object frame

# Stand and table.
TABLE_HEIGHT = 0.75
SOCKET_DEPTH = 0.03
SOCKET_CLEARANCE = 0.0015
STAND_POSITION = (0.0, 0.0)  # nominal (x, y) of the socket on the table

# Barrett-like hand (m): palm half-sizes, finger bases, link lengths, grasp centre.
PALM_HALF = (0.045, 0.045, 0.015)
FINGER_BASES = ((0.025, 0.03), (-0.025, 0.03), (0.0, -0.03))  # (x, y) on the palm face
PROXIMAL_LENGTH = 0.07
DISTAL_LENGTH = 0.055
FINGER_RADIUS = 0.01
GRASP_CENTRE = 0.06  # distance of the hand frame's origin in front of the palm
FINGER_OPEN = -0.2  # rad, proximal joints open slightly outwards
FINGER_CLOSED = 1.8  # rad, the target; contact stops the fingers before

# Finger drive, like the Barrett BH8's: a motor behind a non-backdrivable worm gear per finger.
# The motor closes a joint at FINGER_SPEED until its torque reaches the stall torque (about
# 15 N at the fingertip: 1.5 N m over the proximal's ~0.1 m lever, 0.8 N m over the distal's
# 0.055 m), then stops; the worm gear then holds the joint where it is, so a load on the finger
# meets the drive train's stiffness (about 10 kN/m at the fingertip, a geared drive; our
# estimate, not a datasheet figure) up to the gear's holding torque, instead of a torque source
# that gives way.
FINGER_SPEED = (FINGER_CLOSED - FINGER_OPEN) / 0.4  # rad/s
STALL_TORQUE = (1.5, 0.8)  # N m, proximal and distal
DRIVE_STIFFNESS = (100.0, 40.0)  # N m/rad, proximal and distal
HOLDING_TORQUE = 5.0  # N m, what the worm gear holds before the model lets it slip

# Finger pads: rubber, μ = 1.0 against the bat's rubber and wood. A pad pressed flat makes a
# patch about 1 cm long, not a point: it resists twisting about the contact normal (torsional
# friction ≈ (2/3) μ a with a = 5 mm) and pivoting of the blade between the fingers (rolling
# friction, up to the patch's half-length), so the contacts have condim 6.
PAD_FRICTION = "1.0 0.0035 0.003"  # sliding (1), torsional (m), rolling (m)

# Episode timing (s) and motion (m).
TIMESTEP = 0.002
# MuJoCo's soft friction lets a held object creep under a steady load (no static friction);
# the noslip pass after the main solver removes that creep, as dry friction has none.
NOSLIP_ITERATIONS = 5
PRE_GRASP = 0.10
APPROACH_TIME = 0.3
CLOSE_TIME = 0.4
SETTLE_TIME = 0.1
LIFT_TIME = 0.5
HOLD_TIME = 0.3
LIFT_HEIGHT = 0.10

# Noise: pose estimation from stereo vision and the paddle's placement in its stand.
ESTIMATE_POSITION_NOISE = 0.003
ESTIMATE_ANGLE_NOISE = math.radians(2.0)
PLACEMENT_SHIFT = 0.005
PLACEMENT_YAW = math.radians(3.0)

# Failure thresholds and reward scales.
APPROACH_PUSH = 0.01  # m
APPROACH_TILT = math.radians(10.0)
MIN_LIFT = 0.07  # m
SLIP_SCALE = 0.02  # m
ROTATION_SCALE = 0.2  # rad
FINGER_SCALE = 0.5  # rad, summed over the six finger joints

PARAMETERS = (
    Parameter("x", -0.12, 0.12, "m"),
    Parameter("y", -0.06, 0.06, "m"),
    Parameter("z", -0.17, 0.10, "m"),
    Parameter("azimuth", -math.pi, math.pi, "rad"),
    Parameter("elevation", -0.3, math.pi / 2, "rad"),
    Parameter("roll", -math.pi / 2, math.pi / 2, "rad"),
)

# Demonstrations: how many in each region (Sec. III-C: handle the most, edge about 20 %).
DEMONSTRATIONS = {"handle": 13, "edge": 5, "orthogonal": 7}


def _finger(index: int, x: float, y: float) -> str:
    """Give the MJCF of one two-link finger based at (x, y) on the palm face."""
    # Fingers on the +y side close towards −y (about +x), the opposing one towards +y.
    axis = "1 0 0" if y > 0 else "-1 0 0"
    r = FINGER_RADIUS
    return f"""
      <body name="finger{index}_proximal" pos="{x} {y} 0">
        <joint name="finger{index}_proximal" axis="{axis}" range="-0.5 2.2" damping="0.05"
               armature="0.001"/>
        <geom type="capsule" fromto="0 0 0 0 0 {PROXIMAL_LENGTH}" size="{r}" mass="0.08"
              friction="{PAD_FRICTION}" condim="6" rgba="0.25 0.25 0.28 1"/>
        <body name="finger{index}_distal" pos="0 0 {PROXIMAL_LENGTH}">
          <joint name="finger{index}_distal" axis="{axis}" range="0 1.6" damping="0.05"
                 armature="0.001"/>
          <geom type="capsule" fromto="0 0 0 0 0 {DISTAL_LENGTH}" size="{r}" mass="0.05"
                friction="{PAD_FRICTION}" condim="6" rgba="0.25 0.25 0.28 1"/>
        </body>
      </body>"""


def _mjcf() -> str:
    """Give the MJCF of the table, the stand, the paddle and the Barrett-like hand."""
    socket_half = HANDLE_RADIUS + SOCKET_CLEARANCE
    wall = 0.006
    plate = 0.01
    socket_top = TABLE_HEIGHT + plate + SOCKET_DEPTH
    walls = "".join(
        f'<geom type="box" pos="{px} {py} {TABLE_HEIGHT + plate + SOCKET_DEPTH / 2}" '
        f'size="{sx} {sy} {SOCKET_DEPTH / 2}" rgba="0.45 0.3 0.2 1"/>'
        for px, py, sx, sy in (
            (socket_half + wall / 2, 0, wall / 2, socket_half + wall),
            (-socket_half - wall / 2, 0, wall / 2, socket_half + wall),
            (0, socket_half + wall / 2, socket_half, wall / 2),
            (0, -socket_half - wall / 2, socket_half, wall / 2),
        )
    )
    fingers = "".join(_finger(i + 1, x, y) for i, (x, y) in enumerate(FINGER_BASES))
    paddle_z = TABLE_HEIGHT + plate - HANDLE_BOTTOM
    handle_centre = -(BLADE_RADIUS + HANDLE_LENGTH / 2)
    px, py, pz = PALM_HALF
    # Every finger has the same motor; the opposing one ends up carrying twice the load of
    # each of the other two because its worm gear holds while they push the object against it.
    h = HOLDING_TORQUE
    actuators = "".join(
        f'<position joint="finger{i}_{link}" kp="{k}" dampratio="1" forcerange="-{h} {h}"/>'
        for i in (1, 2, 3)
        for link, k in zip(("proximal", "distal"), DRIVE_STIFFNESS, strict=True)
    )
    return f"""
<mujoco model="paddle_grasp">
  <compiler angle="radian" autolimits="true"/>
  <option timestep="{TIMESTEP}" integrator="implicitfast" cone="elliptic"
          noslip_iterations="{NOSLIP_ITERATIONS}"/>
  <visual><global offwidth="640" offheight="480"/></visual>
  <default><geom solref="0.004 1" solimp="0.95 0.99 0.001"/></default>
  <worldbody>
    <light pos="0.6 -0.6 2.2" dir="-0.3 0.3 -1"/>
    <geom name="floor" type="plane" size="2 2 0.1" rgba="0.85 0.85 0.85 1"/>
    <body name="table">
      <geom name="table" type="box" pos="0 0 {TABLE_HEIGHT / 2}"
            size="0.4 0.4 {TABLE_HEIGHT / 2}" rgba="0.6 0.5 0.4 1"/>
    </body>
    <body name="stand" mocap="true" pos="{STAND_POSITION[0]} {STAND_POSITION[1]} 0">
      <geom name="stand_plate" type="box" pos="0 0 {TABLE_HEIGHT + plate / 2}"
            size="0.04 0.04 {plate / 2}" rgba="0.45 0.3 0.2 1"/>
      {walls}
      <site name="socket_top" pos="0 0 {socket_top}"/>
    </body>
    <body name="paddle" pos="{STAND_POSITION[0]} {STAND_POSITION[1]} {paddle_z}">
      <freejoint name="paddle"/>
      <geom name="blade" type="cylinder" size="{BLADE_RADIUS} {BLADE_THICKNESS / 2}"
            quat="0.7071068 0.7071068 0 0" mass="{BLADE_MASS}" friction="1.0 0.001 0.0001"
            condim="4" rgba="0.8 0.1 0.1 1"/>
      <geom name="handle" type="cylinder" size="{HANDLE_RADIUS} {HANDLE_LENGTH / 2}"
            pos="0 0 {handle_centre}" mass="{HANDLE_MASS}" friction="0.7 0.001 0.0001"
            condim="4" rgba="0.75 0.6 0.4 1"/>
    </body>
    <body name="hand_target" mocap="true" pos="0 0.6 1.4"/>
    <body name="palm" pos="0 0.6 1.4" gravcomp="1">
      <freejoint name="palm"/>
      <geom name="palm" type="box" pos="0 0 {-pz}" size="{px} {py} {pz}" mass="0.6"
            rgba="0.35 0.35 0.4 1"/>
      {fingers}
    </body>
  </worldbody>
  <contact>
    <exclude body1="table" body2="stand"/>
  </contact>
  <equality>
    <weld body1="palm" body2="hand_target" solref="0.01 1"/>
  </equality>
  <actuator>{actuators}</actuator>
</mujoco>
"""


def _rz(angle: float) -> np.ndarray:
    """Give the rotation matrix about z by `angle`."""
    c, s = math.cos(angle), math.sin(angle)
    return np.array([[c, -s, 0.0], [s, c, 0.0], [0.0, 0.0, 1.0]])


def _ry(angle: float) -> np.ndarray:
    """Give the rotation matrix about y by `angle`."""
    c, s = math.cos(angle), math.sin(angle)
    return np.array([[c, 0.0, s], [0.0, 1.0, 0.0], [-s, 0.0, c]])


# R0: the hand comes from the object's +x side (palm z = −x), fingers spread along the
# object's z (palm x = z) and close along its y (palm y = y); the dashboard reads it from the
# study's metadata.
_R0 = np.array(GRASP_R0)


def hand_rotation(azimuth: float, elevation: float, roll: float) -> np.ndarray:
    """Give the hand's rotation in the object frame, Rz(azimuth) Ry(−elevation) R0 Rz(roll)."""
    return _rz(azimuth) @ _ry(-elevation) @ _R0 @ _rz(roll)


def _rotvec_matrix(vector: np.ndarray) -> np.ndarray:
    """Give the rotation matrix of a rotation vector."""
    quat = np.zeros(4)
    angle = float(np.linalg.norm(vector))
    axis = vector / angle if angle > 0 else np.array([1.0, 0.0, 0.0])
    mujoco.mju_axisAngle2Quat(quat, axis, angle)
    matrix = np.zeros(9)
    mujoco.mju_quat2Mat(matrix, quat)
    return matrix.reshape(3, 3)


def _quat(matrix: np.ndarray) -> np.ndarray:
    """Give the unit quaternion (w, x, y, z) of a rotation matrix."""
    quat = np.zeros(4)
    mujoco.mju_mat2Quat(quat, matrix.reshape(9))
    return quat


def _angle_between(a: np.ndarray, b: np.ndarray) -> float:
    """Give the angle (rad) of the rotation that takes rotation matrix a to b."""
    cosine = (np.trace(a.T @ b) - 1.0) / 2.0
    return math.acos(max(-1.0, min(1.0, cosine)))


@dataclass(frozen=True)
class Pose:
    """A rigid pose: position (3,) and rotation matrix (3, 3)."""

    position: np.ndarray
    rotation: np.ndarray

    def compose(self, other: Pose) -> Pose:
        """Give self ∘ other (other expressed in self's frame)."""
        return Pose(self.position + self.rotation @ other.position, self.rotation @ other.rotation)


def grasp_region(point: Mapping[str, float]) -> str:
    """Give the region of a grasp from its geometry: handle, edge, orthogonal or other."""
    approach = hand_rotation(point["azimuth"], point["elevation"], point["roll"])[:, 2]
    on_handle = point["z"] < -BLADE_RADIUS and math.hypot(point["x"], point["y"]) < HANDLE_RADIUS
    if on_handle and abs(approach[2]) < 0.5:
        return "handle"  # around the handle, coming more from the side than from above
    if abs(approach[1]) > 0.9:
        return "orthogonal"  # coming along the blade's normal, at its face
    radial = math.hypot(point["x"], point["z"])
    if point["z"] > -BLADE_RADIUS and BLADE_RADIUS - 0.04 < radial < BLADE_RADIUS + 0.03:
        return "edge"  # the grasp centre within a few cm of the blade's rim, not at its face
    return "other"


def demonstration_widths(task: Task, seed: int = 0) -> list[float]:
    """Give kernel widths (unit box) fitted on the demonstrated poses, one per parameter.

    The paper optimises W "on these initial poses": here Silverman's rule, ℓ_d = 1.06 s_d n^(-1/5)
    with s_d the spread of the n = 25 demonstrations along parameter d, so a width is the scale
    on which the demonstrations themselves vary. The demonstrations are drawn with a fixed seed:
    their jitter changes the widths by a few per cent, their three regions set them.
    """
    low = np.array([p["low"] for p in task.parameters])
    high = np.array([p["high"] for p in task.parameters])
    X = (
        np.array([task.vector(p) for p in task.initial_points(np.random.default_rng(seed))]) - low
    ) / (high - low)  # (n, d)
    widths = 1.06 * X.std(axis=0) * len(X) ** -0.2
    return [round(float(w), 4) for w in widths]


class GraspTask(Task):
    """The paper's grasp task (Sec. III-C): a hand pose in the frame of a table-tennis paddle."""

    name = "grasp"
    policy_parameters = PARAMETERS

    def __init__(self) -> None:
        self.model = mujoco.MjModel.from_xml_string(_mjcf())
        m = self.model
        self._paddle = mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_BODY, "paddle")
        self._palm = mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_BODY, "palm")
        self._target = int(
            m.body_mocapid[mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_BODY, "hand_target")]
        )
        self._stand = int(m.body_mocapid[mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_BODY, "stand")])
        paddle_joint = mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_JOINT, "paddle")
        palm_joint = mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_JOINT, "palm")
        self._paddle_q = int(m.jnt_qposadr[paddle_joint])
        self._palm_q = int(m.jnt_qposadr[palm_joint])
        self._finger_q = np.array(
            [
                m.jnt_qposadr[mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_JOINT, f"finger{i}_{link}")]
                for i in (1, 2, 3)
                for link in ("proximal", "distal")
            ]
        )
        hand_bodies = {self._palm} | {
            mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_BODY, f"finger{i}_{link}")
            for i in (1, 2, 3)
            for link in ("proximal", "distal")
        }
        self._hand_geoms = {g for g in range(m.ngeom) if int(m.geom_bodyid[g]) in hand_bodies}
        self._paddle_geoms = {g for g in range(m.ngeom) if int(m.geom_bodyid[g]) == self._paddle}
        self._home_paddle = np.array(m.body_pos[self._paddle])

    @property
    def settings(self) -> dict[str, Any]:
        """Give the "grasp" preset with the kernel widths fitted on the demonstrated poses."""
        return {"preset": "grasp", "widths": demonstration_widths(self)}

    @property
    def metadata(self) -> dict[str, Any]:
        """Give the paddle's geometry (object frame) and the hand's, for the dashboard."""
        return {
            "task": "grasp",
            "object": {
                "name": "table-tennis paddle",
                "frame": "origin at the blade centre; x in the blade plane, y the blade normal, "
                "z from the handle to the blade",
                "blade": {
                    "radius": BLADE_RADIUS,
                    "thickness": BLADE_THICKNESS,
                    "centre": [0, 0, 0],
                    "normal": [0, 1, 0],
                    "mass": BLADE_MASS,
                },
                "handle": {
                    "radius": HANDLE_RADIUS,
                    "length": HANDLE_LENGTH,
                    "centre": [0, 0, -(BLADE_RADIUS + HANDLE_LENGTH / 2)],
                    "axis": [0, 0, 1],
                    "mass": HANDLE_MASS,
                },
                "socket_depth": SOCKET_DEPTH,
            },
            "hand": {
                "palm_half_sizes": list(PALM_HALF),
                "finger_bases": [list(b) for b in FINGER_BASES],
                "link_lengths": [PROXIMAL_LENGTH, DISTAL_LENGTH],
                "grasp_centre": GRASP_CENTRE,
                "frame": "z the approach direction, fingers 1-2 spread along x, closing along y; "
                "origin at the grasp centre, the palm face at z = -grasp_centre",
            },
            "orientation": grasp_orientation(),
        }

    def initial_points(self, rng: np.random.Generator) -> list[dict[str, float]]:
        """Give the 25 demonstrated grasps: handle (13), blade edge (5), orthogonal (7)."""
        points: list[np.ndarray] = []
        for _ in range(DEMONSTRATIONS["handle"]):
            # Around the handle, from any side, fingers along the handle, closing across it.
            points.append(
                np.array(
                    [
                        rng.normal(0.0, 0.004),
                        rng.normal(0.0, 0.004),
                        rng.uniform(-0.14, -0.10),
                        rng.uniform(-math.pi, math.pi),
                        rng.normal(0.0, 0.1),
                        rng.normal(0.0, 0.15),
                    ]
                )
            )
        for k in range(DEMONSTRATIONS["edge"]):
            if k < 2:  # from above, pinching the blade's top edge
                points.append(
                    np.array(
                        [
                            rng.normal(0.0, 0.02),
                            rng.normal(0.0, 0.003),
                            BLADE_RADIUS - 0.02 + rng.normal(0.0, 0.005),
                            rng.normal(0.0, 0.1),
                            math.pi / 2 - abs(rng.normal(0.0, 0.1)),
                            rng.normal(0.0, 0.1),
                        ]
                    )
                )
            else:  # from the side, pinching the blade's side edge
                side = 1.0 if k % 2 == 0 else -1.0
                points.append(
                    np.array(
                        [
                            side * (BLADE_RADIUS - 0.02) + rng.normal(0.0, 0.005),
                            rng.normal(0.0, 0.003),
                            rng.normal(0.0, 0.02),
                            0.0 if side > 0 else math.pi - 0.05,
                            rng.normal(0.0, 0.1),
                            rng.normal(0.0, 0.1),
                        ]
                    )
                )
        for _ in range(DEMONSTRATIONS["orthogonal"]):
            side = 1.0 if rng.uniform() < 0.5 else -1.0
            points.append(
                np.array(
                    [
                        rng.normal(0.0, 0.02),
                        side * 0.02 + rng.normal(0.0, 0.004),
                        rng.normal(0.0, 0.02),
                        side * math.pi / 2 + rng.normal(0.0, 0.1),
                        rng.normal(0.0, 0.1),
                        rng.uniform(-math.pi / 2, math.pi / 2),
                    ]
                )
            )
        return [self.as_params(self.clip(p)) for p in points]

    def grasp_pose(self, x: np.ndarray) -> Pose:
        """Give the hand frame's pose in the object frame for a policy vector."""
        return Pose(x[:3].copy(), hand_rotation(x[3], x[4], x[5]))

    def _palm_pose(self, hand: Pose, back: float) -> Pose:
        """Give the palm body's pose for a hand-frame pose, moved `back` along the approach axis."""
        offset = np.array([0.0, 0.0, -(GRASP_CENTRE + back)])
        return Pose(hand.position + hand.rotation @ offset, hand.rotation)

    def _set_target(self, data: mujoco.MjData, pose: Pose) -> None:
        """Move the mocap target (and so the palm) to `pose`."""
        data.mocap_pos[self._target] = pose.position
        data.mocap_quat[self._target] = _quat(pose.rotation)

    def _paddle_pose(self, data: mujoco.MjData) -> Pose:
        """Give the paddle's current pose in the world."""
        return Pose(
            np.array(data.xpos[self._paddle]), np.array(data.xmat[self._paddle]).reshape(3, 3)
        )

    def _hand_contacts(self, data: mujoco.MjData) -> tuple[bool, bool]:
        """Give (hand touches the table or stand, hand touches the paddle)."""
        environment = paddle = False
        for c in data.contact[: data.ncon]:
            g1, g2 = int(c.geom1), int(c.geom2)
            if (g1 in self._hand_geoms) == (g2 in self._hand_geoms):
                continue
            other = g2 if g1 in self._hand_geoms else g1
            if other in self._paddle_geoms:
                paddle = True
            else:
                environment = True
        return environment, paddle

    def _place(self, data: mujoco.MjData, rng: np.random.Generator) -> Pose:
        """Place the stand and paddle with the placement noise; give the paddle's true pose."""
        shift = rng.uniform(-PLACEMENT_SHIFT, PLACEMENT_SHIFT, size=2)
        yaw = rng.uniform(-PLACEMENT_YAW, PLACEMENT_YAW)
        data.mocap_pos[self._stand] = [shift[0], shift[1], 0.0]
        data.mocap_quat[self._stand] = _quat(_rz(yaw))
        position = self._home_paddle + np.array([shift[0], shift[1], 0.0])
        data.qpos[self._paddle_q : self._paddle_q + 3] = position
        data.qpos[self._paddle_q + 3 : self._paddle_q + 7] = _quat(_rz(yaw))
        return Pose(position, _rz(yaw))

    def simulate(
        self,
        x: np.ndarray,
        rng: np.random.Generator,
        heartbeat: Heartbeat | None = None,
        data: mujoco.MjData | None = None,
        observe: Observer | None = None,
    ) -> dict[str, Any]:
        """Give the measurements of one grasp attempt with the policy vector x; `observe` is
        called with the state at the start and after every step (a replay's recorder)."""
        m = self.model
        data = mujoco.MjData(m) if data is None else data
        mujoco.mj_resetData(m, data)
        true_pose = self._place(data, rng)
        estimate = Pose(
            true_pose.position + rng.normal(0.0, ESTIMATE_POSITION_NOISE, size=3),
            true_pose.rotation @ _rotvec_matrix(rng.normal(0.0, ESTIMATE_ANGLE_NOISE, size=3)),
        )
        hand = estimate.compose(self.grasp_pose(x))
        start = self._palm_pose(hand, PRE_GRASP)
        goal = self._palm_pose(hand, 0.0)
        self._set_target(data, start)
        data.qpos[self._palm_q : self._palm_q + 3] = start.position
        data.qpos[self._palm_q + 3 : self._palm_q + 7] = _quat(start.rotation)
        data.qpos[self._finger_q[0::2]] = FINGER_OPEN
        data.ctrl[0::2] = FINGER_OPEN
        data.ctrl[1::2] = 0.0
        mujoco.mj_forward(m, data)
        if observe is not None:
            observe(data)
        result: dict[str, Any] = {"success": False, "reason": None}
        environment, touching = self._hand_contacts(data)
        if environment or touching:
            result["reason"] = "the hand starts inside the table, the stand or the paddle"
            return result

        step = 0

        def advance(seconds: float, update: Any = None) -> str | None:
            """Step the simulation for `seconds`; give a failure reason from a check, if any."""
            nonlocal step
            n = round(seconds / TIMESTEP)
            for k in range(n):
                if update is not None:
                    update((k + 1) / n)
                mujoco.mj_step(m, data)
                if observe is not None:
                    observe(data)
                step += 1
                if heartbeat is not None and step % 250 == 0:
                    heartbeat()
                if not np.all(np.isfinite(data.qpos)):
                    return "the simulation diverged"
            return None

        def approach(s: float) -> None:
            self._set_target(
                data, Pose((1 - s) * start.position + s * goal.position, goal.rotation)
            )

        def moved_too_far() -> str | None:
            now = self._paddle_pose(data)
            if np.linalg.norm(now.position - true_pose.position) > APPROACH_PUSH or (
                _angle_between(now.rotation, true_pose.rotation) > APPROACH_TILT
            ):
                return "collision on the approach: the hand pushed the paddle"
            return None

        # Approach, checking contacts at every step: the table and stand must not be touched.
        n = round(APPROACH_TIME / TIMESTEP)
        for k in range(n):
            approach((k + 1) / n)
            mujoco.mj_step(m, data)
            if observe is not None:
                observe(data)
            step += 1
            environment, _ = self._hand_contacts(data)
            if environment:
                result["reason"] = "collision on the approach: the hand hit the table or the stand"
                return result
            reason = moved_too_far()
            if reason is not None:
                result["reason"] = reason
                return result

        # Each motor advances its joint's set point at its speed (the distal at half the
        # proximal's, as the Barrett's coupling) while the joint's torque is below the stall
        # torque, and never backs off: the worm gear is not backdrivable.
        stiffness = np.tile(DRIVE_STIFFNESS, 3)
        stall = np.tile(STALL_TORQUE, 3)
        speed = np.tile([FINGER_SPEED, 0.5 * FINGER_SPEED], 3) * TIMESTEP
        limit = np.tile([FINGER_CLOSED, 0.5 * FINGER_CLOSED], 3)

        def close(_: float) -> None:
            headroom = data.qpos[self._finger_q] + stall / stiffness - data.ctrl
            data.ctrl[:] = np.minimum(data.ctrl + np.clip(headroom, 0.0, speed), limit)

        reason = advance(CLOSE_TIME, close) or advance(SETTLE_TIME)
        if reason is not None:
            result["reason"] = reason
            return result

        def relative() -> Pose:
            palm = Pose(
                np.array(data.xpos[self._palm]), np.array(data.xmat[self._palm]).reshape(3, 3)
            )
            paddle = self._paddle_pose(data)
            return Pose(
                palm.rotation.T @ (paddle.position - palm.position),
                palm.rotation.T @ paddle.rotation,
            )

        before = relative()
        fingers_before = np.array(data.qpos[self._finger_q])
        start_height = float(data.xpos[self._paddle][2])
        lift_from = np.array(data.mocap_pos[self._target])

        def lift(s: float) -> None:
            data.mocap_pos[self._target] = lift_from + np.array([0.0, 0.0, s * LIFT_HEIGHT])

        reason = advance(LIFT_TIME, lift) or advance(HOLD_TIME)
        if reason is not None:
            result["reason"] = reason
            return result
        after = relative()
        lift_height = float(data.xpos[self._paddle][2]) - float(true_pose.position[2])
        result.update(
            {
                "lift_height": lift_height,
                "slip": float(np.linalg.norm(after.position - before.position)),
                "rotation": _angle_between(before.rotation, after.rotation),
                "finger_motion": float(np.sum(np.abs(data.qpos[self._finger_q] - fingers_before))),
                "closing_height": start_height - float(true_pose.position[2]),
            }
        )
        _, touching = self._hand_contacts(data)
        if lift_height < MIN_LIFT or not touching:
            result["reason"] = "the paddle was not lifted" if touching else "the paddle dropped"
            return result
        result["success"] = True
        return result

    def run_episode(
        self,
        params: Mapping[str, float],
        rng: np.random.Generator,
        heartbeat: Heartbeat | None = None,
        observe: Observer | None = None,
    ) -> Episode:
        """Give the return of one grasp attempt: 0 on failure, else exp(−motion while lifting)."""
        x = self.vector(params)
        result = self.simulate(x, rng, heartbeat, observe=observe)
        reward = 0.0
        if result["success"]:
            reward = math.exp(
                -(
                    result["slip"] / SLIP_SCALE
                    + result["rotation"] / ROTATION_SCALE
                    + result["finger_motion"] / FINGER_SCALE
                )
            )
        return Episode(reward, result)

    def render(self, params: Mapping[str, float], path: str, rng: np.random.Generator) -> str:
        """Save the hand holding (or missing) the paddle at the end of an episode as a PNG."""
        data = mujoco.MjData(self.model)
        self.simulate(self.vector(params), rng, data=data)
        return save_frame(self.model, data, path, lookat=(0.0, 0.0, 0.9), distance=0.9)
