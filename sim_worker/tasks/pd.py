"""The paper's controller-tuning task (Sec. III-B): PD gains of a 4-DoF arm tracking a sinusoid.

The arm has the proportions of a Mitsubishi PA-10 reduced to four degrees of freedom: a
ball-and-socket shoulder (3 DoF) on a 0.317 m pedestal, a 0.45 m upper arm, an elbow (1 DoF)
and a 0.48 m forearm with a 1.5 kg wrist at 0.50 m. Torque motors saturate at 150 N m
(shoulder, each axis) and 80 N m (elbow); gravity is on and nothing compensates it, so the
gains alone must hold the arm up.

Reference (joint space, 2 Hz, three periods). The elbow angle is
θ_ref(t) = θ_home + a_e sin(2π f t). The shoulder's three degrees of freedom are three angles
φ(t) = a_s ⊙ sin(2π f t + ψ) read as a rotation vector in the shoulder's home frame, so the
reference orientation is the quaternion q_ref(t) = q_home ⊗ exp(φ(t)). The shoulder's error
is the rotation vector from the measured to the reference quaternion (`mju_subQuat`), in the
upper arm's frame, the same frame as the ball joint's angular velocity.

Policy: 8 gains, Kp and Kd for each of the four degrees of freedom (shoulder x, y, z and
elbow), τ = Kp e + Kd ė, clipped at the motor limits. Bounds below.

Return: per step a cost for the tracking error and a cost for the gains,
J = mean_t e_t / e_scale + gain_weight · mean_i(K_i / K_i,max), R = exp(−J) ∈ (0, 1], where
e_t = ‖e‖ + ‖ė‖ / (2π f) is the joint-space error of position and velocity (the velocity in the
reference's own time scale, so a controller that chatters is not "on track"). e_scale = 0.05 rad
(about 3°, some 15 % of the motion) costs a factor e⁻¹; gains at their upper bounds cost a factor
e^−0.5. Torques reach the motors one 2 ms control period after the state they were computed from,
and the encoders are noisy: so, as on a real servo loop, too large a derivative gain chatters
and too small a proportional gain lets gravity win. A controller whose error exceeds 3 rad is
stopped and scored 0; a return is never NaN. With these constants most of the gain box is poor
and good gains are rare (`merit bench pd --landscape 200` measures it; numbers in docs/workers.md).
"""

from __future__ import annotations

import math
from collections import deque
from collections.abc import Mapping
from dataclasses import dataclass
from typing import Any

import mujoco
import numpy as np

from sim_worker.tasks._base import Episode, Heartbeat, Observer, Parameter, Task
from sim_worker.tasks._render import save_frame

# PA-10-like dimensions (m) and masses (kg); the paper's arm is a simulated PA-10.
PEDESTAL_HEIGHT = 0.317
UPPER_ARM_LENGTH = 0.45
FOREARM_LENGTH = 0.48
WRIST_OFFSET = 0.50
UPPER_ARM_MASS = 8.0
FOREARM_MASS = 4.0
WRIST_MASS = 1.5
SHOULDER_TORQUE_LIMIT = 150.0  # N m, each shoulder axis
ELBOW_TORQUE_LIMIT = 80.0  # N m

# Home posture: upper arm pitched forward, elbow bent, so gravity loads both joints.
HOME_SHOULDER_PITCH = 0.6  # rad, about the shoulder's y axis
HOME_ELBOW = 1.2  # rad

FREQUENCY = 2.0  # Hz, as in the paper
PERIODS = 3
TIMESTEP = 0.002  # s
SHOULDER_AMPLITUDE = (0.10, 0.10, 0.08)  # rad, rotation-vector components x, y, z
SHOULDER_PHASE = (0.0, math.pi / 2, math.pi)  # rad: a 3-D motion, not a planar one
ELBOW_AMPLITUDE = 0.15  # rad

