"""Pure transforms from the server's answers (typed by app.client's models) to what the page
shows.

Nothing here touches the network or viser, so every plot series can be unit-tested from
models built by hand. Notation: ``n`` trials of a study, ``g`` grid points of the merit slice.
Trials come in number order, as the server lists them (and dashboard.source.TrialLog keeps
them); a trial's number is its place in its study, 0, 1, 2 …, as the table shows it.
"""

from __future__ import annotations

import csv
import io
import math
from collections.abc import Mapping, Sequence
from dataclasses import dataclass
from typing import Any

import numpy as np

from app.client.models import Counts, Parameter, Prediction, Recommendation, Study, Trial, Value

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
    """Give a value as a float, NaN when it is missing or not a number (a choice)."""
    if isinstance(value, bool) or not isinstance(value, int | float):
        return math.nan
    return float(value)


def told(trials: Sequence[Trial]) -> list[Trial]:
    """Give the complete trials (each with its reward), in their order."""
    return [t for t in trials if t.told]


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
    model = study.model
    if model is None:
        return math.nan
    if model.merit_at_infinity is not None:
        return model.merit_at_infinity
    kappa = 1.0 if model.kappa is None else model.kappa
    return math.nan if model.amplitude is None else kappa * model.amplitude


def return_series(study: Study, trials: Sequence[Trial]) -> ReturnSeries:
    """Give plot A's series: every complete trial's reward at its number, the best so far (the
    lowest for a cost)."""
    complete = told(trials)
    numbers = np.fromiter((t.number for t in complete), dtype=float, count=len(complete))
    rewards = np.fromiter((t.reward or 0.0 for t in complete), dtype=float, count=len(complete))
    running = np.minimum if study.minimize else np.maximum
    best = running.accumulate(rewards) if len(rewards) else rewards
    line = np.full(len(rewards), merit_at_infinity(study))
    return ReturnSeries(numbers, rewards, best, line)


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


def _per_trial(values: Sequence[tuple[int, float | None]]) -> tuple[np.ndarray, np.ndarray]:
    """Give (trial numbers, values) of the (number, value) pairs whose value is finite."""
    kept = [(n, v) for n, v in values if v is not None and math.isfinite(v)]
    numbers = np.fromiter((n for n, _ in kept), dtype=float, count=len(kept))
    return numbers, np.fromiter((v for _, v in kept), dtype=float, count=len(kept))


def shift_series(trials: Sequence[Trial]) -> TrialSeries:
    """Give plot B: the shift from the previous told trial, in width units (Fig. 4B)."""
    return TrialSeries(*_per_trial([(t.number, t.shift) for t in trials]))


def confidence_series(trials: Sequence[Trial]) -> TrialSeries:
    """Give plot C: the percentage of each chosen trial's merit from κσ, with the 50 % line.

    Initial points were not chosen by the mode search, so they are left out (Fig. 4C).
    """
    numbers, values = _per_trial([(t.number, t.confidence_share) for t in trials if not t.initial])
    percent = 100.0 * np.clip(values, 0.0, 1.0)
    return TrialSeries(numbers, percent, np.full(len(numbers), EXPLORATION_LINE))


def best_trial(trials: Sequence[Trial], minimize: bool = False) -> Trial | None:
    """Give the complete trial with the highest reward (`minimize`: the lowest; the earliest on
    a tie), None if none."""
    complete = told(trials)
    if not complete:
        return None
    sign = -1.0 if minimize else 1.0
    return max(complete, key=lambda t: sign * (t.reward or 0.0))


def counts(trials: Sequence[Trial]) -> Counts:
    """Give how many of the trials are in each state."""
    tally = {"pending": 0, "complete": 0, "failed": 0, "expired": 0}
    for trial in trials:
        tally[trial.state] += 1
    return Counts(**tally)


def with_trials(study: Study, trials: Sequence[Trial]) -> Study:
    """Give the study with its counts and best trial recomputed from ``trials``.

    Lets the page show a fresh trial list with a study (and its model) read a little earlier.
    """
    return study.model_copy(
        update={"counts": counts(trials), "best": best_trial(trials, study.minimize)}
    )


