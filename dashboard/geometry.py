"""Pure 3D transforms: trials to hand frames, arm postures to points, rewards to colours.

Notation: ``n`` trials, ``T`` samples of a trajectory, ``k`` joints of the arm chain. Positions
are metres in the object's (grasp) or the world's (PD) frame; quaternions are ``wxyz``.

The study's ``metadata`` comes from whichever worker made the study, so every field is read
defensively: a missing or malformed field falls back to a documented default instead of
breaking the page.
"""

from __future__ import annotations

import math
from collections.abc import Mapping, Sequence
from dataclasses import dataclass
from typing import Any

import numpy as np
from matplotlib import colormaps
from scipy.spatial.transform import Rotation

from app.client.models import Parameter, Study, Trial
from app.client.tasks import GRASP_R0, Matrix3, hand_r0
from dashboard.views import axis_of, most_important, told

PENDING_COLOR = (255, 140, 0)
FAILED_COLOR = (150, 150, 150)
BEST_COLOR = (230, 30, 30)

# A table-tennis paddle (ITTF blade, a common handle), drawn when the study stores none.
DEFAULT_PADDLE = {
    "blade_radius": 0.075,
    "blade_thickness": 0.010,
    "handle_length": 0.10,
    "handle_radius": 0.014,
}
# The PD worker's 4-DoF PA-10-like arm (sim_worker/tasks/pd.py), drawn when a study stores
# no geometry: pedestal, upper arm, forearm up to the wrist, home posture, reference.
DEFAULT_ARM: dict[str, Any] = {
    "pedestal_height": 0.317,
    "link_lengths": {"upper_arm": 0.45, "forearm": 0.48},
    "wrist_offset": 0.50,
    "home": {"shoulder_quaternion": [0.955336, 0.0, 0.295520, 0.0], "elbow": 1.2},
}
DEFAULT_REFERENCE: dict[str, Any] = {
    # The paper's reference is a 2 Hz joint-space sinusoid (Sec. III-B).
    "frequency": 2.0,
    "shoulder_amplitude": [0.10, 0.10, 0.08],
    "shoulder_phase": [0.0, 1.5707963, 3.1415927],
    "elbow_amplitude": 0.15,
}


def _floats(value: Any, length: int | None = None) -> np.ndarray | None:
    """Give ``value`` as a finite float array (of ``length`` if given), None if it is not one."""
    try:
        array = np.asarray(value, dtype=float)
    except (TypeError, ValueError):
        return None
    if array.size == 0 or not np.all(np.isfinite(array)):
        return None
    if length is not None and array.shape != (length,):
        return None
    return array


# Viridis sampled once: asking matplotlib per trial costs a millisecond each (1 s per 1000).
_VIRIDIS = np.round(255 * np.asarray(colormaps["viridis"](np.linspace(0.0, 1.0, 256)))[:, :3])
_VIRIDIS = _VIRIDIS.astype(np.uint8)  # (256, 3)


def reward_colors(
    rewards: np.ndarray, scale: tuple[float, float] = (0.0, 1.0), minimize: bool = False
) -> np.ndarray:
    """Give (n, 3) uint8 viridis colours for rewards on `scale` (low, high): dark is the worst,
    yellow the best (for a cost, `minimize`, the lowest is the best); outside it, clipped."""
    low, high = scale
    values = np.nan_to_num(np.asarray(rewards, dtype=float), nan=low)
    unit = np.full(values.shape, 0.5) if high <= low else (values - low) / (high - low)
    unit = np.clip(1.0 - unit if minimize else unit, 0.0, 1.0)
    return _VIRIDIS[np.round(255 * unit).astype(int)].reshape(-1, 3)


def reward_scale(trials: Sequence[Trial]) -> tuple[float, float] | None:
    """Give the (lowest, highest) reward of the complete trials, the colours' scale; None when
    no trial is complete yet."""
    rewards = [t.reward or 0.0 for t in told(trials)]
    return (min(rewards), max(rewards)) if rewards else None


def _hex(color: np.ndarray) -> str:
    return "#" + "".join(f"{int(c):02x}" for c in color)