ERROR_SCALE = 0.05  # rad: e_scale of the return
GAIN_WEIGHT = 0.5
# Encoder noise: it is what makes large derivative gains costly on a real arm.
ANGLE_NOISE = 2e-4  # rad
RATE_NOISE = 5e-3  # rad/s
# Beyond this error (rad) the arm is out of control: stop and score the rest as this error.
DIVERGED_ERROR = 3.0
# One control period of latency between sensing and torque, as on a real servo loop.
CONTROL_DELAY = 1

DOF_NAMES = ("shoulder_x", "shoulder_y", "shoulder_z", "elbow")
KP_MAX = (20000.0, 20000.0, 20000.0, 8000.0)  # N m / rad
KD_MAX = (800.0, 800.0, 800.0, 300.0)  # N m s / rad

PARAMETERS = tuple(
    Parameter(f"kp_{dof}", 0.0, kp, "N m/rad") for dof, kp in zip(DOF_NAMES, KP_MAX, strict=True)
) + tuple(
    Parameter(f"kd_{dof}", 0.0, kd, "N m s/rad") for dof, kd in zip(DOF_NAMES, KD_MAX, strict=True)
)

N_INITIAL = 30
N_CLUSTERS = 6
CLUSTER_SPREAD = 0.03  # cluster radius as a share of each parameter's range


def _mjcf() -> str:
    """Give the MJCF of the 4-DoF PA-10-like arm."""
    return f"""
<mujoco model="pa10_4dof">
  <compiler angle="radian" autolimits="true"/>
  <option timestep="{TIMESTEP}" gravity="0 0 -9.81"/>
  <visual><global offwidth="640" offheight="480"/></visual>
  <worldbody>
    <light pos="0.5 -1.5 2.5" dir="-0.2 0.6 -1"/>
    <geom name="floor" type="plane" size="2 2 0.1" rgba="0.85 0.85 0.85 1"/>
    <body name="pedestal">
      <geom name="pedestal" type="cylinder" size="0.09 {PEDESTAL_HEIGHT / 2}"
            pos="0 0 {PEDESTAL_HEIGHT / 2}" rgba="0.3 0.3 0.35 1"/>
      <body name="upper_arm" pos="0 0 {PEDESTAL_HEIGHT}">
        <joint name="shoulder" type="ball" armature="0.05" damping="0.5"/>
        <geom name="upper_arm" type="capsule" fromto="0 0 0 0 0 {UPPER_ARM_LENGTH}" size="0.06"
              mass="{UPPER_ARM_MASS}" rgba="0.9 0.9 0.92 1"/>
        <body name="forearm" pos="0 0 {UPPER_ARM_LENGTH}">
          <joint name="elbow" type="hinge" axis="0 1 0" armature="0.02" damping="0.3"/>
          <geom name="forearm" type="capsule" fromto="0 0 0 0 0 {FOREARM_LENGTH}" size="0.045"
                mass="{FOREARM_MASS}" rgba="0.9 0.9 0.92 1"/>
          <geom name="wrist" type="sphere" pos="0 0 {WRIST_OFFSET}" size="0.05"
                mass="{WRIST_MASS}" rgba="0.2 0.4 0.8 1"/>
        </body>
      </body>
    </body>
  </worldbody>
  <contact><exclude body1="pedestal" body2="upper_arm"/></contact>
  <actuator>
    <motor name="shoulder_x" joint="shoulder" gear="1 0 0 0 0 0"
           ctrlrange="-{SHOULDER_TORQUE_LIMIT} {SHOULDER_TORQUE_LIMIT}"/>
    <motor name="shoulder_y" joint="shoulder" gear="0 1 0 0 0 0"
           ctrlrange="-{SHOULDER_TORQUE_LIMIT} {SHOULDER_TORQUE_LIMIT}"/>
    <motor name="shoulder_z" joint="shoulder" gear="0 0 1 0 0 0"
           ctrlrange="-{SHOULDER_TORQUE_LIMIT} {SHOULDER_TORQUE_LIMIT}"/>
    <motor name="elbow" joint="elbow" gear="1"
           ctrlrange="-{ELBOW_TORQUE_LIMIT} {ELBOW_TORQUE_LIMIT}"/>
  </actuator>
</mujoco>
"""


