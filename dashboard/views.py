"""Pure transforms from the REST API's JSON (docs/INTERFACES.md) to what the page shows.

Nothing here touches the network or viser, so every plot series can be unit-tested from plain
dicts. Notation: ``n`` trials of a study, ``g`` grid points of the merit slice.

Trial numbers are 1-based ranks of a trial in its study's id order (ids are global across
studies, so the rank is what a person counts as "the 12th trial").
"""

from __future__ import annotations

import csv
import io
import math
from collections.abc import Mapping, Sequence
from dataclasses import dataclass
from typing import Any

import numpy as np

Trial = Mapping[str, Any]
Study = Mapping[str, Any]

# The model's terms, in one line under its numbers in the summary.
MODEL_TERMS = (
    "*σa: how far returns vary over the box (the kernel's amplitude); σs: the noise of one "
    "return; κ: the weight of σ in the merit μ + κσ; max step: the longest step of the mode "
    "search; widths: how far along each parameter (as a share of its range) returns stay "
    "alike; merit at ∞: κσa, the merit of a point far from every trial.*"
)

# Fig. 4C's threshold: below half of the merit from the confidence term a choice counts as
# exploitative rather than exploratory.
EXPLORATION_LINE = 50.0


def _number(value: Any) -> float:
    """Give a JSON value as a float, NaN when it is missing or not a number."""
    if isinstance(value, bool) or not isinstance(value, int | float):
        return math.nan
    return float(value)


def ordered(trials: Sequence[Trial]) -> list[Trial]:
    """Give the trials sorted by id, the order in which they were asked."""
    return sorted(trials, key=lambda t: int(t.get("id", 0)))


@dataclass(frozen=True)
class ReturnSeries:
    """Fig. 4A: return per complete trial, the best so far, the merit of a point at infinity."""

    trial: np.ndarray  # (c,) trial numbers of the complete trials
    reward: np.ndarray  # (c,)
    best_so_far: np.ndarray  # (c,) running maximum of reward
    merit_at_infinity: np.ndarray  # (c,) constant: the current model's κ σa

    def as_data(self) -> tuple[np.ndarray, ...]:
        """Give the arrays in uPlot's order: x first, then one array per series."""
        return (self.trial, self.reward, self.best_so_far, self.merit_at_infinity)


def merit_at_infinity(study: Study) -> float:
    """Give the merit far from every trial: μ = 0 (the prior mean) plus κ σa.

    Uses the server's ``model.merit_at_infinity`` when present, else κ·amplitude, else NaN.
    """
    model = study.get("model") or {}
    value = _number(model.get("merit_at_infinity"))
    if math.isnan(value):
        kappa = _number(model.get("kappa"))
        value = (1.0 if math.isnan(kappa) else kappa) * _number(model.get("amplitude"))
    return value


def return_series(study: Study, trials: Sequence[Trial]) -> ReturnSeries:
    """Give plot A's series: every complete trial's reward at its number in the study (0, 1, …,
    as the trial table and the summary count), the best so far (the lowest for a cost)."""
    numbers, rewards = [], []
    for index, trial in enumerate(ordered(trials)):
        reward = _number(trial.get("reward"))
        if trial.get("state") == "complete" and math.isfinite(reward):
            number = _number(trial.get("number"))
            numbers.append(number if math.isfinite(number) else float(index))
            rewards.append(reward)
    reward_array = np.asarray(rewards, dtype=float)
    running = np.minimum if minimizes(study) else np.maximum
    best = running.accumulate(reward_array) if rewards else reward_array
    line = np.full(len(rewards), merit_at_infinity(study))
    return ReturnSeries(np.asarray(numbers, dtype=float), reward_array, best, line)


@dataclass(frozen=True)
class TrialSeries:
    """One quantity per trial, at the trials where it is defined, plus an optional flat line."""

    trial: np.ndarray  # (k,) trial numbers
    value: np.ndarray  # (k,)
    line: np.ndarray | None = None  # (k,) a horizontal reference, or None

    def as_data(self) -> tuple[np.ndarray, ...]:
        """Give the arrays in uPlot's order: x first, then one array per series."""
        if self.line is None:
            return (self.trial, self.value)
        return (self.trial, self.value, self.line)