def color_legend(trials: Sequence[Trial], minimize: bool = False) -> str:
    """Give the 3-D view's colour legend (HTML): the study's own reward range as a viridis bar,
    its ends labelled with the lowest and the highest return, and the other states' colours."""
    scale = reward_scale(trials)
    if scale is None:
        return (
            '<div style="font-size:0.875rem"><p><b>Colours</b> of the trials in 3-D: nothing '
            "yet, no trial is complete (pending ones are orange).</p></div>"
        )
    low, high = scale
    stops = ", ".join(_hex(_VIRIDIS[i]) for i in range(0, 256, 32)) + ", " + _hex(_VIRIDIS[255])
    left, right = (high, low) if minimize else (low, high)
    word = "cost" if minimize else "return"
    bar = (
        f'<div style="height:10px;border-radius:3px;'
        f'background:linear-gradient(to right, {stops})"></div>'
    )
    ends = (
        f'<div style="display:flex;justify-content:space-between;font-size:0.85em">'
        f"<span>{word} {left:.4g} (worst)</span><span>{right:.4g} (best)</span></div>"
    )
    return (
        f'<div style="font-size:0.875rem"><p><b>Colours</b> of the trials in 3-D: each by its '
        f"{word}, scaled to this study's own range {low:.4g} to {high:.4g}; orange pending, "
        f"grey failed or expired.</p>{bar}{ends}</div>"
    )


def _state_colors(trials: Sequence[Trial], minimize: bool = False) -> np.ndarray:
    """Give (n, 3) colours: viridis by reward on the trials' own range when complete, orange
    pending, grey otherwise."""
    n = len(trials)
    rewards = np.fromiter((_reward(t) for t in trials), dtype=float, count=n)  # NaN: not told
    complete = np.isfinite(rewards)
    colors = np.tile(np.asarray(FAILED_COLOR, dtype=np.uint8), (n, 1))
    colors[np.fromiter((t.state == "pending" for t in trials), dtype=bool, count=n)] = PENDING_COLOR
    if complete.any():
        scale = (float(rewards[complete].min()), float(rewards[complete].max()))
        colors[complete] = reward_colors(rewards[complete], scale, minimize)
    return colors


def _reward(trial: Trial) -> float:
    """Give a complete trial's reward, NaN for any other."""
    return trial.reward if trial.told and trial.reward is not None else math.nan


def _column(trials: Sequence[Trial], spec: Parameter) -> np.ndarray:
    """Give (n,) the trials' values of a parameter (NaN where a trial lacks it); all NaN for a
    parameter of choices."""
    if not spec.numeric:
        return np.full(len(trials), math.nan)
    return np.array([t.params.get(spec.name) for t in trials], dtype=float)  # None: NaN


def capsule_mesh(
    radius: float, half_length: float, segments: int = 16, rings: int = 6
) -> tuple[np.ndarray, np.ndarray]:
    """Give (vertices (V, 3), faces (F, 3)) of a capsule along z centred at the origin, MuJoCo's
    capsule geom of size (radius, half_length): a cylinder with hemispherical ends."""
    # Rows of latitude from the top pole to the bottom one; the two equator rows bound the side.
    top = np.linspace(0.0, 0.5 * np.pi, rings + 1)
    polar = np.concatenate([top, top + 0.5 * np.pi])  # (2 rings + 2,)
    offset = np.where(np.arange(len(polar)) <= rings, half_length, -half_length)
    azimuth = np.linspace(0.0, 2 * np.pi, segments, endpoint=False)
    ring = radius * np.sin(polar)[:, None]  # (P, 1)
    x, y = ring * np.cos(azimuth)[None, :], ring * np.sin(azimuth)[None, :]  # (P, S)
    z = np.broadcast_to((radius * np.cos(polar) + offset)[:, None], x.shape)
    vertices = np.stack([x, y, z], axis=-1).reshape(-1, 3)
    faces = []
    for r in range(len(polar) - 1):
        for k in range(segments):
            a, b = r * segments + k, r * segments + (k + 1) % segments
            c, d = a + segments, b + segments
            faces += [(a, c, b), (b, c, d)]  # counter-clockwise seen from outside
    return vertices, np.asarray(faces, dtype=np.int32)


@dataclass(frozen=True)
class PoseLayout:
    """Where a pose sits in a study's parameters: three position and three rotation names."""

    position: tuple[str, str, str]
    rotation: tuple[str, str, str]
    # "rpy": extrinsic x-y-z Euler angles; "rotvec": axis × angle; "aer": the grasp worker's
    # R = Rz(azimuth) Ry(−elevation) R0 Rz(roll) (sim_worker/tasks/grasp.py). Radians.
    kind: str


_RPY_NAMES = (("roll", "pitch", "yaw"), ("rx", "ry", "rz"), ("ax", "ay", "az"))
_POSITION_NAMES = (("x", "y", "z"), ("px", "py", "pz"), ("tx", "ty", "tz"))