def _home_quaternion() -> np.ndarray:
    """Give the shoulder's home orientation as a unit quaternion (w, x, y, z)."""
    quat = np.zeros(4)
    mujoco.mju_axisAngle2Quat(quat, np.array([0.0, 1.0, 0.0]), HOME_SHOULDER_PITCH)
    return quat


@dataclass(frozen=True)
class Reference:
    """The joint-space reference sampled at every control step."""

    shoulder: np.ndarray  # (T, 4) quaternions q_ref(t)
    shoulder_rate: np.ndarray  # (T, 3) angular velocity of q_ref in its own frame
    elbow: np.ndarray  # (T,)
    elbow_rate: np.ndarray  # (T,)


def reference(steps: int, timestep: float = TIMESTEP) -> Reference:
    """Give the 2 Hz reference: q_home ⊗ exp(φ(t)) for the shoulder, a sine for the elbow."""
    t = np.arange(steps + 1) * timestep  # one extra sample for the finite-difference rate
    omega = 2.0 * math.pi * FREQUENCY
    phi = np.asarray(SHOULDER_AMPLITUDE) * np.sin(omega * t[:, None] + np.asarray(SHOULDER_PHASE))
    home = _home_quaternion()
    quats = np.empty((steps + 1, 4))
    local = np.empty(4)
    for k in range(steps + 1):
        angle = float(np.linalg.norm(phi[k]))
        axis = phi[k] / angle if angle > 0.0 else np.array([1.0, 0.0, 0.0])
        mujoco.mju_axisAngle2Quat(local, axis, angle)
        mujoco.mju_mulQuat(quats[k], home, local)
    rates = np.empty((steps, 3))
    for k in range(steps):
        # Rate of the reference in its own frame, consistent with mju_subQuat's errors.
        mujoco.mju_subQuat(rates[k], quats[k + 1], quats[k])
    rates /= timestep
    elbow = HOME_ELBOW + ELBOW_AMPLITUDE * np.sin(omega * t)
    elbow_rate = ELBOW_AMPLITUDE * omega * np.cos(omega * t[:-1])
    return Reference(quats[:-1], rates, elbow[:-1], elbow_rate)


@dataclass(frozen=True)
class Tracking:
    """What a PD episode measured: the errors per step and whether it stayed in control."""

    errors: np.ndarray  # (T,) ‖e_t‖ in rad, joint space
    diverged: bool
    peak_torque: float  # largest |τ| commanded, N m, before clipping


# The log-scale variant's gains span three decades below the linear box's top (a zero gain,
# which a log scale cannot hold, is no control at all).
LOG_DECADES = 3.0
LOG_PARAMETERS = tuple(
    Parameter(p.name, p.high * 10.0**-LOG_DECADES, p.high, p.unit, log=True) for p in PARAMETERS
)


