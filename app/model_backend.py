"""What the server asks of a study's model, and the typed values that cross to it and back.

`ModelBackend` is the one interface: `app.model_cache.ModelCache` computes in this process,
`app.model_runner.ChildProcessModels` in a child process. Both take a study as a `StudyView`
and its trials as a `TrialData`, and answer in the API's own types where one exists.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from datetime import datetime
from typing import Annotated, Any, Protocol

import numpy as np
from pydantic import BaseModel, BeforeValidator, ConfigDict

from app.schemas import Model, Predictions

# A told trial's place in the told order: (told time, trial id).
ToldKey = tuple[datetime, int]
# A told trial as the optimizer sees it: (its place in the told order, x, reward), the reward
# None for a failed trial the model counts (`Optimizer.fail`).
Told = tuple[ToldKey, tuple[float, ...], float | None]


@dataclass(frozen=True)
class StudyView:
    """What the optimizer of one study is built from, read from its row."""

    id: int
    created_at: datetime
    names: tuple[str, ...]
    bounds: tuple[tuple[float, float], ...]
    settings: dict[str, Any]
    initial_points: tuple[tuple[float, ...], ...] | None
    seed: int
    direction: str = "maximize"
    # The optimizer's `parameters=` specs when some parameter is typed (log, int, choice);
    # None when every one is a plain float, whose optimizer is built from `bounds`.
    parameters: tuple[dict[str, Any], ...] | None = None

    @property
    def key(self) -> tuple[int, datetime]:
        """The study's identity across processes (an id reused after a reset has a new time)."""
        return (self.id, self.created_at)


@dataclass(frozen=True)
class TrialData:
    """A study's trials as the optimizer sees them: told ones in told order, pending points."""

    told: tuple[Told, ...]
    pending: tuple[tuple[float, ...], ...]
    max_trial_id: int

    def order(self) -> list[ToldKey]:
        """Gives the told trials' keys, in told order."""
        return [key for key, _, _ in self.told]


def _finite_or_none(value: Any) -> float | None:
    """Gives the value as a float, or None for NaN (JSON has no NaN; the contract uses null)."""
    if value is None:
        return None
    number = float(value)
    return number if math.isfinite(number) else None


def _plain_vector(value: Any) -> tuple[float, ...]:
    return tuple(float(v) for v in np.asarray(value, float))


FiniteOrNone = Annotated[float | None, BeforeValidator(_finite_or_none)]


class Suggested(BaseModel):
    """An optimizer's Suggestion as plain values, NaN as None: the point and what the model
    expects of it, the fields a stored trial keeps (`Suggested.model_validate(suggestion,
    from_attributes=True)`; `expectation()` gives them by the trial's column names)."""

    model_config = ConfigDict(frozen=True, from_attributes=True)

    x: Annotated[tuple[float, ...], BeforeValidator(_plain_vector)]
    mean: FiniteOrNone
    std: FiniteOrNone
    merit: FiniteOrNone
    confidence_share: FiniteOrNone
    shift: FiniteOrNone
    initial: Annotated[bool, BeforeValidator(bool)]
    # False: the mode search stopped at the study's deadline (search_seconds); not stored.
    complete: Annotated[bool, BeforeValidator(bool)] = True

    def expectation(self) -> dict[str, Any]:
        """Gives the fields a trial stores but the point: mean, std, merit, confidence_share,
        shift, initial."""
        return self.model_dump(exclude={"x", "complete"})


@dataclass(frozen=True)
class Recommended:
    """The point to deploy as the model sees it: the told trial's key, its point, μ, σ, reward."""

    key: ToldKey
    x: tuple[float, ...]
    mean: float
    std: float
    reward: float


@dataclass(frozen=True)
class Fitted:
    """The model's hyperparameters for some told trials, and whether they are final: the ones
    the fit schedule wants (no background fit will change them for the same trials)."""

    model: Model
    final: bool


class ModelBackend(Protocol):
    """Computes on each study's optimizer, brought up to date with the trials passed in.

    Callers serialise the calls on one study (`ModelRunner.lock`).
    """

    def warm(self) -> None:
        """Loads what the first real call would otherwise load inside it."""

    def suggest_batch(self, view: StudyView, data: TrialData, k: int) -> list[Suggested]:
        """Gives the study's next k trials for `data`, each pending for the next ones."""
        ...

    def predict(self, view: StudyView, data: TrialData, X: list[list[float]]) -> Predictions:
        """Gives μ, σ and merit at the points X (original units)."""
        ...

    def hyperparameters(self, view: StudyView, data: TrialData) -> Fitted:
        """Gives the model's hyperparameters for `data`."""
        ...

    def recommend(self, view: StudyView, data: TrialData) -> Recommended:
        """Gives the told trial of the best posterior mean (`Optimizer.recommend`)."""
        ...

    def close(self) -> None:
        """Stops what the backend started (processes, threads), waiting until they stopped."""
