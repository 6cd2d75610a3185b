"""The server's answers as typed, frozen models: a study, a trial, a prediction.

The client's own copy of the shapes the server documents (app/schemas.py is the server's; the
client imports nothing of it, so it runs where the server is not installed). Validated once,
where an answer enters a program (`Trial.model_validate(answer)`); fields a newer server adds
are ignored, and what an older one lacks takes its default.
"""

from __future__ import annotations

import math
from datetime import datetime
from functools import cached_property
from typing import Any, Literal

from pydantic import BaseModel, ConfigDict, Field

# A parameter's value: a number, or one of a choice parameter's choices.
Value = bool | int | float | str
State = Literal["pending", "complete", "failed", "expired"]


class _Answer(BaseModel):
    model_config = ConfigDict(frozen=True, extra="ignore")


class Parameter(_Answer):
    """One tuned parameter: a float or integer range (`log` for a log scale), or choices."""

    name: str
    low: float | None = None
    high: float | None = None
    type: Literal["float", "int", "choice"] | None = None
    log: bool = False
    choices: tuple[Value, ...] | None = None

    @property
    def numeric(self) -> bool:
        """Whether it takes numbers (a float or integer range), not choices."""
        return self.choices is None

    @property
    def integer(self) -> bool:
        """Whether it takes whole numbers."""
        return self.type == "int"


class Trial(_Answer):
    """A trial as the server lists it (`GET …/trials`)."""

    id: int
    number: int
    study: str = ""
    state: State
    params: dict[str, Value] = Field(default_factory=dict)
    reward: float | None = None
    info: dict[str, Any] | None = None
    mean: float | None = None
    std: float | None = None
    merit: float | None = None
    confidence_share: float | None = None
    shift: float | None = None
    initial: bool = False
    worker: str | None = None
    reason: str | None = None
    released: bool = False
    asked_at: datetime | None = None
    told_at: datetime | None = None
    lease_expires_at: datetime | None = None

    @cached_property  # read for every trial by each view; ignored by == (pydantic ≥ 2.6)
    def told(self) -> bool:
        """Whether it is complete with its reward (a finite number, as the server takes them)."""
        return self.state == "complete" and self.reward is not None and math.isfinite(self.reward)


class Counts(_Answer):
    """How many trials a study has in each state."""

    pending: int = 0
    complete: int = 0
    failed: int = 0
    expired: int = 0


class Model(_Answer):
    """The study's model: its hyperparameters, widths per parameter (unit-box lengths)."""

    amplitude: float | None = None
    noise: float | None = None
    widths: dict[str, float] = Field(default_factory=dict)
    max_step: float | None = None
    kappa: float | None = None
    merit_at_infinity: float | None = None
    fitted_trials: int | None = None
    warped: bool = False
    search: str | None = None
    search_note: str | None = None


class Study(_Answer):
    """A study as the server gives it (`GET /v1/studies/{name}`; the list leaves `metadata`
    and `model` out)."""

    name: str
    parameters: tuple[Parameter, ...] = ()
    settings: dict[str, Any] = Field(default_factory=dict)
    metadata: dict[str, Any] | None = None
    direction: Literal["maximize", "minimize"] = "maximize"
    created_at: datetime | None = None
    counts: Counts = Counts()
    best: Trial | None = None
    model: Model | None = None

    @property
    def minimize(self) -> bool:
        """Whether its rewards are costs: its best is its lowest."""
        return self.direction == "minimize"


class Prediction(_Answer):
    """μ, σ and the merit at one point (`POST …/predict`), and the noise σs of a trial there
    (None from a server that does not report it)."""

    mean: float
    std: float
    merit: float
    noise: float | None = None


class Recommendation(_Answer):
    """The point to deploy (`GET …/recommendation`): the told trial of the best posterior mean."""

    trial_id: int
    params: dict[str, Value]
    mean: float
    std: float
    reward: float