def _find_triple(names: Sequence[str], candidates: Sequence[Sequence[str]]) -> tuple | None:
    """Give the first candidate triple whose names all occur, exactly or as name suffixes.

    Exact names win over suffixes, so "x" finds `x` before `hand_x`; matching is
    case-insensitive.
    """
    lowered = [n.lower() for n in names]

    def find(wanted: str) -> str | None:
        for i, low in enumerate(lowered):
            if low == wanted:
                return names[i]
        for i, low in enumerate(lowered):
            if low.endswith("_" + wanted):
                return names[i]
        return None

    for triple in candidates:
        found = tuple(find(w) for w in triple)
        if all(found) and len(set(found)) == 3:
            return found
    return None


def pose_layout(names: Sequence[str], metadata: Mapping[str, Any]) -> PoseLayout | None:
    """Give how a 6-D hand pose is spread over the parameters, None when there are fewer than 6.

    ``metadata["pose"]`` may say it explicitly:
    ``{"position": [3 names], "rotation": [3 names], "rotation_kind": "rpy" | "rotvec"}``.
    Otherwise names like x/y/z and roll/pitch/yaw are recognised, and failing that the first
    three parameters are the position and the next three a rotation vector.
    """
    names = list(names)
    hint = metadata.get("pose") if isinstance(metadata.get("pose"), Mapping) else {}
    assert isinstance(hint, Mapping)
    position, rotation = hint.get("position"), hint.get("rotation")
    if (
        isinstance(position, list | tuple)
        and isinstance(rotation, list | tuple)
        and len(position) == 3
        and len(rotation) == 3
        and set(position) | set(rotation) <= set(names)
    ):
        kind = "rotvec" if hint.get("rotation_kind") == "rotvec" else "rpy"
        return PoseLayout(tuple(position), tuple(rotation), kind)
    if len(names) < 6:
        return None
    pos = _find_triple(names, _POSITION_NAMES)
    aer = _find_triple(names, [("azimuth", "elevation", "roll")])
    if pos and aer:
        return PoseLayout(pos, aer, "aer")
    rot = _find_triple(names, _RPY_NAMES)
    if pos and rot:
        return PoseLayout(pos, rot, "rpy")
    return PoseLayout(tuple(names[:3]), tuple(names[3:6]), "rotvec")  # type: ignore[arg-type]


def pose_rotation(kind: str, angles: np.ndarray, r0: Matrix3 = GRASP_R0) -> Rotation:
    """Give the hand orientations for (n, 3) rotation parameters of the given ``kind``; "aer"
    is the grasp task's Rz(azimuth) Ry(−elevation) R0 Rz(roll), with the R0 it stored."""
    if kind == "rotvec":
        return Rotation.from_rotvec(angles)
    if kind == "aer":
        # (n, 1) columns: a flat (3,) array would read as one rotation's three angles.
        azimuth, elevation, roll = angles[:, [0]], angles[:, [1]], angles[:, [2]]
        return (
            Rotation.from_euler("z", azimuth)
            * Rotation.from_euler("y", -elevation)
            * Rotation.from_matrix(np.asarray(r0, float))
            * Rotation.from_euler("z", roll)
        )
    return Rotation.from_euler("xyz", angles)


@dataclass(frozen=True)
class HandFrames:
    """Every tried hand pose as a frame, with what the page needs to colour and mark it."""

    positions: np.ndarray  # (n, 3)
    wxyzs: np.ndarray  # (n, 4)
    colors: np.ndarray  # (n, 3) uint8: viridis by reward, orange pending, grey failed
    pending: np.ndarray  # (n,) bool
    best: int | None  # index of the best complete trial, None when there is none


