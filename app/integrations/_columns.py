"""How one parameter of a host tool (an Optuna distribution, a Tune domain) is one parameter of
Merit's optimizer, and its values back and forth: what both integrations share."""

from __future__ import annotations

import math
from dataclasses import dataclass
from numbers import Real
from typing import Any


@dataclass(frozen=True)
class Column:
    """A float or integer range (``log`` for a log scale), a stepped range (Merit sees the
    step's index, 0 … ``count``), or ``choices`` (Merit sees the choice's index)."""

    name: str
    low: float = 0.0
    high: float = 0.0
    integer: bool = False
    log: bool = False
    step: float | None = None
    count: int = 0  # the last step's index, with `step`
    choices: tuple[Any, ...] | None = None

    @property
    def spec(self) -> dict[str, Any]:
        """Gives the Merit parameter (`Optimizer(parameters=[...])`)."""
        if self.choices is not None:
            return {"name": self.name, "choices": list(range(len(self.choices)))}
        if self.step is not None:
            return {"name": self.name, "low": 0, "high": self.count, "type": "int"}
        if self.integer:
            return {
                "name": self.name,
                "low": self.low,
                "high": self.high,
                "type": "int",
                "log": self.log,
            }
        return {"name": self.name, "low": self.low, "high": self.high, "log": self.log}

    def to_merit(self, value: Any) -> float | None:
        """Gives Merit's coordinate of a host value, or None when this column does not take
        it (a choice it lacks, a number outside [low, high]: the trial was on another box)."""
        if self.choices is not None:
            index = _index(self.choices, value)
            return None if index is None else float(index)
        v = float(value)
        if not self.low <= v <= self.high:
            return None
        if self.step is not None:
            return float(round((v - self.low) / self.step))
        return v

    def from_merit(self, x: float) -> Any:
        """Gives the host value (a Python float, int or choice) of Merit's coordinate."""
        if self.choices is not None:
            return self.choices[round(x)]
        if self.step is not None:
            value = min(max(self.low + round(x) * self.step, self.low), self.high)
            return round(value) if self.integer else float(value)
        if self.integer:
            return int(min(max(round(x), self.low), self.high))
        return float(min(max(x, self.low), self.high))


def _index(choices: tuple[Any, ...], value: Any) -> int | None:
    """Gives the index of value among the choices (NaN finds a NaN choice, as Optuna's
    CategoricalDistribution does), or None."""
    try:
        return choices.index(value)
    except ValueError:
        if isinstance(value, Real) and math.isnan(value):
            for index, choice in enumerate(choices):
                if isinstance(choice, Real) and math.isnan(choice):
                    return index
        return None
