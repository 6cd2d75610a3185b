"""`merit bench paper-1d`: the paper's experiment III-A, its table and its Fig. 2.

Every method runs on the same random spline rewards (`benchmarks.splines`), each trial's reward
clip(f(x) + U(-0.05, 0.05), 0, 1); the figure of merit is the expected reward of the chosen point.
The baselines (`benchmarks.bandits`) run 1,000 trials and Merit 55, as in the paper; the table is
the mean over the first 50 trials and over functions, with its standard error across functions.

Before the run, each baseline's free parameters are chosen by a grid search on separate tuning
functions (another seed), maximising that same 50-trial mean; the grid, every score and the
choice go into the JSON. Merit is not tuned: it runs with the paper's setting (4 equispaced
initial points, W^-1 = 0.01 through the "paper-1d" preset) and with its defaults.

Seeds: function i is rng([seed, i]); the noise of function i is one stream shared by all methods
(common random numbers), and each method's own random choices have a stream per function.
"""

from __future__ import annotations

import argparse
import contextlib
import itertools
import math
import multiprocessing
import shlex
import time
from collections.abc import Iterable, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np
from numpy.typing import NDArray
from tqdm import tqdm

from benchmarks._common import environment, git_revision, save_figure, say, stream, write_json
from benchmarks.bandits import Policy, make_baseline
from benchmarks.splines import (
    DEGREE,
    N_COEFFICIENTS,
    NOISE_WIDTH,
    SplineReward,
    make_functions,
    max_expected_reward,
)

TABLE_TRIALS = 50
_NOISE_KEY = 7001  # stream keys after [seed, function]: the noise, then each method's choices
_POLICY_KEY = 7002


@dataclass(frozen=True)
class Method:
    """One column of the table: which policy, how it is tuned, how it is drawn."""

    key: str  # command-line name
    label: str  # name in the table and the figure
    kind: str  # "baseline" or "merit"
    stream: int  # stream key of its random choices, fixed so subsets give the same numbers
    paper: float | None  # the paper's 50-trial mean, when it reports one
    color: str
    baseline: str = ""  # name in benchmarks.bandits.BASELINES
    published_exploration: bool = False  # tune only the discretization, as the paper did
    style: str = "-"


METHODS = (
    Method("ucbc", "UCBC", "baseline", 0, 0.6419, "tab:red", "UCBC", True),
    Method("cab1", "CAB1", "baseline", 1, 0.4987, "tab:green", "CAB1", True),
    Method("zooming", "Zooming", "baseline", 2, 0.6065, "tab:blue", "Zooming", True),
    Method("ucbc-tuned", "UCBC, c tuned", "baseline", 5, None, "tab:red", "UCBC", style="--"),
    Method("cab1-tuned", "CAB1, c tuned", "baseline", 6, None, "tab:green", "CAB1", style="--"),
    Method(
        "zooming-tuned", "Zooming, c tuned", "baseline", 7, None, "tab:blue", "Zooming", style="--"
    ),
    Method("merit-paper-1d", "Merit (paper-1d)", "merit", 3, 0.9122, "black"),
    Method("merit-default", "Merit (default)", "merit", 4, None, "tab:gray"),
)
_BY_KEY = {m.key: m for m in METHODS}

_SQRT8 = math.sqrt(8.0)
_FACTORS = [1 / 128, 1 / 64, 1 / 32, 1 / 16, 1 / 8, 1 / 4, 1 / 2, 1.0]
# Grids around each paper's published constants; the exploration constant (UCB1's c, Zooming's
# radius constant) sits last so the grids read "discretization first". UCB1 may go down to
# c = 0 (greedy after one sweep); Zooming's radius must stay positive or no ball ever covers.
TUNING_GRIDS: dict[str, dict[str, list[Any]]] = {
    "UCBC": {"intervals": [3, 5, 7, 10, 14, 20], "exploration": [0.0, *_FACTORS]},
    "CAB1": {
        "first_phase": [8, 32, 128, 512],
        "scale": [0.5, 1.0, 2.0, 4.0],
        "exploration": [0.0, *_FACTORS],
    },
    "Zooming": {
        "lipschitz": [1.0, 3.0, 10.0, 30.0],
        "first_phase": [1, 3, 5, 7],
        "radius": [_SQRT8 * f for f in _FACTORS],
    },
}
# The exploration constants of the original papers: UCB1's sqrt(2 ln n / n_j), KSU08's sqrt(8 i).
PUBLISHED: dict[str, dict[str, float]] = {
    "UCBC": {"exploration": 1.0},
    "CAB1": {"exploration": 1.0},
    "Zooming": {"radius": _SQRT8},
}