def parameter_names(study: Study) -> list[str]:
    """Give the names of the study's numeric parameters (a slice's possible axes; a choice
    parameter is none), in their declared order."""
    return [p.name for p in study.parameters if p.numeric]


def contour_names(study: Study) -> list[str]:
    """Give the names of the parameters a contour may be drawn over: every one, the numeric
    ones first (the first two are the contour's until a viewer picks others), then the choices
    (whose categories make the cells of their axis), each group in its declared order."""
    return parameter_names(study) + [p.name for p in study.parameters if not p.numeric]


def _middle(spec: Parameter) -> Value:
    """Give the middle of a parameter's range: its first choice, the geometric middle on a log
    scale, a whole number for an integer."""
    if spec.choices is not None:
        return spec.choices[0]
    low, high = float(spec.low or 0.0), float(spec.high or 0.0)
    middle = math.sqrt(low * high) if spec.log else 0.5 * (low + high)
    return round(middle) if spec.integer else middle


def incumbent(study: Study) -> dict[str, Value]:
    """Give the best trial's parameters, or the middle of the box when nothing is told yet."""
    params = study.best.params if study.best is not None else {}
    point: dict[str, Value] = {}
    for p in study.parameters:
        value = params.get(p.name)
        if p.choices is not None:
            point[p.name] = value if value is not None and value in p.choices else _middle(p)
        else:
            point[p.name] = value if math.isfinite(_number(value)) else _middle(p)  # type: ignore[assignment]
    return point


def _spec(study: Study, name: str) -> Parameter:
    """Give the study's numeric parameter `name`; ValueError when it has none of that name."""
    spec = next((p for p in study.parameters if p.name == name), None)
    if spec is None or not spec.numeric:
        raise ValueError(f"study {study.name!r} has no numeric parameter {name!r}")
    return spec


def _grid(spec: Parameter, count: int) -> np.ndarray:
    """Give up to `count` values across a numeric parameter's range, on its scale (whole
    numbers for an integer)."""
    low, high = float(spec.low or 0.0), float(spec.high or 0.0)
    grid = np.geomspace(low, high, count) if spec.log else np.linspace(low, high, count)
    return np.unique(np.rint(grid)) if spec.integer else grid


def _cast(spec: Parameter, value: float) -> float | int:
    """Give a grid value as the parameter takes it: an int for an integer."""
    return int(value) if spec.integer else float(value)


def slice_points(study: Study, name: str, count: int = 61) -> list[dict[str, Value]]:
    """Give up to ``count`` points along numeric parameter ``name`` from low to high through the
    incumbent: evenly spaced on its scale (log or linear), whole numbers for an integer."""
    spec = _spec(study, name)
    base = incumbent(study)
    return [{**base, name: _cast(spec, v)} for v in _grid(spec, count)]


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
    spread_upper: np.ndarray  # (g + c,) μ + √(σ² + σs²): where one more trial would fall
    spread_lower: np.ndarray  # (g + c,) μ − √(σ² + σs²)
    merit: np.ndarray  # (g + c,)
    trials: np.ndarray  # (g + c,) reward of the complete trials at their value, NaN elsewhere

    def as_data(self) -> tuple[np.ndarray, ...]:
        """Give the arrays in uPlot's order: x first, then one array per series."""
        return (
            self.x,
            self.mean,
            self.upper,
            self.lower,
            self.spread_upper,
            self.spread_lower,
            self.merit,
            self.trials,
        )

    @property
    def y_range(self) -> tuple[float, float]:
        """Give (low, high) covering every finite value with 5 % margins; (0, 1) if none."""
        values = np.concatenate(
            [self.spread_lower, self.spread_upper, self.lower, self.upper, self.merit, self.trials]
        )
        values = values[np.isfinite(values)]
        if values.size == 0:
            return (0.0, 1.0)
        low, high = float(values.min()), float(values.max())
        margin = 0.05 * (high - low) if high > low else 0.05
        return (low - margin, high + margin)


