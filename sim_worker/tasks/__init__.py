"""The robot tasks a worker runs: the paper's PD-gain tuning (`pd`, and `pd-log` with its gains
on a log scale) and grasp learning (`grasp`)."""

from __future__ import annotations

from sim_worker.tasks._base import Episode, Heartbeat, Parameter, Task

__all__ = ["TASKS", "Episode", "Heartbeat", "Parameter", "Task", "get_task"]

TASKS = ("pd", "pd-log", "grasp")


def get_task(name: str) -> Task:
    """Give a fresh task object for `name` ("pd", "pd-log" or "grasp")."""
    if name in ("pd", "pd-log"):
        from sim_worker.tasks.pd import PDTask

        return PDTask(log_gains=name == "pd-log")
    if name == "grasp":
        from sim_worker.tasks.grasp import GraspTask

        return GraspTask()
    raise ValueError(f"unknown task {name!r}: choose one of {', '.join(TASKS)}")