@dataclass(frozen=True)
class PolicySpec:
    """How to build a method's policy from a generator; plain data, so it can go to a worker."""

    kind: str  # "baseline" or "merit"
    name: str  # a BASELINES name, or a Merit method key
    params: dict[str, Any] = field(default_factory=dict)

    def build(self, rng: np.random.Generator) -> Policy:
        """Give a fresh policy whose random choices come from rng."""
        if self.kind == "baseline":
            return make_baseline(self.name, rng, self.params)
        from app.optimizer import Optimizer

        if self.name == "merit-paper-1d":
            # Paper III-A: 4 equispaced initial points (the preset's cell midpoints), W^-1 = 0.01.
            return Optimizer([(0.0, 1.0)], seed=rng, settings={"preset": "paper-1d"})
        return Optimizer([(0.0, 1.0)], seed=rng)


@dataclass(frozen=True)
class Runs:
    """What one method did on every function: chosen points and their expected rewards."""

    x: NDArray[np.float64]  # (n_functions, trials)
    expected: NDArray[np.float64]  # (n_functions, trials)
    seconds: float  # wall time of the whole method
    episode_seconds: NDArray[np.float64]  # (n_functions,) wall time of each episode
    hyperparameters: list[Any]  # per function, the policy's `hyperparameters` at the end


def run_episode(
    policy: Policy, f: SplineReward, trials: int, noise: np.random.Generator
) -> tuple[NDArray[np.float64], NDArray[np.float64]]:
    """Give (points, expected rewards) of `trials` ask/tell rounds of a policy on f."""
    xs = np.empty(trials)
    for t in range(trials):
        x = policy.ask()
        policy.tell(x, f.sample(x, noise))
        xs[t] = float(np.asarray(x, dtype=float).reshape(-1)[0])
    return xs, f.expected(xs)


_Episode = tuple[PolicySpec, SplineReward, int, int, int, int]


def _episode(task: _Episode) -> tuple[int, NDArray[np.float64], float, Any]:
    """Give (function index, points, seconds, final hyperparameters) of one seeded episode."""
    spec, f, seed, i, method_stream, trials = task
    start = time.perf_counter()
    policy = spec.build(stream(seed, i, _POLICY_KEY, method_stream))
    xs, _ = run_episode(policy, f, trials, stream(seed, i, _NOISE_KEY))
    return i, xs, time.perf_counter() - start, getattr(policy, "hyperparameters", None)


def evaluate(
    spec: PolicySpec,
    functions: Sequence[SplineReward],
    seed: int,
    method_stream: int,
    trials: int,
    progress: tqdm | None = None,
    jobs: int = 1,
) -> Runs:
    """Give the runs of one method on every function, each with its own seeded streams, so
    the numbers do not depend on `jobs` (worker processes) or on the order episodes finish."""
    start = time.perf_counter()
    n = len(functions)
    xs = np.empty((n, trials))
    seconds = np.empty(n)
    hyper: list[Any] = [None] * n
    tasks = [(spec, f, seed, i, method_stream, trials) for i, f in enumerate(functions)]
    with contextlib.ExitStack() as stack:
        if jobs > 1:
            pool = stack.enter_context(multiprocessing.get_context("spawn").Pool(jobs))
            results: Iterable[tuple[int, NDArray[np.float64], float, Any]]
            results = pool.imap_unordered(_episode, tasks)
        else:
            results = map(_episode, tasks)
        for i, x, sec, hp in results:
            xs[i], seconds[i], hyper[i] = x, sec, hp
            if progress is not None:
                progress.update(1)
    expected = np.stack([f.expected(x) for f, x in zip(functions, xs, strict=True)])
    return Runs(xs, expected, time.perf_counter() - start, seconds, hyper)


def grid_points(grid: dict[str, list[Any]]) -> list[dict[str, Any]]:
    """Give every combination of a parameter grid, in a fixed order."""
    names = list(grid)
    return [dict(zip(names, values, strict=True)) for values in itertools.product(*grid.values())]