def _per_trial(trials: Sequence[Trial], key: str, *, chosen_only: bool) -> tuple[list, list]:
    """Give (trial numbers, values) of the trials whose ``key`` is a finite number."""
    numbers, values = [], []
    for number, trial in enumerate(ordered(trials), start=1):
        if chosen_only and trial.get("initial", False):
            continue
        value = _number(trial.get(key))
        if math.isfinite(value):
            numbers.append(float(number))
            values.append(value)
    return numbers, values


def shift_series(trials: Sequence[Trial]) -> TrialSeries:
    """Give plot B: the shift from the previous told trial, in width units (Fig. 4B)."""
    numbers, values = _per_trial(trials, "shift", chosen_only=False)
    return TrialSeries(np.asarray(numbers, dtype=float), np.asarray(values, dtype=float))


def confidence_series(trials: Sequence[Trial]) -> TrialSeries:
    """Give plot C: the percentage of each chosen trial's merit from κσ, with the 50 % line.

    Initial points were not chosen by the mode search, so they are left out (Fig. 4C).
    """
    numbers, values = _per_trial(trials, "confidence_share", chosen_only=True)
    percent = 100.0 * np.clip(np.asarray(values, dtype=float), 0.0, 1.0)
    line = np.full(len(numbers), EXPLORATION_LINE)
    return TrialSeries(np.asarray(numbers, dtype=float), percent, line)


def minimizes(study: Study) -> bool:
    """Give whether the study's rewards are costs (`direction: "minimize"`): its best is its
    lowest."""
    return study.get("direction") == "minimize"


def best_trial(trials: Sequence[Trial], minimize: bool = False) -> Trial | None:
    """Give the complete trial with the highest reward (`minimize`: the lowest; the earliest on
    a tie), None if none."""
    sign = -1.0 if minimize else 1.0
    best: Trial | None = None
    for trial in ordered(trials):
        reward = sign * _number(trial.get("reward"))
        complete = trial.get("state") == "complete" and math.isfinite(reward)
        if complete and (best is None or reward > sign * _number(best.get("reward"))):
            best = trial
    return best


def with_trials(study: Study, trials: Sequence[Trial]) -> dict[str, Any]:
    """Give the study with its counts and best trial recomputed from ``trials``.

    Lets the page show a fresh trial list with a study (and its model) read a little earlier.
    """
    counts = {"pending": 0, "complete": 0, "failed": 0, "expired": 0}
    for trial in trials:
        state = str(trial.get("state"))
        counts[state] = counts.get(state, 0) + 1
    return {**study, "counts": counts, "best": best_trial(trials, minimizes(study))}


def parameter_names(study: Study) -> list[str]:
    """Give the names of the study's numeric parameters (a slice's possible axes; a choice
    parameter is none), in their declared order."""
    return [str(p["name"]) for p in study.get("parameters", []) if p.get("choices") is None]


def _middle(spec: Mapping[str, Any]) -> Any:
    """Give the middle of a parameter's range: its first choice, the geometric middle on a log
    scale, a whole number for an integer."""
    if spec.get("choices") is not None:
        return spec["choices"][0]
    low, high = float(spec["low"]), float(spec["high"])
    middle = math.sqrt(low * high) if spec.get("log") else 0.5 * (low + high)
    return round(middle) if spec.get("type") == "int" else middle


def incumbent(study: Study) -> dict[str, Any]:
    """Give the best trial's parameters, or the middle of the box when nothing is told yet."""
    best = study.get("best") or {}
    params = best.get("params") or {}
    point = {}
    for p in study.get("parameters", []):
        value = params.get(p["name"])
        if p.get("choices") is not None:
            point[p["name"]] = value if value in p["choices"] else _middle(p)
        else:
            number = _number(value)
            point[p["name"]] = value if math.isfinite(number) else _middle(p)
    return point