class HandPoses:
    """Each trial's hand pose, worked out once (a trial's parameters never change), so the
    frames of thousands of trials cost a lookup each when one more is told."""

    def __init__(self) -> None:
        self._reset(None)

    def _reset(self, key: tuple[Any, ...] | None) -> None:
        self._key = key  # what the poses are worked out for: the study, its layout and R0
        self._row: dict[int, int] = {}  # trial id -> its row below, -1 without a full pose
        self._positions = np.zeros((0, 3))  # (m, 3)
        self._wxyzs = np.zeros((0, 4))  # (m, 4)

    def frames(self, study: Study, trials: Sequence[Trial]) -> HandFrames:
        """Give the hand frames of all trials that carry a full pose (paper Sec. III-C)."""
        metadata = study.metadata or {}
        layout = pose_layout([p.name for p in study.parameters], metadata)
        r0 = hand_r0(metadata)
        key = (study.name, study.created_at, layout, np.asarray(r0, float).tobytes())
        if key != self._key:
            self._reset(key)
        if layout is None:
            return _NO_FRAMES
        self._add([t for t in trials if t.id not in self._row], study, layout, r0)
        rows = np.fromiter((self._row[t.id] for t in trials), dtype=int, count=len(trials))
        full = np.flatnonzero(rows >= 0)
        if not len(full):
            return _NO_FRAMES
        kept = [trials[int(i)] for i in full]
        sign = -1.0 if study.minimize else 1.0
        goodness = np.nan_to_num(sign * np.array([_reward(t) for t in kept]), nan=-math.inf)
        best = int(np.argmax(goodness)) if np.isfinite(goodness).any() else None
        return HandFrames(
            self._positions[rows[full]],
            self._wxyzs[rows[full]],
            _state_colors(kept, study.minimize),
            np.array([t.state == "pending" for t in kept], dtype=bool),
            best,
        )

    def _add(self, trials: list[Trial], study: Study, layout: PoseLayout, r0: Matrix3) -> None:
        """Work out the poses of the trials not seen yet."""
        if not trials:
            return
        specs = {p.name: p for p in study.parameters}
        names = (*layout.position, *layout.rotation)
        pose = np.stack([_column(trials, specs[n]) for n in names], axis=1)  # (k, 6)
        full = np.isfinite(pose).all(axis=1)  # (k,)
        rows = np.where(full, len(self._positions) + np.cumsum(full) - 1, -1)
        self._row.update(zip((t.id for t in trials), rows.tolist(), strict=True))
        if full.any():
            rotation = pose_rotation(layout.kind, pose[full, 3:], r0)
            self._positions = np.concatenate([self._positions, pose[full, :3]])
            self._wxyzs = np.concatenate([self._wxyzs, rotation.as_quat(scalar_first=True)])


_NO_FRAMES = HandFrames(
    np.zeros((0, 3)), np.zeros((0, 4)), np.zeros((0, 3), np.uint8), np.zeros(0, bool), None
)


def hand_frames(study: Study, trials: Sequence[Trial]) -> HandFrames:
    """Give the hand frames of all trials that carry a full pose (paper Sec. III-C)."""
    return HandPoses().frames(study, trials)


def paddle_geometry(metadata: Mapping[str, Any]) -> dict[str, float]:
    """Give the paddle's blade radius and thickness and its handle length and radius (metres).

    Read from the grasp worker's ``metadata["object"]`` — ``blade.radius``,
    ``blade.thickness``, ``handle.radius``, ``handle.length`` — or from flat keys
    (``blade_radius``, ...) there, key by key; else a standard table-tennis paddle.
    """
    stored = _section(metadata, "object") or _section(metadata, "paddle")
    nested = {
        "blade_radius": _section(stored, "blade").get("radius"),
        "blade_thickness": _section(stored, "blade").get("thickness"),
        "handle_length": _section(stored, "handle").get("length"),
        "handle_radius": _section(stored, "handle").get("radius"),
    }
    return {
        key: _scalar(stored.get(key, nested[key]), default)
        for key, default in DEFAULT_PADDLE.items()
    }


@dataclass(frozen=True)
class ArmModel:
    """The PD arm: a ball-joint shoulder on a pedestal, an elbow hinge about y, links along +z.

    Its reference (Sec. III-B, as the PD worker runs it): the shoulder follows
    q_home ⊗ exp(a_s ⊙ sin(2π f t + ψ)) and the elbow θ_home + a_e sin(2π f t).
    """

    base: np.ndarray  # (3,) shoulder position
    upper_arm: float  # shoulder to elbow
    forearm: float  # elbow to wrist (the hand point)
    home_shoulder: Rotation
    home_elbow: float
    frequency: float  # Hz
    shoulder_amplitude: np.ndarray  # (3,) rad, rotation-vector components
    shoulder_phase: np.ndarray  # (3,) rad
    elbow_amplitude: float  # rad


def _section(metadata: Mapping[str, Any], key: str) -> Mapping[str, Any]:
    """Give ``metadata[key]`` when it is an object, else an empty one."""
    value = metadata.get(key)
    return value if isinstance(value, Mapping) else {}