def merit_slice(
    name: str,
    points: Sequence[Mapping[str, Value]],
    predictions: Sequence[Prediction],
    trials: Sequence[Trial],
) -> MeritSlice:
    """Give the slice view from the grid, the server's predictions there and the trials."""
    if len(points) != len(predictions):
        raise ValueError(f"{len(points)} slice points but {len(predictions)} predictions")
    grid = np.asarray([_number(p[name]) for p in points], dtype=float)  # (g,) ascending
    mean = np.asarray([p.mean for p in predictions], dtype=float)  # (g,)
    std = np.asarray([p.std for p in predictions], dtype=float)  # (g,)
    merit = np.asarray([p.merit for p in predictions], dtype=float)  # (g,)
    # σs of one trial (0 from a server that does not report it): the band's outer part.
    noise = np.asarray([p.noise or 0.0 for p in predictions], dtype=float)  # (g,)
    spread = np.sqrt(std**2 + noise**2)
    pairs = [(_number(t.params.get(name)), t.reward or 0.0) for t in told(trials)]
    pairs = [(v, r) for v, r in pairs if math.isfinite(v)]
    tried = np.asarray([v for v, _ in pairs], dtype=float)  # (c,)
    x = np.concatenate([grid, tried])  # (g + c,)
    curves = [
        np.concatenate([curve, np.interp(tried, grid, curve)])
        for curve in (mean, mean + std, mean - std, mean + spread, mean - spread, merit)
    ]
    dots = np.concatenate([np.full(len(grid), math.nan), np.asarray([r for _, r in pairs])])
    # uPlot needs x ascending; a stable sort keeps a grid point before a trial at the same value.
    order = np.argsort(x, kind="stable")
    mean_s, upper_s, lower_s, spread_up, spread_low, merit_s = (c[order] for c in curves)
    return MeritSlice(
        x[order], mean_s, upper_s, lower_s, spread_up, spread_low, merit_s, dots[order]
    )


def _fmt(value: Any, digits: int = 3) -> str:
    """Give a value for a table cell: a number to `digits` digits, a choice (a string or a
    boolean) as it is, an en dash when there is none."""
    if isinstance(value, str | bool):
        return str(value)
    number = _number(value)
    return "–" if math.isnan(number) else f"{number:.{digits}g}"


def _point_text(params: Mapping[str, Value]) -> str:
    return ", ".join(f"{k} = {_fmt(v)}" for k, v in params.items())


def summary_markdown(
    study: Study, trials: Sequence[Trial], recommendation: Recommendation | None = None
) -> str:
    """Give the summary: trial counts, best return and its parameters, the point to deploy
    (`recommendation`), the hyperparameters."""
    tally = counts(trials)
    task = (study.metadata or {}).get("task", "–")
    lines = [
        f"**Study** `{study.name}` (task {task}), {len(trials)} trials",
        "",
        f"**Trials:** {tally.complete} complete · {tally.pending} pending"
        f" · {tally.failed} failed · {tally.expired} expired",
        "",
    ]
    best = study.best
    if best is not None:
        lines.append(f"**Best return:** {_fmt(best.reward)} (trial {best.number})")
        lines += ["", f"at {_point_text(best.params)}", ""]
    else:
        lines += ["**Best return:** none told yet", ""]
    if recommendation is not None:
        lines += [
            f"**To deploy:** μ {_fmt(recommendation.mean)} ± {_fmt(recommendation.std)} "
            f"(the best posterior mean; told {_fmt(recommendation.reward)}) at "
            f"{_point_text(recommendation.params)}",
            "",
        ]
    model = study.model
    if model is not None:
        width_text = ", ".join(f"{k} {_fmt(v, 2)}" for k, v in model.widths.items())
        lines.append(
            f"**Model:** σa {_fmt(model.amplitude)}, σs {_fmt(model.noise)}, "
            f"κ {_fmt(model.kappa)}, max step {_fmt(model.max_step)}, "
            f"merit at ∞ {_fmt(merit_at_infinity(study))}"
        )
        lines += ["", f"**Widths (unit box):** {width_text}", "", MODEL_TERMS]
        if model.search:
            # The server's own words, so the page and GET /v1/studies/{name} say the same.
            lines += ["", f"**Search:** {model.search}: {model.search_note or ''}"]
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
            cells: list[Any] = [t.number, t.state, t.reward]
            cells += [t.params.get(n) for n in self.names] + [getattr(t, c) for c in _COLUMNS]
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
    names = tuple(p.name for p in study.parameters)
    rows = [t for t in trials if state == "all" or t.state == state]
    if order == "newest first":
        rows = rows[::-1]
    elif order in ("best first", "worst first"):
        # Best first sorts the goodness (the reward, or minus a cost) down, worst first up.
        flip = (-1.0 if study.minimize else 1.0) * (-1.0 if order == "best first" else 1.0)

        def key(t: Trial) -> tuple[bool, float]:
            reward = _number(t.reward)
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
        row: list[str] = [
            str(t.number),
            t.state,
            _fmt(t.reward),
            *(_fmt(t.params.get(n)) for n in names),
            *(_fmt(getattr(t, c), 2 if c == "shift" else 3) for c in _COLUMNS),
        ]
        lines.append("| " + " | ".join(row) + " |")
    return TrialTable("\n".join(lines), names, tuple(rows), pages, page)


