"""The parameter space: validated parameters and the map to and from the model's unit box.

Notation: d parameters, n points. A point in the user's units is a row of d numbers ``X``
(n, d): a float or an integer parameter's value, or a choice parameter's index into its
choices. The model works in the unit box [0, 1]^D, ``U`` (n, D), with D ≥ d:

- a float parameter is one coordinate, (x - low) / (high - low), or (log x - log low) /
  (log high - log low) when it is ``log``;
- an integer parameter is the same coordinate; a point is rounded to the nearest integer in
  the user's units (in log space too), so the model sees only integer points;
- a choice parameter of k choices is k coordinates, one per choice, and a point is the
  one-hot vertex of its choice: the GP gives each choice its own width, so the kernel between
  two different choices is learnt, and the mode search runs in the relaxed cube, decoded by
  the largest coordinate ("one-hot with its own width").

``snap`` takes a relaxed point to the nearest point the user can run (integers rounded,
choices one-hot); on a space of plain float parameters it is the identity.
"""

from __future__ import annotations

import itertools
import math
from collections.abc import Mapping, Sequence
from dataclasses import dataclass
from typing import Any

import numpy as np
from numpy.typing import ArrayLike, NDArray

# Points this far outside the box (in unit-box units) are still accepted and clipped: it is
# the round-off of a value that was scaled to original units and back.
BOUNDS_TOLERANCE = 1e-9
# An integer parameter's told value may differ from an integer by this much (round-off).
INTEGER_TOLERANCE = 1e-9
KINDS = ("float", "int", "choice")


@dataclass(frozen=True)
class Parameter:
    """One parameter: a float or integer range (``log`` for a log scale), or choices."""

    name: str
    low: float
    high: float
    kind: str = "float"  # "float", "int" or "choice"
    log: bool = False
    choices: tuple[Any, ...] | None = None

    @property
    def width(self) -> int:
        """Gives the number of unit-box coordinates it takes: k for k choices, else 1."""
        return len(self.choices) if self.choices is not None else 1


def parameter(spec: Mapping[str, Any] | Parameter, index: int = 0) -> Parameter:
    """Gives the Parameter of a JSON-like spec, or a ValueError that names what is wrong.

    ``{"name": "kp", "low": 1, "high": 1e4, "log": true}``, ``{"name": "n", "low": 1,
    "high": 8, "type": "int"}`` or ``{"name": "finger", "choices": ["a", "b", "c"]}``; the
    name is optional (``x{index}``).
    """
    if isinstance(spec, Parameter):
        return spec
    if not isinstance(spec, Mapping):
        raise ValueError(f"parameter {index} must be an object, got {spec!r}")
    name = str(spec.get("name", f"x{index}"))
    known = {"name", "low", "high", "type", "log", "choices"}
    unknown = sorted(set(spec) - known)
    if unknown:
        raise ValueError(f"parameter {name!r} has unknown key(s) {unknown}: use {sorted(known)}")
    choices = spec.get("choices")
    kind = spec.get("type", "choice" if choices is not None else "float")
    if kind not in KINDS:
        raise ValueError(f"parameter {name!r} has type {kind!r}: choose one of {KINDS}")
    log = spec.get("log", False)
    if not isinstance(log, bool):
        raise ValueError(f"parameter {name!r}: log must be true or false, got {log!r}")
    if kind == "choice":
        if choices is None or isinstance(choices, str) or not isinstance(choices, Sequence):
            raise ValueError(f"parameter {name!r} of type 'choice' needs a list of choices")
        values = tuple(choices)
        if len(values) < 2:
            raise ValueError(f"parameter {name!r} needs at least two choices, got {list(values)}")
        if len(set(map(repr, values))) != len(values):
            raise ValueError(f"parameter {name!r} has repeated choices: {list(values)}")
        if log or "low" in spec or "high" in spec:
            raise ValueError(f"parameter {name!r} has choices: it takes no low, high or log")
        return Parameter(name, 0.0, float(len(values) - 1), "choice", False, values)
    if choices is not None:
        raise ValueError(f"parameter {name!r} of type {kind!r} takes low and high, not choices")
    low, high = _finite(name, "low", spec.get("low")), _finite(name, "high", spec.get("high"))
    if low >= high:
        raise ValueError(
            f"parameter {name!r} has low >= high ({low} >= {high}): "
            "give each parameter a range with low < high"
        )
    if log and low <= 0.0:
        raise ValueError(f"parameter {name!r} is on a log scale: it needs low > 0, got {low}")
    _resolvable(name, low, high)
    if log:
        _resolvable(name + " (log)", math.log(low), math.log(high))
    if kind == "int" and (low != math.floor(low) or high != math.floor(high)):
        raise ValueError(
            f"parameter {name!r} is an integer: low and high must be integers, got {low} and {high}"
        )
    return Parameter(name, low, high, kind, log, None)