class PDTask(Task):
    """The paper's PD-gain task (Sec. III-B) on a simulated PA-10-like 4-DoF arm; with
    `log_gains`, each gain searched on a log scale over its top three decades."""

    name = "pd"
    policy_parameters = PARAMETERS

    def __init__(self, log_gains: bool = False) -> None:
        if log_gains:
            self.name, self.policy_parameters = "pd-log", LOG_PARAMETERS
        self.model = mujoco.MjModel.from_xml_string(_mjcf())
        self.steps = round(PERIODS / FREQUENCY / TIMESTEP)
        self.reference = reference(self.steps)
        shoulder = mujoco.mj_name2id(self.model, mujoco.mjtObj.mjOBJ_JOINT, "shoulder")
        elbow = mujoco.mj_name2id(self.model, mujoco.mjtObj.mjOBJ_JOINT, "elbow")
        self._shoulder_q = int(self.model.jnt_qposadr[shoulder])
        self._shoulder_v = int(self.model.jnt_dofadr[shoulder])
        self._elbow_q = int(self.model.jnt_qposadr[elbow])
        self._elbow_v = int(self.model.jnt_dofadr[elbow])

    @property
    def settings(self) -> dict[str, Any]:
        """Give the paper's settings (σa² = 0.5) with hand-set widths and noise, as in III-B."""
        # The paper fixes the PD hyperparameters by hand. A marginal-likelihood fit on 30
        # tightly clustered points runs to its longest widths (the clusters say nothing about
        # the space between them), so the widths are set by hand to a fifth of each gain's
        # range, and σs = 0.02 regularises returns whose spread between seeds is about 0.001.
        return {"preset": "pd", "amplitude": math.sqrt(0.5), "widths": 0.2, "noise": 0.02}

    @property
    def metadata(self) -> dict[str, Any]:
        """Give the arm's geometry and home posture so the dashboard can draw it."""
        return {
            "task": "pd",
            "arm": {
                "pedestal_height": PEDESTAL_HEIGHT,
                "link_lengths": {"upper_arm": UPPER_ARM_LENGTH, "forearm": FOREARM_LENGTH},
                "wrist_offset": WRIST_OFFSET,
                "masses": {
                    "upper_arm": UPPER_ARM_MASS,
                    "forearm": FOREARM_MASS,
                    "wrist": WRIST_MASS,
                },
                "torque_limits": {
                    "shoulder": SHOULDER_TORQUE_LIMIT,
                    "elbow": ELBOW_TORQUE_LIMIT,
                },
                "joints": [
                    {"name": "shoulder", "type": "ball", "dofs": list(DOF_NAMES[:3])},
                    {"name": "elbow", "type": "hinge", "axis": [0.0, 1.0, 0.0]},
                ],
                "home": {
                    "shoulder_quaternion": [float(v) for v in _home_quaternion()],
                    "elbow": HOME_ELBOW,
                },
            },
            "reference": {
                "frequency": FREQUENCY,
                "periods": PERIODS,
                "shoulder_amplitude": list(SHOULDER_AMPLITUDE),
                "shoulder_phase": list(SHOULDER_PHASE),
                "elbow_amplitude": ELBOW_AMPLITUDE,
            },
            "return": {"error_scale": ERROR_SCALE, "gain_weight": GAIN_WEIGHT},
        }

    def initial_points(self, rng: np.random.Generator) -> list[dict[str, float]]:
        """Give 30 initial gains as small clusters in different regions (Sec. III-B)."""
        # Drawn in the linear box (so both variants start from the same gains), then clipped
        # into this task's box.
        low = np.array([p.low for p in PARAMETERS])
        high = np.array([p.high for p in PARAMETERS])
        span = high - low
        # Cluster centres kept away from the bounds so each cluster is whole.
        centres = low + span * rng.uniform(0.1, 0.9, size=(N_CLUSTERS, len(PARAMETERS)))
        sizes = np.full(N_CLUSTERS, N_INITIAL // N_CLUSTERS)
        sizes[: N_INITIAL % N_CLUSTERS] += 1
        points: list[np.ndarray] = []
        for centre, size in zip(centres, sizes, strict=True):
            offsets = rng.normal(0.0, CLUSTER_SPREAD, size=(size, len(PARAMETERS))) * span
            points.extend(self.clip(np.clip(centre + offsets, low, high)))
        return [self.as_params(x) for x in points]

    def simulate(
        self,
        gains: np.ndarray,
        rng: np.random.Generator,
        heartbeat: Heartbeat | None = None,
        data: mujoco.MjData | None = None,
        observe: Observer | None = None,
    ) -> Tracking:
        """Give the tracking errors of one episode run with gains (Kp ×4, Kd ×4); `observe` is
        called with the state at the start and after every step (a replay's recorder)."""
        kp, kd = gains[:4], gains[4:]
        model, ref = self.model, self.reference
        data = mujoco.MjData(model) if data is None else data
        sq, sv, eq, ev = self._shoulder_q, self._shoulder_v, self._elbow_q, self._elbow_v
        data.qpos[sq : sq + 4] = ref.shoulder[0]
        data.qpos[eq] = ref.elbow[0]
        mujoco.mj_forward(model, data)
        if observe is not None:
            observe(data)
        errors = np.full(self.steps, DIVERGED_ERROR)
        error = np.empty(4)
        rate_error = np.empty(4)
        measured = np.empty(4)
        # Torques reach the motors CONTROL_DELAY steps after the state they were computed from.
        queue: deque[np.ndarray] = deque([np.zeros(4)] * CONTROL_DELAY)
        peak = 0.0
        for k in range(self.steps):
            noise = rng.normal(0.0, ANGLE_NOISE, size=4)
            measured[:] = data.qpos[sq : sq + 4]
            measured[1:] += 0.5 * noise[:3]  # a small rotation of about `noise` rad
            mujoco.mju_normalize4(measured)
            mujoco.mju_subQuat(error[:3], ref.shoulder[k], measured)
            error[3] = ref.elbow[k] - (data.qpos[eq] + noise[3])
            rate_error[:3] = ref.shoulder_rate[k] - data.qvel[sv : sv + 3]
            rate_error[3] = ref.elbow_rate[k] - data.qvel[ev]
            rate_error += rng.normal(0.0, RATE_NOISE, size=4)
            torque = kp * error + kd * rate_error
            peak = max(peak, float(np.max(np.abs(torque))))
            queue.append(torque)
            data.ctrl[:] = queue.popleft()  # the motors clip at their ctrlrange
            mujoco.mj_step(model, data)
            if observe is not None:
                observe(data)
            step_error = self._state_error(data, k)
            if not math.isfinite(step_error) or step_error > DIVERGED_ERROR:
                return Tracking(errors, True, peak)
            errors[k] = step_error
            if heartbeat is not None and k % 250 == 0:
                heartbeat()
        return Tracking(errors, False, peak)

    def _state_error(self, data: mujoco.MjData, k: int) -> float:
        """Give the noise-free error ‖e‖ + ‖ė‖ / (2π f) after step k against the next reference."""
        ref, sq, sv, eq, ev = (
            self.reference,
            self._shoulder_q,
            self._shoulder_v,
            self._elbow_q,
            self._elbow_v,
        )
        nxt = min(k + 1, self.steps - 1)
        quat = np.array(data.qpos[sq : sq + 4])
        if not (np.all(np.isfinite(quat)) and np.all(np.isfinite(data.qvel))):
            return math.inf
        error = np.empty(4)
        mujoco.mju_subQuat(error[:3], ref.shoulder[nxt], quat)
        error[3] = ref.elbow[nxt] - data.qpos[eq]
        rate = np.empty(4)
        rate[:3] = ref.shoulder_rate[nxt] - data.qvel[sv : sv + 3]
        rate[3] = ref.elbow_rate[nxt] - data.qvel[ev]
        # Velocity error in the reference's own time scale, 1/ω, so both terms are in rad.
        return float(np.linalg.norm(error) + np.linalg.norm(rate) / (2.0 * math.pi * FREQUENCY))

    def run_episode(
        self,
        params: Mapping[str, float],
        rng: np.random.Generator,
        heartbeat: Heartbeat | None = None,
        observe: Observer | None = None,
    ) -> Episode:
        """Give the return exp(−(tracking cost + gain cost)) of one tracking episode."""
        gains = self.vector(params)
        tracking = self.simulate(gains, rng, heartbeat, observe=observe)
        maxima = np.array([p.high for p in PARAMETERS])
        tracking_cost = float(np.mean(tracking.errors)) / ERROR_SCALE
        gain_cost = GAIN_WEIGHT * float(np.mean(gains / maxima))
        reward = 0.0 if tracking.diverged else math.exp(-(tracking_cost + gain_cost))
        info = {
            "tracking_error": float(np.mean(tracking.errors)),
            "max_tracking_error": float(np.max(tracking.errors)),
            "tracking_cost": tracking_cost,
            "gain_cost": gain_cost,
            "diverged": tracking.diverged,
            "peak_torque": tracking.peak_torque,
        }
        return Episode(reward, info)

    def render(self, params: Mapping[str, float], path: str, rng: np.random.Generator) -> str:
        """Save the arm at the end of an episode with `params` as a PNG and give its path."""
        gains = self.vector(params)
        data = mujoco.MjData(self.model)
        self.simulate(gains, rng, data=data)
        return save_frame(self.model, data, path, lookat=(0.3, 0.0, 0.6), distance=2.2)