def slice_points(study: Study, name: str, count: int = 61) -> list[dict[str, Any]]:
    """Give up to ``count`` points along numeric parameter ``name`` from low to high through the
    incumbent: evenly spaced on its scale (log or linear), whole numbers for an integer."""
    spec = next((p for p in study.get("parameters", []) if p["name"] == name), None)
    if spec is None or spec.get("choices") is not None:
        raise ValueError(f"study {study.get('name')!r} has no numeric parameter {name!r}")
    base = incumbent(study)
    low, high = float(spec["low"]), float(spec["high"])
    grid = np.geomspace(low, high, count) if spec.get("log") else np.linspace(low, high, count)
    if spec.get("type") == "int":
        return [{**base, name: int(v)} for v in np.unique(np.rint(grid))]
    return [{**base, name: float(v)} for v in grid]


@dataclass(frozen=True)
class MeritSlice:
    """μ, μ ± σ and the merit along one parameter, with the trials projected onto it.

    The grid and the trials share one x array (uPlot draws every series over one x). The
    model's curves are interpolated at the trials' values so they have no holes; the trials
    series is NaN at grid points. uPlot's auto-range would turn that NaN into an empty plot,
    so the y range is fixed from the data (``y_range``).
    """

    x: np.ndarray  # (g + c,) sorted parameter values
    mean: np.ndarray  # (g + c,)
    upper: np.ndarray  # (g + c,) μ + σ
    lower: np.ndarray  # (g + c,) μ − σ
    merit: np.ndarray  # (g + c,)
    trials: np.ndarray  # (g + c,) reward of the complete trials at their value, NaN elsewhere

    def as_data(self) -> tuple[np.ndarray, ...]:
        """Give the arrays in uPlot's order: x first, then one array per series."""
        return (self.x, self.mean, self.upper, self.lower, self.merit, self.trials)

    @property
    def y_range(self) -> tuple[float, float]:
        """Give (low, high) covering every finite value with 5 % margins; (0, 1) if none."""
        values = np.concatenate([self.lower, self.upper, self.merit, self.trials])
        values = values[np.isfinite(values)]
        if values.size == 0:
            return (0.0, 1.0)
        low, high = float(values.min()), float(values.max())
        margin = 0.05 * (high - low) if high > low else 0.05
        return (low - margin, high + margin)


def merit_slice(
    name: str,
    points: Sequence[Mapping[str, float]],
    predictions: Sequence[Mapping[str, Any]],
    trials: Sequence[Trial],
) -> MeritSlice:
    """Give the slice view from the grid, the server's predictions there and the trials."""
    if len(points) != len(predictions):
        raise ValueError(f"{len(points)} slice points but {len(predictions)} predictions")
    grid = np.asarray([p[name] for p in points], dtype=float)  # (g,) ascending
    mean = np.asarray([_number(p.get("mean")) for p in predictions])  # (g,)
    std = np.asarray([_number(p.get("std")) for p in predictions])  # (g,)
    merit = np.asarray([_number(p.get("merit")) for p in predictions])  # (g,)
    tried_x, tried_r = [], []
    for trial in trials:
        value = _number((trial.get("params") or {}).get(name))
        reward = _number(trial.get("reward"))
        if trial.get("state") == "complete" and math.isfinite(value) and math.isfinite(reward):
            tried_x.append(value)
            tried_r.append(reward)
    tried = np.asarray(tried_x, dtype=float)  # (c,)
    x = np.concatenate([grid, tried])  # (g + c,)
    curves = [
        np.concatenate([curve, np.interp(tried, grid, curve)])
        for curve in (mean, mean + std, mean - std, merit)
    ]
    dots = np.concatenate([np.full(len(grid), math.nan), np.asarray(tried_r, dtype=float)])
    # uPlot needs x ascending; a stable sort keeps a grid point before a trial at the same value.
    order = np.argsort(x, kind="stable")
    mean_s, upper_s, lower_s, merit_s = (c[order] for c in curves)
    return MeritSlice(x[order], mean_s, upper_s, lower_s, merit_s, dots[order])


def _fmt(value: Any, digits: int = 3) -> str:
    """Give a value for a table cell: a number to `digits` digits, a choice (a string or a
    boolean) as it is, an en dash when there is none."""
    if isinstance(value, str | bool):
        return str(value)
    number = _number(value)
    return "–" if math.isnan(number) else f"{number:.{digits}g}"