# What the GP can resolve in float64: bounds no larger than MAX_BOUND in magnitude, and a span
# at least MIN_RELATIVE_SPAN of the larger |bound| (and MIN_SPAN in absolute terms). A value
# near |x| is known to 2.2e-16 |x|, so in the unit box to 2.2e-16 |x| / span ≤ 2.2e-10: finer
# than the 1e-9 at which two points are the same point (SAME_POINT), so a told point is
# recognised as the design point or suggestion it came from.
MAX_BOUND = 1e15
MIN_RELATIVE_SPAN = 1e-6
MIN_SPAN = 1e-100


def _resolvable(name: str, low: float, high: float) -> None:
    """Raises a ValueError when [low, high] is beyond what the model's arithmetic resolves."""
    if max(abs(low), abs(high)) > MAX_BOUND:
        raise ValueError(
            f"parameter {name!r} has a bound beyond ±{MAX_BOUND:g} ({low}, {high}): rescale it "
            "(a unit of 1e3 or 1e6), or give it a log scale"
        )
    span = high - low
    if span < MIN_SPAN or span < MIN_RELATIVE_SPAN * max(abs(low), abs(high)):
        raise ValueError(
            f"parameter {name!r} has a range too narrow for float64 ({low}, {high}): its span "
            f"must be at least {MIN_RELATIVE_SPAN:g} of its larger bound and {MIN_SPAN:g}; "
            "shift or rescale it"
        )


def _finite(name: str, key: str, value: Any) -> float:
    if isinstance(value, bool) or not isinstance(value, int | float) or not math.isfinite(value):
        raise ValueError(f"parameter {name!r} needs a finite number {key}, got {value!r}")
    return float(value)


