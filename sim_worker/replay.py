"""Re-run a told episode in MuJoCo and give its frames: what `merit dashboard` plays in 3-D.

An episode is seeded (the worker draws its noise from `rng([seed, trial id])` and tells that
pair as `info["episode_seed"]`), so running the task again with the trial's parameters and that
seed gives the same episode, and the same return. The replay keeps the model's bodies as
shapes (every geom but the floor: its type, size and colour) and their poses every FRAME_S of
simulated time, with the joint positions (`qpos`) at the same instants.

The dashboard imports nothing of the worker (the package contracts in pyproject.toml), so it
runs this module in a process of its own: `python -m sim_worker.replay` reads one request as
JSON on stdin, `{"task": "pd" | "pd-log" | "grasp", "params": {name: value}, "seed": [s, id]}`,
and writes the replay as JSON on stdout (an error as `{"error": "a sentence"}`, exit code 1).
"""

from __future__ import annotations

import json
import sys
from collections.abc import Mapping, Sequence
from typing import Any

import mujoco
import numpy as np

from sim_worker.tasks import get_task

FRAME_S = 0.02  # seconds of simulated time between two frames (50 per second)
REPLAY_TASKS = ("pd", "pd-log", "grasp")
_SHAPES = {
    int(mujoco.mjtGeom.mjGEOM_SPHERE): "sphere",
    int(mujoco.mjtGeom.mjGEOM_CAPSULE): "capsule",
    int(mujoco.mjtGeom.mjGEOM_ELLIPSOID): "ellipsoid",
    int(mujoco.mjtGeom.mjGEOM_CYLINDER): "cylinder",
    int(mujoco.mjtGeom.mjGEOM_BOX): "box",
}


class _Recorder:
    """Keeps the geoms' poses and the joint positions at every `every`-th state it is shown."""

    def __init__(self, model: mujoco.MjModel, geoms: Sequence[int], every: int) -> None:
        self.model, self.geoms, self.every = model, np.asarray(geoms, dtype=int), every
        self._scratch = mujoco.MjData(model)
        self.seen = 0
        self.times: list[float] = []
        self.positions: list[np.ndarray] = []  # (G, 3) each
        self.wxyzs: list[np.ndarray] = []  # (G, 4) each
        self.qpos: list[np.ndarray] = []  # (nq,) each

    def __call__(self, data: mujoco.MjData) -> None:
        if not np.all(np.isfinite(data.qpos)):
            self.every = 0  # a diverged simulation: the frames end before it
        if self.every and self.seen % self.every == 0:
            # After mj_step the poses (xpos) are those of the step's start, one step behind
            # qpos: the geoms are placed from qpos on a scratch copy, the episode's data
            # untouched (the task reads it after the step).
            scratch = self._scratch
            scratch.qpos[:] = data.qpos
            scratch.mocap_pos[:] = data.mocap_pos
            scratch.mocap_quat[:] = data.mocap_quat
            mujoco.mj_kinematics(self.model, scratch)
            self.times.append(float(data.time))
            self.positions.append(np.array(scratch.geom_xpos[self.geoms]))
            wxyz = np.empty((len(self.geoms), 4))
            for i, g in enumerate(self.geoms):
                mujoco.mju_mat2Quat(wxyz[i], scratch.geom_xmat[g])
            self.wxyzs.append(wxyz)
            self.qpos.append(np.array(data.qpos))
        self.seen += 1


def _qpos_names(model: mujoco.MjModel) -> list[str]:
    """Give a name per qpos entry: a hinge's name, a ball's `name.w`…, a free joint's `name.x`…"""
    names = [""] * model.nq
    suffixes = {
        int(mujoco.mjtJoint.mjJNT_FREE): ("x", "y", "z", "qw", "qx", "qy", "qz"),
        int(mujoco.mjtJoint.mjJNT_BALL): ("qw", "qx", "qy", "qz"),
    }
    for j in range(model.njnt):
        name = mujoco.mj_id2name(model, mujoco.mjtObj.mjOBJ_JOINT, j) or f"joint{j}"
        start = int(model.jnt_qposadr[j])
        parts = suffixes.get(int(model.jnt_type[j]))
        if parts is None:
            names[start] = name
        else:
            for k, part in enumerate(parts):
                names[start + k] = f"{name}.{part}"
    return names


def replay(
    task_name: str, params: Mapping[str, float], seed: Sequence[int], frame_s: float = FRAME_S
) -> dict[str, Any]:
    """Give the frames of the episode of `task_name` run with `params` and the seed `seed`
    (the worker's `[seed, trial id]`), as JSON-ready lists; `reward` and `info` are the
    replayed episode's."""
    if task_name not in REPLAY_TASKS:
        raise ValueError(f"no replay for task {task_name!r}: only {', '.join(REPLAY_TASKS)}")
    task = get_task(task_name)
    model: mujoco.MjModel = task.model  # type: ignore[attr-defined]
    geoms = [g for g in range(model.ngeom) if int(model.geom_type[g]) in _SHAPES]
    recorder = _Recorder(model, geoms, max(1, round(frame_s / model.opt.timestep)))
    rng = np.random.default_rng([int(s) for s in seed])
    episode = task.run_episode(  # type: ignore[call-arg]
        {k: float(v) for k, v in params.items()}, rng, observe=recorder
    )
    positions = np.asarray(recorder.positions)  # (F, G, 3)
    wxyzs = np.asarray(recorder.wxyzs)  # (F, G, 4)
    # A geom that never moves (the table, the pedestal) is sent once, at its first pose.
    moving = [
        bool(
            np.ptp(positions[:, i], axis=0).max() > 1e-9 or np.ptp(wxyzs[:, i], axis=0).max() > 1e-9
        )
        for i in range(len(geoms))
    ]
    shapes = []
    for i, g in enumerate(geoms):
        name = mujoco.mj_id2name(model, mujoco.mjtObj.mjOBJ_GEOM, g)
        body = mujoco.mj_id2name(model, mujoco.mjtObj.mjOBJ_BODY, int(model.geom_bodyid[g]))
        shapes.append(
            {
                "name": name or f"{body}/geom{g}",
                "body": body,
                "type": _SHAPES[int(model.geom_type[g])],
                "size": [float(v) for v in model.geom_size[g]],
                "rgba": [float(v) for v in model.geom_rgba[g]],
                "moving": moving[i],
            }
        )
    return {
        "task": task_name,
        "reward": episode.reward,
        "info": {k: v for k, v in episode.info.items() if _jsonable(v)},
        "seed": [int(s) for s in seed],
        "frame_s": float(frame_s),
        "geoms": shapes,
        "time": np.round(np.asarray(recorder.times), 6).tolist(),
        "position": np.round(positions, 6).tolist(),
        "wxyz": np.round(wxyzs, 6).tolist(),
        "qpos": np.round(np.asarray(recorder.qpos), 6).tolist(),
        "qpos_names": _qpos_names(model),
    }


def _jsonable(value: Any) -> bool:
    return value is None or isinstance(value, bool | int | float | str)


def main(stdin: Any = None, stdout: Any = None) -> int:
    """Read one request from stdin, write its replay to stdout; give the exit status."""
    stdin, stdout = stdin or sys.stdin, stdout or sys.stdout
    try:
        request = json.load(stdin)
        answer = replay(str(request["task"]), request["params"], request["seed"])
    except (KeyError, TypeError, ValueError) as error:
        json.dump({"error": f"{type(error).__name__}: {error}"}, stdout)
        return 1
    json.dump(answer, stdout, allow_nan=False)
    return 0


if __name__ == "__main__":
    sys.exit(main())