def summary_markdown(study: Study, trials: Sequence[Trial]) -> str:
    """Give the summary: trial counts, best return and its parameters, the hyperparameters."""
    counts = {"complete": 0, "pending": 0, "failed": 0, "expired": 0}
    for trial in trials:
        state = str(trial.get("state"))
        counts[state] = counts.get(state, 0) + 1
    task = (study.get("metadata") or {}).get("task", "–")
    lines = [
        f"**Study** `{study.get('name')}` (task {task}), {len(trials)} trials",
        "",
        f"**Trials:** {counts['complete']} complete · {counts['pending']} pending"
        f" · {counts['failed']} failed · {counts['expired']} expired",
        "",
    ]
    best = study.get("best")
    if best:
        params = ", ".join(f"{k} = {_fmt(v)}" for k, v in (best.get("params") or {}).items())
        lines.append(
            f"**Best return:** {_fmt(best.get('reward'))} (trial {best.get('number', '–')})"
        )
        lines += ["", f"at {params}", ""]
    else:
        lines += ["**Best return:** none told yet", ""]
    deploy = study.get("recommendation")
    if deploy:
        params = ", ".join(f"{k} = {_fmt(v)}" for k, v in (deploy.get("params") or {}).items())
        lines += [
            f"**To deploy:** μ {_fmt(deploy.get('mean'))} ± {_fmt(deploy.get('std'))} "
            f"(the best posterior mean; told {_fmt(deploy.get('reward'))}) at {params}",
            "",
        ]
    model = study.get("model")
    if model:
        widths = model.get("widths") or {}
        width_text = (
            ", ".join(f"{k} {_fmt(v, 2)}" for k, v in widths.items())
            if isinstance(widths, Mapping)
            else _fmt(widths, 2)
        )
        lines.append(
            f"**Model:** σa {_fmt(model.get('amplitude'))}, σs {_fmt(model.get('noise'))}, "
            f"κ {_fmt(model.get('kappa'))}, max step {_fmt(model.get('max_step'))}, "
            f"merit at ∞ {_fmt(merit_at_infinity(study))}"
        )
        lines += ["", f"**Widths (unit box):** {width_text}", "", MODEL_TERMS]
        if model.get("search"):
            # The server's own words, so the page and GET /v1/studies/{name} say the same.
            lines += ["", f"**Search:** {model['search']}: {model.get('search_note') or ''}"]
    else:
        lines.append("**Model:** none yet (no trial told)")
    return "\n".join(lines)


# The trial table's choices: which trials, in which order, how many to a page.
TABLE_STATES = ("all", "complete", "pending", "failed", "expired")
TABLE_ORDERS = ("newest first", "oldest first", "best first", "worst first")
TABLE_PAGE_SIZE = 25
_COLUMNS = ("mean", "std", "merit", "shift")


@dataclass(frozen=True)
class TrialTable:
    """One page of the trial table, and every trial it selects (all pages), whose CSV is made
    only when asked for (a download), not on every redraw."""

    markdown: str
    names: tuple[str, ...]  # the parameters, the table's columns between return and μ
    rows: tuple[Trial, ...]  # the trials selected, in the table's order
    pages: int
    page: int  # 1-based, within [1, pages]

    @property
    def shown(self) -> int:
        """Gives how many trials the filter selects."""
        return len(self.rows)

    @property
    def csv(self) -> str:
        """Gives every selected trial as CSV: number, state, reward, parameters, μ, σ, merit,
        shift."""
        out = io.StringIO()
        writer = csv.writer(out, lineterminator="\n")
        writer.writerow(["number", "state", "reward", *self.names, *_COLUMNS])
        for t in self.rows:
            params = t.get("params") or {}
            cells = [t.get("number"), t.get("state"), t.get("reward")]
            cells += [params.get(n) for n in self.names] + [t.get(c) for c in _COLUMNS]
            writer.writerow([_table_value(v) for v in cells])
        return out.getvalue()


def _table_value(value: Any) -> str:
    """Give a cell for the CSV: numbers in full, choices as they are, nothing for none."""
    if value is None or (isinstance(value, float) and not math.isfinite(value)):
        return ""
    return str(value)