def tune_baseline(
    name: str,
    functions: Sequence[SplineReward],
    seed: int,
    progress: tqdm | None = None,
) -> dict[str, Any]:
    """Give the grid search of a baseline: every setting's 50-trial mean and two choices, the
    best of the whole grid and the best with the published exploration constant."""
    scores: list[dict[str, Any]] = []
    for params in grid_points(TUNING_GRIDS[name]):
        spec = PolicySpec("baseline", name, params)
        runs = evaluate(spec, functions, seed, 0, TABLE_TRIALS)
        scores.append({"params": params, "mean_50": float(runs.expected.mean())})
        if progress is not None:
            progress.update(1)
    published = [s for s in scores if all(s["params"][k] == v for k, v in PUBLISHED[name].items())]
    return {
        "objective": f"mean expected reward over the first {TABLE_TRIALS} trials",
        "seed": seed,
        "functions": len(functions),
        "grid": TUNING_GRIDS[name],
        "published_constants": PUBLISHED[name],
        "scores": scores,
        "choice": max(scores, key=_score)["params"],
        "choice_published": max(published, key=_score)["params"],
    }


def _score(entry: dict[str, Any]) -> float:
    return float(entry["mean_50"])


def require_optimizer() -> None:
    """Stop with a message a person can act on when Merit's optimizer cannot be imported."""
    try:
        from app.optimizer import Optimizer  # noqa: F401
    except ImportError as err:
        raise SystemExit(
            f"cannot import app.optimizer ({err}); run only the baselines with "
            "--methods ucbc,cab1,zooming until the optimizer is installed"
        ) from err


def summarize(runs: Runs) -> dict[str, Any]:
    """Give a method's table entry and curves: means over functions, spread, standard errors."""
    n = runs.expected.shape[0]
    per_function = runs.expected[:, :TABLE_TRIALS].mean(axis=1)  # (n,)
    std = runs.expected.std(axis=0, ddof=1) if n > 1 else np.full(runs.expected.shape[1], np.nan)
    return {
        "trials": int(runs.expected.shape[1]),
        "mean_50": float(per_function.mean()),
        "se_50": float(per_function.std(ddof=1) / math.sqrt(n)) if n > 1 else None,
        "mean_last_5": float(runs.expected[:, -5:].mean()),
        "curve": {
            "mean": runs.expected.mean(axis=0),
            "std": std,
            "se": std / math.sqrt(n),
        },
        "per_function_mean_50": per_function,
        "seconds": runs.seconds,
        "seconds_per_trial": float(runs.episode_seconds.sum() / runs.expected.size),
    }


def merit_diagnostics(runs: Runs, functions: Sequence[SplineReward]) -> dict[str, Any]:
    """Give where Merit's choices went: distance to each function's best point, per trial."""
    argmax = np.array([f.argmax for f in functions])[:, None]  # (n, 1)
    distance = np.abs(runs.x - argmax)  # (n, trials)
    return {
        "hyperparameters": runs.hyperparameters,
        "choices": runs.x,
        "share_of_last_5_within_0.05_of_argmax": float((distance[:, -5:] < 0.05).mean()),
        "median_distance_to_argmax_per_trial": np.median(distance, axis=0),
    }


def smooth(curve: NDArray[np.float64], share: float = 0.05) -> NDArray[np.float64]:
    """Give the curve averaged over a window of ±share·t around each trial t (t counted from
    1), so the first ~20 trials stay raw and the log-scaled tail is readable."""
    cumulative = np.concatenate([[0.0], np.cumsum(curve)])
    k = np.arange(curve.size)
    half = np.floor(share * (k + 1)).astype(int)
    lo = np.maximum(k - half, 0)
    hi = np.minimum(k + half + 1, curve.size)
    return (cumulative[hi] - cumulative[lo]) / (hi - lo)