def parameter_importance(study: Study) -> list[tuple[str, float, float]]:
    """Give (parameter, width, importance) for each parameter with a fitted or set kernel
    width, most important first: the ARD relevance 1/width, normalised to sum to 1. Empty when
    the study's model has no widths per parameter (no model yet)."""
    widths = study.model.widths if study.model is not None else {}
    named = [(k, w) for k, w in widths.items() if math.isfinite(w) and w > 0]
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
            if study.model is None
            else "*This study's model has no width per parameter, so no importance to show.*"
        )
        return f"{explanation}\n\n{missing}"
    lines = [explanation, "", "| parameter | width | importance | |", "|---|---|---|---|"]
    for name, width, share in rows:
        bar = "█" * max(1, round(20 * share))
        lines.append(f"| {name} | {width:.3g} | {100 * share:.1f} % | {bar} |")
    fitted = study.model.fitted_trials if study.model is not None else None
    if fitted is None:
        lines += [
            "",
            "These widths are set in the study's settings, not fitted to its trials: the "
            "importances restate that choice (all equal when every width is the same).",
        ]
    else:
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
        if self.scale != "choice":
            return np.fromiter((_number(v) for v in values), dtype=float, count=len(values))
        out = np.full(len(values), math.nan)
        for i, value in enumerate(values):
            if value in self.choices:
                out[i] = self.choices.index(value)
        return out

    def unit(self, values: Sequence[Any]) -> np.ndarray:
        """Give each value's place as a share of the axis, 0 at low and 1 at high (log axes
        on their log scale)."""
        return self.share(self.position(values))

    def share(self, x: np.ndarray) -> np.ndarray:
        """Give positions on the axis (`position`'s) as shares of it."""
        if self.scale == "log":
            with np.errstate(invalid="ignore", divide="ignore"):
                x, low, high = np.log(x), math.log(self.low), math.log(self.high)
        else:
            low, high = self.low, self.high
        return (x - low) / (high - low) if high > low else np.full(len(x), 0.5)


def axis_of(spec: Parameter) -> Axis:
    """Give the axis of one of the study's parameters (its `choices`, `log`, `low`, `high`)."""
    if spec.choices is not None:
        choices = tuple(spec.choices)
        return Axis(spec.name, "choice", 0.0, float(max(len(choices) - 1, 1)), choices)
    scale = "log" if spec.log else "linear"
    return Axis(
        spec.name, scale, float(spec.low or 0.0), float(spec.high or 0.0), integer=spec.integer
    )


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
    axes = tuple(axis_of(p) for p in study.parameters)
    rows = told(trials)
    columns = [a.position([t.params.get(a.name) for t in rows]) for a in axes]
    values = np.stack(columns, axis=1) if axes else np.zeros((len(rows), 0))
    unit_columns = [a.share(column) for a, column in zip(axes, columns, strict=True)]
    unit = np.stack(unit_columns, axis=1) if axes else np.zeros((len(rows), 0))
    reward = np.asarray([t.reward for t in rows], dtype=float)
    numbers = np.asarray([t.number for t in rows], dtype=float)
    scale = (float(reward.min()), float(reward.max())) if len(reward) else None
    return ParallelCoordinates(axes, values, unit, reward, numbers, scale)