def trial_table(
    study: Study,
    trials: Sequence[Trial],
    state: str = "all",
    order: str = "newest first",
    page: int = 1,
    page_size: int = TABLE_PAGE_SIZE,
) -> TrialTable:
    """Give every trial of the study in `state` (or all), in `order`, with the page `page`'s
    Markdown table (number, state, return, each parameter in the user's units, μ, σ, merit,
    shift). "best first" puts the best return first (the lowest for a cost), trials without a
    return last."""
    if state not in TABLE_STATES:
        raise ValueError(f"state must be one of {', '.join(TABLE_STATES)}, got {state!r}")
    if order not in TABLE_ORDERS:
        raise ValueError(f"order must be one of {', '.join(TABLE_ORDERS)}, got {order!r}")
    names = tuple(str(p["name"]) for p in study.get("parameters", []))
    rows = [t for t in ordered(trials) if state == "all" or t.get("state") == state]
    if order == "newest first":
        rows = rows[::-1]
    elif order in ("best first", "worst first"):
        # Best first sorts the goodness (the reward, or minus a cost) down, worst first up.
        flip = (-1.0 if minimizes(study) else 1.0) * (-1.0 if order == "best first" else 1.0)

        def key(t: Trial) -> tuple[bool, float]:
            reward = _number(t.get("reward"))
            return (True, 0.0) if math.isnan(reward) else (False, flip * reward)

        rows = sorted(rows, key=key)
    pages = max(1, math.ceil(len(rows) / page_size))
    page = min(max(1, page), pages)
    if not rows:
        markdown = "No trials yet." if state == "all" else f"No {state} trials."
        return TrialTable(markdown, names, (), 1, 1)
    lines = [
        "| # | state | return | " + " | ".join(names) + " | μ | σ | merit | shift |",
        "|" + "---|" * (len(names) + 7),
    ]
    for t in rows[(page - 1) * page_size : page * page_size]:
        params = t.get("params") or {}
        row: list[str] = [
            str(t.get("number", "–")),
            str(t.get("state")),
            _fmt(t.get("reward")),
            *(_fmt(params.get(n)) for n in names),
            *(_fmt(t.get(c), 2 if c == "shift" else 3) for c in _COLUMNS),
        ]
        lines.append("| " + " | ".join(row) + " |")
    return TrialTable("\n".join(lines), names, tuple(rows), pages, page)


def parameter_importance(study: Study) -> list[tuple[str, float, float]]:
    """Give (parameter, width, importance) for each parameter with a fitted or set kernel
    width, most important first: the ARD relevance 1/width, normalised to sum to 1. Empty when
    the study's model has no widths per parameter (no model yet, or one shared width)."""
    widths = (study.get("model") or {}).get("widths")
    if not isinstance(widths, Mapping):
        return []
    named = [(str(k), _number(v)) for k, v in widths.items()]
    named = [(k, w) for k, w in named if math.isfinite(w) and w > 0]
    total = sum(1.0 / w for _, w in named)
    if not named or total <= 0:
        return []
    rows = [(k, w, (1.0 / w) / total) for k, w in named]
    return sorted(rows, key=lambda row: -row[2])


def importance_markdown(study: Study, explanation: str) -> str:
    """Give the Importance tab: the sentence saying what it means, then a bar per parameter,
    or what is missing."""
    rows = parameter_importance(study)
    if not rows:
        missing = (
            "*Nothing yet: the model comes with the first told trial.*"
            if not study.get("model")
            else "*This study's model has no width per parameter, so no importance to show.*"
        )
        return f"{explanation}\n\n{missing}"
    lines = [explanation, "", "| parameter | width | importance | |", "|---|---|---|---|"]
    for name, width, share in rows:
        bar = "█" * max(1, round(20 * share))
        lines.append(f"| {name} | {width:.3g} | {100 * share:.1f} % | {bar} |")
    if (study.get("model") or {}).get("fitted_trials") is None:
        lines += [
            "",
            "These widths are set in the study's settings, not fitted to its trials: the "
            "importances restate that choice (all equal when every width is the same).",
        ]
    else:
        fitted = study["model"]["fitted_trials"]
        lines += ["", f"Widths fitted by marginal likelihood on the first {fitted} told trials."]
    return "\n".join(lines)