def arm_model(metadata: Mapping[str, Any]) -> ArmModel:
    """Give the arm to draw from a PD study's metadata, with defaults for what it lacks.

    Read: ``arm.pedestal_height``, ``arm.link_lengths.upper_arm``, ``arm.wrist_offset``
    (else ``arm.link_lengths.forearm``), ``arm.home.shoulder_quaternion`` (wxyz),
    ``arm.home.elbow``, and ``reference.frequency``, ``.shoulder_amplitude``,
    ``.shoulder_phase``, ``.elbow_amplitude``.
    """
    arm, reference = _section(metadata, "arm"), _section(metadata, "reference")
    links, home = _section(arm, "link_lengths"), _section(arm, "home")
    default_links = DEFAULT_ARM["link_lengths"]
    forearm = _scalar(arm.get("wrist_offset"), _scalar(links.get("forearm"), 0.0))
    quaternion = _floats(home.get("shoulder_quaternion"), 4)
    if quaternion is None or np.linalg.norm(quaternion) < 1e-9:
        quaternion = np.asarray(DEFAULT_ARM["home"]["shoulder_quaternion"])
    shoulder_amplitude = _floats(reference.get("shoulder_amplitude"), 3)
    shoulder_phase = _floats(reference.get("shoulder_phase"), 3)
    elbow = _floats(home.get("elbow"))
    elbow_amplitude = _floats(reference.get("elbow_amplitude"))
    return ArmModel(
        base=np.array(
            [0.0, 0.0, _scalar(arm.get("pedestal_height"), DEFAULT_ARM["pedestal_height"])]
        ),
        upper_arm=_scalar(links.get("upper_arm"), default_links["upper_arm"]),
        forearm=forearm if forearm > 0 else DEFAULT_ARM["wrist_offset"],
        home_shoulder=Rotation.from_quat(quaternion, scalar_first=True),
        home_elbow=float(elbow.ravel()[0]) if elbow is not None else DEFAULT_ARM["home"]["elbow"],
        frequency=_scalar(reference.get("frequency"), DEFAULT_REFERENCE["frequency"]),
        shoulder_amplitude=(
            shoulder_amplitude
            if shoulder_amplitude is not None
            else np.asarray(DEFAULT_REFERENCE["shoulder_amplitude"])
        ),
        shoulder_phase=(
            shoulder_phase
            if shoulder_phase is not None
            else np.asarray(DEFAULT_REFERENCE["shoulder_phase"])
        ),
        elbow_amplitude=(
            float(elbow_amplitude.ravel()[0])
            if elbow_amplitude is not None
            else DEFAULT_REFERENCE["elbow_amplitude"]
        ),
    )


def _scalar(value: Any, default: float) -> float:
    """Give ``value`` when it is a positive finite number, else ``default``."""
    number = isinstance(value, int | float) and not isinstance(value, bool)
    return float(value) if number and math.isfinite(value) and value > 0 else default


def arm_points(arm: ArmModel, shoulder: Rotation, elbow: float) -> np.ndarray:
    """Give the (3, 3) positions of shoulder, elbow and wrist for one posture."""
    up = np.array([0.0, 0.0, 1.0])
    elbow_pos = arm.base + shoulder.apply(arm.upper_arm * up)
    wrist_pos = elbow_pos + (shoulder * Rotation.from_euler("y", elbow)).apply(arm.forearm * up)
    return np.stack([arm.base, elbow_pos, wrist_pos])


def home_points(arm: ArmModel) -> np.ndarray:
    """Give the (3, 3) shoulder, elbow and wrist positions at the home posture."""
    return arm_points(arm, arm.home_shoulder, arm.home_elbow)


def reference_path(arm: ArmModel, samples: int = 100) -> np.ndarray:
    """Give the (T, 3) wrist path over one period of the joint-space reference."""
    t = np.linspace(0.0, 1.0 / arm.frequency, samples)  # (T,)
    phase = 2 * np.pi * arm.frequency * t
    # φ(t) = a_s ⊙ sin(2π f t + ψ), read as a rotation vector in the home frame.
    phi = arm.shoulder_amplitude * np.sin(phase[:, None] + arm.shoulder_phase)  # (T, 3)
    shoulders = arm.home_shoulder * Rotation.from_rotvec(phi)
    elbows = arm.home_elbow + arm.elbow_amplitude * np.sin(phase)  # (T,)
    return np.stack([arm_points(arm, shoulders[i], elbows[i])[-1] for i in range(samples)])