class ParameterSpace:
    """d parameters (floats, integers, choices) and their map to the model's unit box."""

    def __init__(
        self,
        bounds: Sequence[tuple[float, float]] | ArrayLike | None = None,
        parameters: Sequence[Mapping[str, Any] | Parameter] | None = None,
    ) -> None:
        if (bounds is None) == (parameters is None):
            raise ValueError("give either bounds, (low, high) pairs, or parameters")
        if parameters is not None:
            if isinstance(parameters, Mapping | str) or not isinstance(parameters, Sequence):
                raise ValueError("parameters must be a list of parameter objects")
            if len(parameters) == 0:
                raise ValueError("parameters must not be empty")
            self.parameters = tuple(parameter(p, i) for i, p in enumerate(parameters))
            names = [p.name for p in self.parameters]
            if len(set(names)) != len(names):
                raise ValueError(f"parameter names must be unique, got {names}")
        else:
            self.parameters = _from_bounds(bounds)
        self.low: NDArray[np.float64] = np.array([p.low for p in self.parameters])
        self.high: NDArray[np.float64] = np.array([p.high for p in self.parameters])
        self._plain = all(p.kind == "float" and not p.log for p in self.parameters)
        # Column slices of each parameter in the unit box.
        starts = np.cumsum([0] + [p.width for p in self.parameters])
        self._slices = [slice(int(a), int(b)) for a, b in itertools.pairwise(starts)]

    @property
    def dim(self) -> int:
        """Gives the number of parameters d."""
        return len(self.parameters)

    @property
    def unit_dim(self) -> int:
        """Gives D, the number of the model's unit-box coordinates (d without choices)."""
        return self._slices[-1].stop

    @property
    def plain(self) -> bool:
        """Gives whether every parameter is a float on a linear scale (U is X rescaled)."""
        return self._plain

    @property
    def bounds(self) -> list[tuple[float, float]]:
        """Gives the bounds as a list of (low, high) floats (a choice: 0, k - 1)."""
        return [(float(lo), float(hi)) for lo, hi in zip(self.low, self.high, strict=True)]

    def expand(self, values: NDArray[np.float64]) -> NDArray[np.float64]:
        """Gives per-parameter values (d,) repeated over each parameter's coordinates (D,)."""
        if self._plain:
            return values
        return np.concatenate(
            [np.full(p.width, v) for p, v in zip(self.parameters, values, strict=True)]
        )

    def to_unit(self, X: NDArray[np.float64]) -> NDArray[np.float64]:
        """Gives points (n, d) in the user's units in the unit box (n, D), no checks."""
        if self._plain:
            return (X - self.low) / (self.high - self.low)
        columns = []
        for j, p in enumerate(self.parameters):
            x = X[:, j]
            if p.kind == "choice":
                columns.append(np.eye(p.width)[np.rint(x).astype(int)])
            elif p.log:
                lo, hi = math.log(p.low), math.log(p.high)
                columns.append(((np.log(np.maximum(x, p.low)) - lo) / (hi - lo))[:, None])
            else:
                columns.append(((x - p.low) / (p.high - p.low))[:, None])
        return np.hstack(columns)

    def from_unit(self, U: NDArray[np.float64]) -> NDArray[np.float64]:
        """Gives unit-box points (n, D) in the user's units (n, d), exactly inside the bounds:
        integers rounded, a choice the index of its largest coordinate."""
        if self._plain:
            return np.clip(self.low + U * (self.high - self.low), self.low, self.high)
        X = np.empty((U.shape[0], self.dim))
        for j, (p, cols) in enumerate(zip(self.parameters, self._slices, strict=True)):
            u = np.clip(U[:, cols], 0.0, 1.0)
            if p.kind == "choice":
                X[:, j] = np.argmax(u, axis=1)
                continue
            u = u[:, 0]
            if p.log:
                lo, hi = math.log(p.low), math.log(p.high)
                x = np.exp(lo + u * (hi - lo))
            else:
                x = p.low + u * (p.high - p.low)
            if p.kind == "int":
                x = np.rint(x)
            X[:, j] = np.clip(x, p.low, p.high)
        return X

    def snap(self, U: NDArray[np.float64]) -> NDArray[np.float64]:
        """Gives the runnable points (n, D) nearest relaxed ones: integers rounded, choices
        one-hot; the identity on plain float parameters."""
        if self._plain:
            return U
        snapped = np.clip(self.to_unit(self.from_unit(U)), 0.0, 1.0)
        for p, cols in zip(self.parameters, self._slices, strict=True):
            if p.kind == "float":
                # A float is runnable anywhere in the box: left as it was, since the round trip
                # through the user's units (an exp and a log on a log scale) may move it an ulp.
                snapped[:, cols] = np.clip(U[:, cols], 0.0, 1.0)
        return snapped

    def neighbours(self, u: NDArray[np.float64]) -> NDArray[np.float64]:
        """Gives the runnable points (m, D) that differ from the runnable point u (D,) in one
        integer or choice parameter: every other choice; every other integer when there are
        at most 64, else those 1, 2, 4, … steps away. Empty for float parameters only."""
        x = self.from_unit(u[None, :])[0]
        rows = []
        for j, p in enumerate(self.parameters):
            if p.kind == "float":
                continue
            if p.kind == "choice" or p.high - p.low <= 64:
                values = np.arange(p.low, p.high + 1.0)
            else:
                steps = 2.0 ** np.arange(int(math.log2(p.high - p.low)) + 1)
                values = np.concatenate([x[j] - steps, x[j] + steps])
                values = values[(values >= p.low) & (values <= p.high)]
            values = values[values != x[j]]
            block = np.repeat(x[None, :], values.shape[0], axis=0)
            block[:, j] = values
            rows.append(block)
        if not rows:
            return np.empty((0, self.unit_dim))
        return self.to_unit(np.vstack(rows))

    def validate(self, X: ArrayLike, what: str = "x") -> NDArray[np.float64]:
        """Gives points (n, D) in the unit box, or a ValueError saying what is wrong.

        Accepts one point of shape (d,) or many of shape (n, d) in the user's units (a choice
        as its index).
        """
        try:
            arr = np.asarray(X, dtype=float)
        except (TypeError, ValueError) as exc:
            raise ValueError(f"{what} must be numbers: {exc}") from exc
        if arr.ndim == 1:
            arr = arr[None, :]
        if arr.ndim != 2 or arr.shape[1] != self.dim:
            raise ValueError(
                f"{what} must have shape (d,) or (n, d) with d = {self.dim} parameters, "
                f"got shape {np.shape(X)}"
            )
        if not np.all(np.isfinite(arr)):
            raise ValueError(f"{what} contains NaN or infinite values: {arr.tolist()}")
        if self._plain:  # the original path: checked and clipped in the unit box
            U = self.to_unit(arr)
            outside = np.any((U < -BOUNDS_TOLERANCE) | (U > 1.0 + BOUNDS_TOLERANCE), axis=1)
        else:  # checked in the user's units: a choice's unit coordinates are one-hot
            span = self.high - self.low
            outside = np.any(
                (arr < self.low - BOUNDS_TOLERANCE * span)
                | (arr > self.high + BOUNDS_TOLERANCE * span),
                axis=1,
            )
        if np.any(outside):
            i = int(np.flatnonzero(outside)[0])
            raise ValueError(
                f"{what} {arr[i].tolist()} is outside the bounds {self.bounds}: "
                "every parameter must lie within its [low, high]"
            )
        if self._plain:
            return np.clip(U, 0.0, 1.0)  # (n, d)
        for j, p in enumerate(self.parameters):
            if p.kind == "float":
                continue
            off = np.abs(arr[:, j] - np.rint(arr[:, j])) > INTEGER_TOLERANCE
            if np.any(off):
                value = arr[int(np.flatnonzero(off)[0]), j]
                meaning = "an index into its choices" if p.kind == "choice" else "an integer"
                raise ValueError(f"{what}: parameter {p.name!r} takes {meaning}, got {value}")
        return np.clip(self.to_unit(np.clip(arr, self.low, self.high)), 0.0, 1.0)  # (n, D)

    def decode(self, x: ArrayLike) -> dict[str, Any]:
        """Gives one point (d,) in the user's units as {name: value}: a float, an int, or the
        choice itself."""
        row = np.asarray(x, dtype=float).reshape(-1)
        out: dict[str, Any] = {}
        for p, v in zip(self.parameters, row, strict=True):
            if p.choices is not None:
                out[p.name] = p.choices[round(float(v))]
            elif p.kind == "int":
                out[p.name] = round(float(v))
            else:
                out[p.name] = float(v)
        return out