@dataclass(frozen=True)
class Axis:
    """One axis of a plot over a parameter, in the user's units: linear, log or categories."""

    name: str
    scale: str  # "linear", "log" or "choice"
    low: float  # the range (a log axis's in the user's units); a choice axis: 0, len − 1
    high: float
    choices: tuple[Any, ...] = ()  # a choice axis's categories, at 0, 1, …
    integer: bool = False  # an integer parameter's: ticks at whole numbers

    @property
    def label(self) -> str:
        """Give the axis's title: the name, and its scale when it is not linear."""
        return f"{self.name} (log)" if self.scale == "log" else self.name

    def position(self, values: Sequence[Any]) -> np.ndarray:
        """Give each value's place on the axis: the number itself (a log axis draws it on a
        log scale), a choice its index; NaN for a missing or unknown value."""
        out = np.full(len(values), math.nan)
        for i, value in enumerate(values):
            if self.scale == "choice":
                if value in self.choices:
                    out[i] = self.choices.index(value)
            else:
                out[i] = _number(value)
        return out

    def unit(self, values: Sequence[Any]) -> np.ndarray:
        """Give each value's place as a share of the axis, 0 at low and 1 at high (log axes
        on their log scale)."""
        x = self.position(values)
        if self.scale == "log":
            with np.errstate(invalid="ignore", divide="ignore"):
                x, low, high = np.log(x), math.log(self.low), math.log(self.high)
        else:
            low, high = self.low, self.high
        return (x - low) / (high - low) if high > low else np.full(len(x), 0.5)


def axis_of(spec: Mapping[str, Any]) -> Axis:
    """Give the axis of one of the study's parameters (its `choices`, `log`, `low`, `high`)."""
    name = str(spec["name"])
    if spec.get("choices") is not None:
        choices = tuple(spec["choices"])
        return Axis(name, "choice", 0.0, float(max(len(choices) - 1, 1)), choices)
    scale = "log" if spec.get("log") else "linear"
    integer = spec.get("type") == "int"
    return Axis(name, scale, float(spec["low"]), float(spec["high"]), integer=integer)


@dataclass(frozen=True)
class ParallelCoordinates:
    """The complete trials over one vertical axis per parameter, coloured by their return."""

    axes: tuple[Axis, ...]
    values: np.ndarray  # (c, d) each trial's value on each axis (user units; choice: index)
    unit: np.ndarray  # (c, d) the same as shares of each axis, for drawing on one frame
    reward: np.ndarray  # (c,)
    number: np.ndarray  # (c,) trial numbers
    scale: tuple[float, float] | None  # the colours' range, the study's lowest to highest


def parallel_coordinates(study: Study, trials: Sequence[Trial]) -> ParallelCoordinates:
    """Give the parallel-coordinates view: every complete trial with a return, one axis per
    parameter in its declared order; the colours' scale is the study's own reward range."""
    axes = tuple(axis_of(p) for p in study.get("parameters", []))
    rows = [
        t
        for t in ordered(trials)
        if t.get("state") == "complete" and math.isfinite(_number(t.get("reward")))
    ]
    columns = [a.position([(t.get("params") or {}).get(a.name) for t in rows]) for a in axes]
    values = np.stack(columns, axis=1) if axes else np.zeros((len(rows), 0))
    unit_columns = [a.unit([(t.get("params") or {}).get(a.name) for t in rows]) for a in axes]
    unit = np.stack(unit_columns, axis=1) if axes else np.zeros((len(rows), 0))
    reward = np.asarray([_number(t.get("reward")) for t in rows], dtype=float)
    numbers = np.asarray([_number(t.get("number", i)) for i, t in enumerate(rows)], dtype=float)
    scale = (float(reward.min()), float(reward.max())) if len(reward) else None
    return ParallelCoordinates(axes, values, unit, reward, numbers, scale)


# The contour's grid: CONTOUR_SIZE values along each of its two parameters, one request.
CONTOUR_SIZE = 30
# The most trials the contour draws (the best ones): thousands of dots would hide it.
CONTOUR_TRIALS = 200


def _grid(spec: Mapping[str, Any], count: int) -> np.ndarray:
    """Give up to `count` values across a numeric parameter's range, on its scale (whole
    numbers for an integer)."""
    low, high = float(spec["low"]), float(spec["high"])
    grid = np.geomspace(low, high, count) if spec.get("log") else np.linspace(low, high, count)
    return np.unique(np.rint(grid)) if spec.get("type") == "int" else grid