def plot(result: dict[str, Any], path: Path) -> Path:
    """Give the path of Fig. 2 redrawn: mean expected reward per trial (smoothed over ±5 % of
    the trial number, as the paper's was filtered), log x, ±1 s.d. bars across functions."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, ax = plt.subplots(figsize=(10, 5))
    for offset, m in enumerate(m for m in METHODS if m.key in result["methods"]):
        entry = result["methods"][m.key]
        mean = np.asarray(entry["curve"]["mean"], dtype=float)
        std = np.asarray(entry["curve"]["std"], dtype=float)
        t = np.arange(1, mean.size + 1)
        ax.plot(
            t,
            smooth(mean),
            m.style,
            color=m.color,
            lw=1.4,
            label=f"{m.label}: {entry['mean_50']:.3f}",
        )
        # Bars at log-spaced trials, nudged per method so they do not hide each other.
        marks = np.unique(np.round(np.logspace(0, np.log10(mean.size), 10)).astype(int)) - 1
        ax.errorbar(
            t[marks] * (1.0 + 0.03 * (offset - 2)),
            mean[marks],
            yerr=np.nan_to_num(std[marks]),
            fmt="none",
            ecolor=m.color,
            alpha=0.35,
            capsize=2,
        )
    ax.axhline(result["max_expected_reward"], color="magenta", lw=1.2, label="max expected reward")
    ax.set_xscale("log")
    ax.set_xlabel("trial")
    ax.set_ylabel("expected reward")
    ax.set_ylim(0.0, 1.05)
    ax.set_title(
        f"paper-1d: {result['settings']['functions']} random degree-7 splines, "
        f"seed {result['settings']['seed']}; smoothed over ±5 % of t, "
        "bars ±1 s.d. across functions",
        fontsize=10,
    )
    ax.legend(
        loc="upper left",
        bbox_to_anchor=(1.01, 1.0),
        fontsize=8,
        title=f"mean of trials 1–{TABLE_TRIALS}",
    )
    ax.grid(True, which="both", alpha=0.25)
    return save_figure(fig, path)


def parse_methods(text: str) -> list[Method]:
    """Give the methods named in a comma-separated list, in the table's order."""
    keys = [k.strip() for k in text.split(",") if k.strip()]
    unknown = [k for k in keys if k not in _BY_KEY]
    if unknown or not keys:
        raise argparse.ArgumentTypeError(
            f"unknown method(s) {unknown}; choose from {', '.join(_BY_KEY)}"
        )
    return [m for m in METHODS if m.key in keys]


def build_parser() -> argparse.ArgumentParser:
    """Give the command line of `merit bench paper-1d`."""
    parser = argparse.ArgumentParser(
        prog="merit bench paper-1d",
        description=(
            "Reproduce Kroemer & Peters (2011) III-A: UCBC, CAB1, Zooming and Merit on random "
            "1-D spline rewards with uniform noise of width 0.1. Writes DIR/paper-1d.json (per "
            "method: mean expected reward over the first 50 trials, its standard error, the "
            "per-trial curve) and DIR/paper-1d.png (Fig. 2 redrawn), and prints the table next "
            "to the paper's numbers. The baselines' parameters are grid-searched first on "
            "separate tuning functions."
        ),
        formatter_class=argparse.ArgumentDefaultsHelpFormatter,
    )
    parser.add_argument("--functions", type=int, default=100, help="reward functions to run")
    parser.add_argument("--seed", type=int, default=0, help="seed of the functions and runs")
    parser.add_argument("--out", default="results", help="folder for the JSON and the PNG")
    parser.add_argument(
        "--methods",
        type=parse_methods,
        default=",".join(_BY_KEY),
        help='comma-separated subset of the methods ("c tuned": the exploration constant '
        "tuned too; the others keep each paper's constant and tune only the discretization)",
    )
    parser.add_argument("--baseline-trials", type=int, default=1000, help="trials per baseline")
    parser.add_argument("--merit-trials", type=int, default=55, help="trials per Merit run")
    parser.add_argument(
        "--tuning-functions", type=int, default=20, help="functions of the baselines' grid search"
    )
    parser.add_argument("--tuning-seed", type=int, default=1, help="seed of the tuning functions")
    parser.add_argument(
        "--jobs",
        type=int,
        default=1,
        help="worker processes for the episodes (results do not depend on it)",
    )
    return parser


def _check(args: argparse.Namespace, parser: argparse.ArgumentParser) -> None:
    if args.functions < 1 or args.tuning_functions < 1 or args.jobs < 1:
        parser.error("--functions, --tuning-functions and --jobs must be at least 1")
    if min(args.baseline_trials, args.merit_trials) < TABLE_TRIALS:
        parser.error(f"every method needs at least {TABLE_TRIALS} trials: the table's length")
    if args.seed < 0 or args.tuning_seed < 0:
        parser.error("seeds must be non-negative integers")
    if args.seed == args.tuning_seed:
        parser.error("--tuning-seed must differ from --seed: tune on functions not in the table")