# The contour's grid: CONTOUR_SIZE values along each of its two parameters, one request.
CONTOUR_SIZE = 30
# The most trials the contour draws (the best ones): thousands of dots would hide it.
CONTOUR_TRIALS = 200


def _any_spec(study: Study, name: str) -> Parameter:
    """Give the study's parameter `name`, numeric or a choice; ValueError when it has none."""
    spec = next((p for p in study.parameters if p.name == name), None)
    if spec is None:
        raise ValueError(f"study {study.name!r} has no parameter {name!r}")
    return spec


def _axis_values(spec: Parameter, size: int) -> tuple[np.ndarray, list[Value]]:
    """Give a contour axis's positions (`Axis.position`'s: user units, a choice's index) and
    the values the parameter takes there: `size` across a numeric range, every category of a
    choice."""
    if spec.choices is not None:
        return np.arange(len(spec.choices), dtype=float), list(spec.choices)
    grid = _grid(spec, size)
    return grid, [_cast(spec, v) for v in grid]


def contour_points(
    study: Study, x: str, y: str, size: int = CONTOUR_SIZE
) -> tuple[np.ndarray, np.ndarray, list[dict[str, Value]]]:
    """Give the contour's grid over parameters `x` and `y` (a numeric one on its scale, a
    choice at each of its categories), the others at the incumbent (the best trial): (x
    positions (gx,), y positions (gy,), the gy·gx points to predict at, row by row: y outer,
    x inner). A choice's positions are its categories' indices (`Axis.position`)."""
    if x == y:
        raise ValueError(f"a contour needs two different parameters, got {x!r} twice")
    (xs, x_values), (ys, y_values) = (
        _axis_values(_any_spec(study, x), size),
        _axis_values(_any_spec(study, y), size),
    )
    base = incumbent(study)
    points = [{**base, x: vx, y: vy} for vy in y_values for vx in x_values]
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
    predictions: Sequence[Prediction],
    trials: Sequence[Trial],
) -> Contour:
    """Give the contour view from its grid (see contour_points) and the server's predictions
    there, in the grid's order, with the complete trials projected onto the plane (the best
    CONTOUR_TRIALS of them)."""
    if len(predictions) != len(x) * len(y):
        raise ValueError(f"a {len(y)}×{len(x)} contour grid but {len(predictions)} predictions")
    shape = (len(y), len(x))
    mean = np.asarray([p.mean for p in predictions], dtype=float).reshape(shape)
    merit = np.asarray([p.merit for p in predictions], dtype=float).reshape(shape)
    sign = -1.0 if study.minimize else 1.0
    complete = sorted(told(trials), key=lambda t: -sign * (t.reward or 0.0))
    x_axis, y_axis = axis_of(_any_spec(study, x_name)), axis_of(_any_spec(study, y_name))
    at = np.column_stack(
        [
            x_axis.position([t.params.get(x_name) for t in complete]),
            y_axis.position([t.params.get(y_name) for t in complete]),
        ]
    ).reshape(-1, 2)
    tried = [tuple(p) for p in at if np.all(np.isfinite(p))][:CONTOUR_TRIALS]
    base = incumbent(study)
    best = None
    if study.best is not None:
        best = (
            float(x_axis.position([base[x_name]])[0]),
            float(y_axis.position([base[y_name]])[0]),
        )
    return Contour(
        x_axis,
        y_axis,
        np.asarray(x, dtype=float),
        np.asarray(y, dtype=float),
        mean,
        merit,
        np.asarray(tried, dtype=float).reshape(-1, 2),
        best,
    )


def most_important(study: Study, count: int = 3) -> list[str]:
    """Give the names of up to `count` parameters, the most important first (by the model's
    widths, see parameter_importance), then the others in their declared order."""
    names = [p.name for p in study.parameters]
    ranked = [name for name, _, _ in parameter_importance(study) if name in names]
    rest = [n for n in names if n not in ranked]
    return (ranked + rest)[:count]