def _spec(study: Study, name: str) -> Mapping[str, Any]:
    spec = next((p for p in study.get("parameters", []) if p["name"] == name), None)
    if spec is None or spec.get("choices") is not None:
        raise ValueError(f"study {study.get('name')!r} has no numeric parameter {name!r}")
    return spec


def contour_points(
    study: Study, x: str, y: str, size: int = CONTOUR_SIZE
) -> tuple[np.ndarray, np.ndarray, list[dict[str, Any]]]:
    """Give the contour's grid over numeric parameters `x` and `y` (each on its scale), the
    others at the incumbent (the best trial): (x values (gx,), y values (gy,), the gy·gx
    points to predict at, row by row: y outer, x inner)."""
    if x == y:
        raise ValueError(f"a contour needs two different parameters, got {x!r} twice")
    x_spec, y_spec = _spec(study, x), _spec(study, y)
    xs, ys = _grid(x_spec, size), _grid(y_spec, size)
    base = incumbent(study)

    def cast(spec: Mapping[str, Any], v: float) -> float | int:
        return int(v) if spec.get("type") == "int" else float(v)

    points = [{**base, x: cast(x_spec, vx), y: cast(y_spec, vy)} for vy in ys for vx in xs]
    return xs, ys, points


@dataclass(frozen=True)
class Contour:
    """μ and the merit over two parameters, the others at the best trial, with the trials."""

    x_axis: Axis
    y_axis: Axis
    x: np.ndarray  # (gx,)
    y: np.ndarray  # (gy,)
    mean: np.ndarray  # (gy, gx)
    merit: np.ndarray  # (gy, gx)
    tried: np.ndarray  # (k, 2) the best k ≤ CONTOUR_TRIALS complete trials' two values
    best: tuple[float, float] | None  # the incumbent's values of the two parameters


def contour(
    study: Study,
    x: np.ndarray,
    y: np.ndarray,
    x_name: str,
    y_name: str,
    predictions: Sequence[Mapping[str, Any]],
    trials: Sequence[Trial],
) -> Contour:
    """Give the contour view from its grid (see contour_points) and the server's predictions
    there, in the grid's order, with the complete trials projected onto the plane (the best
    CONTOUR_TRIALS of them)."""
    if len(predictions) != len(x) * len(y):
        raise ValueError(f"a {len(y)}×{len(x)} contour grid but {len(predictions)} predictions")
    shape = (len(y), len(x))
    mean = np.asarray([_number(p.get("mean")) for p in predictions]).reshape(shape)
    merit = np.asarray([_number(p.get("merit")) for p in predictions]).reshape(shape)
    sign = -1.0 if minimizes(study) else 1.0
    complete = [
        t
        for t in trials
        if t.get("state") == "complete" and math.isfinite(_number(t.get("reward")))
    ]
    complete.sort(key=lambda t: -sign * _number(t.get("reward")))
    tried = [
        (_number((t.get("params") or {}).get(x_name)), _number((t.get("params") or {}).get(y_name)))
        for t in complete
    ]
    tried = [p for p in tried if all(map(math.isfinite, p))][:CONTOUR_TRIALS]
    tried_array = np.asarray(tried, dtype=float)
    base = incumbent(study)
    best = (float(base[x_name]), float(base[y_name])) if study.get("best") is not None else None
    return Contour(
        axis_of(_spec(study, x_name)),
        axis_of(_spec(study, y_name)),
        np.asarray(x, dtype=float),
        np.asarray(y, dtype=float),
        mean,
        merit,
        tried_array.reshape(-1, 2),
        best,
    )


def most_important(study: Study, count: int = 3) -> list[str]:
    """Give the names of up to `count` parameters, the most important first (by the model's
    widths, see parameter_importance), then the others in their declared order."""
    names = [str(p["name"]) for p in study.get("parameters", [])]
    ranked = [name for name, _, _ in parameter_importance(study) if name in names]
    rest = [n for n in names if n not in ranked]
    return (ranked + rest)[:count]