def print_table(result: dict[str, Any]) -> None:
    """Print the table of 50-trial means next to the paper's values."""
    print(f"{'method':<18} {'trials':>6} {'mean 1-50':>10} {'s.e.':>7} {'paper':>7} {'last 5':>7}")
    for m in METHODS:
        if m.key not in result["methods"]:
            continue
        e = result["methods"][m.key]
        se = f"{e['se_50']:.4f}" if e["se_50"] is not None else "-"
        paper = f"{m.paper:.4f}" if m.paper is not None else "-"
        print(
            f"{m.label:<18} {e['trials']:>6} {e['mean_50']:>10.4f} {se:>7} {paper:>7} "
            f"{e['mean_last_5']:>7.4f}"
        )
    print(f"maximum expected reward under the noise: {result['max_expected_reward']:.4f}")


def main(argv: list[str]) -> int:
    """Run the benchmark; give the exit status."""
    parser = build_parser()
    args = parser.parse_args(argv)
    _check(args, parser)
    methods: list[Method] = args.methods
    specs = {m.key: PolicySpec("merit", m.key) for m in methods if m.kind == "merit"}
    if specs:
        require_optimizer()
    say(
        f"paper-1d: {args.functions} functions (seed {args.seed}); baselines {args.baseline_trials}"
        f" trials, Merit {args.merit_trials}; tuning on {args.tuning_functions} functions "
        f"(seed {args.tuning_seed})"
    )
    functions = make_functions(args.functions, args.seed)
    result: dict[str, Any] = {
        "benchmark": "paper-1d",
        "command": "merit bench paper-1d " + shlex.join(argv),
        "settings": {
            "functions": args.functions,
            "seed": args.seed,
            "baseline_trials": args.baseline_trials,
            "merit_trials": args.merit_trials,
            "table_trials": TABLE_TRIALS,
            "tuning_functions": args.tuning_functions,
            "tuning_seed": args.tuning_seed,
            "jobs": args.jobs,
            "generator": {
                "kind": "B-spline, uniform knots extended past [0, 1], min-max scaled",
                "degree": DEGREE,
                "coefficients": N_COEFFICIENTS,
                "coefficient_distribution": "N(0, 1)",
                "noise": f"clip(f(x) + U(-{NOISE_WIDTH / 2}, {NOISE_WIDTH / 2}), 0, 1)",
            },
        },
        "figure_of_merit": "expected reward E[clip(f(x) + u, 0, 1)] of each chosen x",
        "max_expected_reward": max_expected_reward(),
        "argmax": [f.argmax for f in functions],
        "paper": {m.key: m.paper for m in METHODS if m.paper is not None},
        "environment": environment(),
        "code": git_revision("app/optimizer", "benchmarks"),
        "methods": {},
    }

    baselines = [m for m in methods if m.kind == "baseline"]
    names = sorted({m.baseline for m in baselines})
    tuned: dict[str, dict[str, Any]] = {}
    if names:
        tuning_functions = make_functions(args.tuning_functions, args.tuning_seed)
        total = sum(len(grid_points(TUNING_GRIDS[n])) for n in names)
        with tqdm(total=total, desc="tuning baselines", unit="setting") as bar:
            tuned = {n: tune_baseline(n, tuning_functions, args.tuning_seed, bar) for n in names}
    params: dict[str, dict[str, Any]] = {}
    for m in baselines:
        choice = "choice_published" if m.published_exploration else "choice"
        params[m.key] = tuned[m.baseline][choice]
        say(f"{m.label}: tuned to {params[m.key]}")
        specs[m.key] = PolicySpec("baseline", m.baseline, params[m.key])

    for m in methods:
        trials = args.baseline_trials if m.kind == "baseline" else args.merit_trials
        with tqdm(total=len(functions), desc=m.label, unit="function") as bar:
            runs = evaluate(specs[m.key], functions, args.seed, m.stream, trials, bar, args.jobs)
        entry: dict[str, Any] = {"label": m.label, "kind": m.kind, "paper": m.paper}
        entry.update(summarize(runs))
        if m.kind == "baseline":
            entry["params"] = params[m.key]
            entry["tuned"] = "discretization only" if m.published_exploration else "all"
            entry["tuning"] = tuned[m.baseline]
        else:
            entry.update(merit_diagnostics(runs, functions))
        result["methods"][m.key] = entry
        se = entry["se_50"]
        say(f"{m.label}: {entry['mean_50']:.4f} ± {'-' if se is None else f'{se:.4f}'}")

    out = Path(args.out)
    json_path = write_json(out / "paper-1d.json", result)
    png_path = plot(result, out / "paper-1d.png")
    print_table(result)
    print(f"wrote {json_path} and {png_path}")
    return 0