_HAND_PATH_KEYS = ("ee_trajectory", "end_effector_trajectory", "ee_path", "hand_path")
_JOINT_PATH_KEYS = ("joint_trajectory", "q_trajectory", "qpos")


def tracked_path(arm: ArmModel, info: Mapping[str, Any]) -> np.ndarray | None:
    """Give the (T, 3) hand path a trial's ``info`` records, None when it records none.

    Accepts a wrist path (T, 3) under one of ``ee_trajectory``, ``end_effector_trajectory``,
    ``ee_path``, ``hand_path``, or joint positions (T, 5: shoulder quaternion wxyz, elbow)
    under ``joint_trajectory``, ``q_trajectory``, ``qpos``, run through forward kinematics.
    """
    for key in _HAND_PATH_KEYS:
        path = _floats(info.get(key))
        if path is not None and path.ndim == 2 and path.shape[1] == 3 and len(path) >= 2:
            return path
    for key in _JOINT_PATH_KEYS:
        joints = _floats(info.get(key))
        if joints is not None and joints.ndim == 2 and joints.shape[1] == 5 and len(joints) >= 2:
            shoulders = Rotation.from_quat(joints[:, :4], scalar_first=True)
            return np.stack(
                [arm_points(arm, shoulders[i], joints[i, 4])[-1] for i in range(len(joints))]
            )
    return None


def tracking_note(best: Trial | None, has_path: bool, replaying: int | None = None) -> str:
    """Give the label beside the PD arm: what the paths are and how well the best gains track;
    `replaying`: the number of the trial whose episode the arm replays, if it does."""
    arm = "arm at home" if replaying is None else f"arm: trial {replaying}'s episode (MuJoCo)"
    lines = [f"{arm}; blue: reference wrist path (one period)"]
    if best is None:
        return "\n".join([*lines, "no trial told yet"])
    if has_path:
        lines.append("red: the best trial's tracked wrist path")
    reward = _scalar(best.reward, math.nan)
    error = _scalar((best.info or {}).get("tracking_error"), math.nan)
    text = f"best trial {best.number}: return {reward:.3g}"
    if math.isfinite(error):
        text += f", mean tracking error {error:.3g} rad"
    return "\n".join([*lines, text])


def path_segments(path: np.ndarray) -> np.ndarray:
    """Give a (T, 3) polyline as (T − 1, 2, 3) segments, the form viser draws."""
    return np.stack([path[:-1], path[1:]], axis=1)


@dataclass(frozen=True)
class TrialCloud:
    """Trials as points over the three most important parameters, scaled into the unit cube."""

    points: np.ndarray  # (n, 3) in [0, 1]; a missing dimension sits at 0.5
    colors: np.ndarray  # (n, 3) uint8
    # Each axis's parameter (x, y, z; fewer when the study has fewer) and its label.
    names: tuple[str, ...] = ()
    labels: tuple[str, ...] = ()


def axis_label(spec: Parameter) -> str:
    """Give a cloud axis's label: the parameter's name and its range in the user's units (a
    choice's first and last category), with "log" for a log scale."""
    if spec.choices is not None:
        return f"{spec.name}: {spec.choices[0]} … {spec.choices[-1]}"
    scale = ", log" if spec.log else ""
    return f"{spec.name}: {float(spec.low or 0.0):.3g} … {float(spec.high or 0.0):.3g}{scale}"


def trial_cloud(study: Study, trials: Sequence[Trial]) -> TrialCloud:
    """Give the point cloud for a study that is neither a grasp nor a PD study: x, y and z are
    its three most important parameters (views.most_important: by the model's widths, else in
    their declared order)."""
    by_name = {p.name: p for p in study.parameters}
    names = tuple(most_important(study, 3))
    specs = [by_name[n] for n in names]
    # A value a parameter cannot take (a missing one) sits in the middle of its axis.
    points = np.full((len(trials), 3), 0.5)
    for i, spec in enumerate(specs):
        axis = axis_of(spec)
        points[:, i] = np.nan_to_num(axis.unit([t.params.get(spec.name) for t in trials]), nan=0.5)
    colors = _state_colors(trials, study.minimize)
    labels = tuple(axis_label(spec) for spec in specs)
    return TrialCloud(points, colors, names, labels)


def task_of(study: Study) -> str:
    """Give how to draw a study: "grasp", "pd" or "generic" (from ``metadata["task"]``)."""
    task = (study.metadata or {}).get("task")
    return task if task in ("grasp", "pd") else "generic"
