"""What every task gives the worker: its parameters, settings, metadata and one episode.

A task is the piece a lab replaces with its own robot: it names the parameters with their
bounds, says how the optimizer should be set up for it, lists the paper's initial trials, and
runs one episode from a parameter dict to a return in [0, 1].
"""

from __future__ import annotations

import math
from abc import ABC, abstractmethod
from collections.abc import Callable, Mapping, Sequence
from dataclasses import dataclass, field
from typing import Any

import numpy as np

Heartbeat = Callable[[], None]
# Called with the simulation's state (a mujoco.MjData) at an episode's start and after every
# step: how a replay records the frames of an episode (sim_worker/replay.py).
Observer = Callable[[Any], None]


@dataclass(frozen=True)
class Episode:
    """The outcome of one episode: its return in [0, 1] and what the study should keep."""

    reward: float
    info: dict[str, Any] = field(default_factory=dict)

    def __post_init__(self) -> None:
        if not (math.isfinite(self.reward) and 0.0 <= self.reward <= 1.0):
            raise ValueError(f"an episode's return must be finite and in [0, 1], got {self.reward}")


@dataclass(frozen=True)
class Parameter:
    """One policy parameter with its bounds and unit, as the study stores it."""

    name: str
    low: float
    high: float
    unit: str = ""
    log: bool = False  # searched on a log scale (low > 0)

    def to_dict(self) -> dict[str, Any]:
        """Give the parameter in the HTTP API's form `{"name", "low", "high"}`, with
        `"log": true` on a log scale."""
        out: dict[str, Any] = {"name": self.name, "low": self.low, "high": self.high}
        if self.log:
            out["log"] = True
        return out


class Task(ABC):
    """A robot task: a parametrised policy whose episodes return a reward in [0, 1]."""

    name: str
    policy_parameters: tuple[Parameter, ...]

    @property
    def parameters(self) -> list[dict[str, Any]]:
        """Give the study's parameters: `[{"name", "low", "high"}]` in policy order."""
        return [p.to_dict() for p in self.policy_parameters]

    @property
    @abstractmethod
    def settings(self) -> dict[str, Any]:
        """Give the optimizer settings (JSON form) the paper uses for this task."""

    @property
    @abstractmethod
    def metadata(self) -> dict[str, Any]:
        """Give the JSON object stored with the study so the dashboard can draw the task."""

    @abstractmethod
    def initial_points(self, rng: np.random.Generator) -> list[dict[str, float]]:
        """Give the paper's initial trials, run before the first mode search."""

    @abstractmethod
    def run_episode(
        self,
        params: Mapping[str, float],
        rng: np.random.Generator,
        heartbeat: Heartbeat | None = None,
    ) -> Episode:
        """Give the return and info of one episode run with the policy `params`."""

    def vector(self, params: Mapping[str, float]) -> np.ndarray:
        """Give `params` as a vector in policy order, checking names and bounds."""
        names = [p.name for p in self.policy_parameters]
        missing = [n for n in names if n not in params]
        unknown = sorted(set(params) - set(names))
        if missing or unknown:
            raise ValueError(
                f"task {self.name!r} needs the parameters {names}; "
                f"missing {missing}, unknown {unknown}"
            )
        x = np.array([float(params[n]) for n in names])
        for p, value in zip(self.policy_parameters, x, strict=True):
            if not (math.isfinite(value) and p.low <= value <= p.high):
                raise ValueError(
                    f"parameter {p.name}={value} is outside its bounds [{p.low}, {p.high}]"
                )
        return x

    def as_params(self, x: Sequence[float] | np.ndarray) -> dict[str, float]:
        """Give a policy vector as the `{name: value}` dict the API uses."""
        return {p.name: float(v) for p, v in zip(self.policy_parameters, x, strict=True)}

    def clip(self, x: np.ndarray) -> np.ndarray:
        """Give `x` clipped into the parameter bounds."""
        low = np.array([p.low for p in self.policy_parameters])
        high = np.array([p.high for p in self.policy_parameters])
        return np.clip(x, low, high)

    @abstractmethod
    def render(self, params: Mapping[str, float], path: str, rng: np.random.Generator) -> str:
        """Save a PNG of an episode run with `params` (offscreen) and give the file's path."""