def _from_bounds(bounds: Any) -> tuple[Parameter, ...]:
    try:
        b = np.asarray(bounds, dtype=float)
    except (TypeError, ValueError) as exc:
        raise ValueError(
            f"bounds must be a sequence of (low, high) pairs of numbers: {exc}"
        ) from exc
    if b.ndim != 2 or b.shape[1] != 2 or b.shape[0] == 0:
        raise ValueError(
            "bounds must be a non-empty sequence of (low, high) pairs, "
            f"got an array of shape {b.shape}"
        )
    if not np.all(np.isfinite(b)):
        bad = int(np.flatnonzero(~np.all(np.isfinite(b), axis=1))[0])
        raise ValueError(f"bounds of parameter {bad} are not finite: {tuple(b[bad])}")
    inverted = np.flatnonzero(b[:, 0] >= b[:, 1])
    if inverted.size:
        i = int(inverted[0])
        raise ValueError(
            f"parameter {i} has low >= high ({b[i, 0]} >= {b[i, 1]}): "
            "give each parameter a range with low < high"
        )
    for i, (lo, hi) in enumerate(b):
        _resolvable(f"x{i}", float(lo), float(hi))
    return tuple(Parameter(f"x{i}", float(lo), float(hi)) for i, (lo, hi) in enumerate(b))
