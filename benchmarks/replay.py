"""`merit bench replay`: one Merit run of `merit bench peers`, replayed and opened up.

Where a peers run ends below a peer, the questions are what Merit's model believed and why:
this replays the run (the same problem instance, initial points, noise draws and settings as
the benchmark, so the same trials) up to a number of trials and reports

- the trials, each with its observed and noise-free reward,
- the hyperparameters in use, and what the model predicts (μ, σ, merit) at chosen points (by
  default the problem's known optimum and the best trial) beside their true reward (on a
  problem without a known expected reward, the PD task, the mean of a few fresh episodes there),
- the next suggestion, likewise,
- the profile of the fit's objective (the negative log marginal likelihood plus the weak
  priors of ``app/optimizer/_fit.py``) over each width: the other hyperparameters refitted at
  every width of a grid. A profile that is flat says the data leave the width open (a prior or
  an average over widths would decide); a steep one says the data chose it.

Writes OUT/replay-PROBLEM-seedS-N.json and prints the report.
"""

from __future__ import annotations

import argparse
import json
from pathlib import Path
from typing import Any

import numpy as np

from benchmarks._common import environment, say, stream, write_json
from benchmarks.peer_adapters import MeritPeer, merit_settings, set_merit_settings
from benchmarks.peers import noise_stream, play
from benchmarks.problems import PROBLEMS

DEFAULT_GRID = (0.05, 0.1, 0.2, 0.3, 0.5, 0.7, 1.0, 2.0, 5.0)
DEFAULT_EPISODES = 5
# The episodes that measure the truth where no expected reward is known: a stream apart from
# the run's observation noise (peers._NOISE_KEY), so a replay's trials stay the run's.
_TRUTH_KEY = 1001


def _points(text: list[str], dim: int) -> np.ndarray:
    """Gives the points of --at (k, dim), each given as comma-separated coordinates."""
    rows = []
    for item in text:
        try:
            row = [float(v) for v in item.split(",")]
        except ValueError:
            raise ValueError(f"--at {item!r}: give a point as comma-separated numbers") from None
        if len(row) != dim:
            raise ValueError(f"--at {item!r} has {len(row)} coordinates; the problem has {dim}")
        rows.append(row)
    return np.array(rows, dtype=float).reshape(-1, dim)


def objective(
    U: np.ndarray, t: np.ndarray, hyper: Any, kernel: str, noise_prior: Any = None
) -> float:
    """Gives the fit's objective (-log marginal likelihood plus priors) at hyperparameters,
    under the noise prior given, or else the one the fit was made under (`flat_noise`)."""
    from app.optimizer._fit import FLAT_NOISE_PRIOR, NOISE_PRIOR, negative_log_posterior

    if noise_prior is None:
        noise_prior = FLAT_NOISE_PRIOR if hyper.flat_noise else NOISE_PRIOR
    return negative_log_posterior(U, t, hyper, kernel, noise_prior)


def width_profile(optimizer: Any, grid: tuple[float, ...]) -> dict[str, Any] | None:
    """Gives the fit's objective at its own hyperparameters and its profile over each width,
    on the inputs of the fit the model uses; None when nothing is fitted (all fixed)."""
    from app.optimizer._fit import FLAT_NOISE_PRIOR, NOISE_PRIOR, fit_hyperparameters, noiseless_cap

    current = optimizer.fits.current()
    if current is None:
        return None
    size, call = current
    U, t = call.args
    options = dict(call.keywords)
    kernel = options["kernel"]
    if options["widths"] is not None:
        return None  # the widths are fixed by the settings: nothing to profile
    fitted = call()
    options.pop("choose_noise", None)
    noiseless_max_width = options.pop("noiseless_max_width", None)
    # The profile is of the objective the kept fit minimised: under the flat noise prior where
    # `noise_prior` "adaptive" chose it, with that fit's widths' cap.
    options["noise_prior"] = FLAT_NOISE_PRIOR if fitted.flat_noise else NOISE_PRIOR
    if fitted.flat_noise:  # that fit started from the log-normal one, not the defaults
        options["start"] = fitted
        options["max_width"] = noiseless_cap(options["max_width"], noiseless_max_width)
    if "prior_mean" in options:  # warping: the args are rewards; profile the targets it chose
        from app.optimizer._warp import fit_warp, make_targets

        r, tail = t, options.pop("tail")
        warp = fit_warp(r, tail=tail) if fitted.warped else None
        chosen = make_targets(r, options.pop("prior_mean"), warp)
        t = chosen.to_model(r)
    at_fit = objective(U, t, fitted, kernel)
    dims = []
    for k in range(U.shape[1]):
        rows = []
        for width in sorted({*grid, float(fitted.widths[k])}):
            partial = np.full(U.shape[1], np.nan)
            partial[k] = width
            hyper = fit_hyperparameters(
                U, t, **{**options, "widths": partial, "rng": np.random.default_rng([0, k])}
            )
            rows.append(
                {
                    "width": width,
                    "objective": objective(U, t, hyper, kernel, options["noise_prior"]),
                    "amplitude": hyper.amplitude,
                    "noise": hyper.noise,
                    "widths": hyper.widths,
                    "fitted": width == float(fitted.widths[k]),
                }
            )
        dims.append(rows)
    return {
        "fit_trials": size,
        "points": len(t),
        "max_width": options["max_width"],
        "fitted": {"amplitude": fitted.amplitude, "noise": fitted.noise, "widths": fitted.widths},
        "objective_at_fit": at_fit,
        "units": "model units: rewards standardised as the optimizer does (see _targets)",
        "dims": dims,
    }


def measured(
    instance: Any, X: np.ndarray, episodes: int, rng: np.random.Generator
) -> list[dict[str, Any]]:
    """Gives, per row of X (q, d), the mean and standard deviation of `episodes` fresh
    observations there: the truth of a problem whose expected reward is unknown."""
    out = []
    for x in X:
        values = np.array([instance.observe(x, rng) for _ in range(episodes)])
        std = float(values.std(ddof=1)) if episodes > 1 else 0.0
        out.append({"mean": float(values.mean()), "std": std, "episodes": episodes})
    return out


def replay(
    problem: str,
    seed: int,
    trials: int,
    at: np.ndarray | None,
    grid: tuple[float, ...],
    episodes: int = DEFAULT_EPISODES,
) -> dict[str, Any]:
    """Gives the report of Merit's run (as `merit bench peers` makes it) after `trials`.

    Where the problem's expected reward is unknown, the truth at the predicted points and the
    next suggestion is measured: `episodes` fresh observations each (``"measured"``)."""
    instance = PROBLEMS[problem].make(seed)
    peer = MeritPeer(instance.bounds, seed, instance.initial_points)
    points, observed, _ = play("merit", peer, instance, trials, noise_stream(problem, seed))
    X = np.array(points)
    expected = instance.expected(X) if instance.expected is not None else None
    optimizer = peer.optimizer
    scored = expected if expected is not None else np.array(observed)
    if at is None:
        rows = [X[int(np.argmax(scored))]]
        if instance.argmax is not None:
            rows.insert(0, instance.argmax)
        at = np.array(rows)
    posterior = optimizer.predict(at)
    nxt = optimizer.suggest()
    # The truth of the predicted points, then of the next suggestion (the last row): the
    # expected reward where it is known, else fresh episodes.
    judged = np.vstack([at, nxt.x[None, :]])
    truth = instance.expected(judged) if instance.expected is not None else None
    observed_at: list[dict[str, Any] | None] = [None] * len(judged)
    if instance.expected is None and episodes > 0:
        rng = stream(seed, PROBLEMS[problem].key, _TRUTH_KEY)
        observed_at = [*measured(instance, judged, episodes, rng)]
    return {
        "problem": problem,
        "seed": seed,
        "trials": trials,
        "merit_settings": merit_settings(),
        "hyperparameters": optimizer.hyperparameters,
        "runs": [
            {
                "x": x,
                "observed": r,
                "expected": None if expected is None else expected[i],
            }
            for i, (x, r) in enumerate(zip(X, observed, strict=True))
        ],
        "best_trial": {"index": int(np.argmax(scored)), "reward": float(np.max(scored))},
        "predictions": [
            {
                "x": at[i],
                "mean": posterior.mean[i],
                "std": posterior.std[i],
                "merit": posterior.merit[i],
                "expected": None if truth is None else truth[i],
                "measured": observed_at[i],
            }
            for i in range(len(at))
        ],
        "next": {
            "x": nxt.x,
            "mean": nxt.mean,
            "std": nxt.std,
            "merit": nxt.merit,
            "shift": nxt.shift,
            "expected": None if truth is None else truth[-1],
            "measured": observed_at[-1],
        },
        "profile": width_profile(optimizer, grid),
        "environment": environment(),
    }


def _truth(point: dict[str, Any]) -> str:
    """Gives the printed truth of a prediction: its expected reward, or what was measured."""
    if point.get("expected") is not None:
        return f"  (true {point['expected']:.6g})"
    m = point.get("measured")
    if m is None:
        return ""
    return f"  (measured {m['mean']:.6g} ± {m['std']:.2g} over {m['episodes']} episodes)"


def _format(report: dict[str, Any]) -> str:
    """Gives the printed report."""
    fmt = lambda v: np.array2string(np.asarray(v), precision=4, separator=", ")  # noqa: E731
    lines = [
        f"replay: {report['problem']} seed {report['seed']}, {report['trials']} trials, "
        f"Merit settings {json.dumps(report['merit_settings'])}",
        f"best trial #{report['best_trial']['index']}: {report['best_trial']['reward']:.6g}",
        "hyperparameters (reward units): "
        + ", ".join(f"{k} {fmt(v)}" for k, v in report["hyperparameters"].items()),
        "predictions (reward units):",
    ]
    for p in report["predictions"]:
        lines.append(
            f"  at {fmt(p['x'])}: μ {p['mean']:.6g} ± {p['std']:.4g}, merit {p['merit']:.6g}"
            + _truth(p)
        )
    n = report["next"]
    lines.append(
        f"next: {fmt(n['x'])}: μ {n['mean']:.6g} ± {n['std']:.4g}, merit {n['merit']:.6g}, "
        f"shift {n['shift']:.4g}" + _truth(n)
    )
    profile = report["profile"]
    if profile is None:
        lines.append("profile: none (the settings fix the hyperparameters)")
        return "\n".join(lines)
    lines.append(
        f"profile of the fit's objective over each width (fit on {profile['points']} of the "
        f"first {profile['fit_trials']} trials; the fit's own: "
        f"{profile['objective_at_fit']:.3f}; max_width {profile['max_width']} bounds the "
        "refitted widths, not the profiled one):"
    )
    for k, rows in enumerate(profile["dims"]):
        cells = [
            f"{r['width']:.3g}{'*' if r['fitted'] else ''}: "
            f"{r['objective'] - profile['objective_at_fit']:+.2f}"
            for r in rows
        ]
        lines.append(f"  width {k}: " + ", ".join(cells))
    lines.append("  (* the fitted width; values relative to the fit's objective, in nats)")
    return "\n".join(lines)


def build_parser() -> argparse.ArgumentParser:
    """Gives the parser of `merit bench replay`."""
    parser = argparse.ArgumentParser(
        prog="merit bench replay",
        description=(
            "Replay one of Merit's `merit bench peers` runs (same instance, initial points, "
            "noise and settings, hence the same trials) up to --trials, and report the "
            "model it ends with: hyperparameters, predictions at chosen points beside the "
            "truth (on pd, whose expected return is unknown, the mean of --episodes fresh "
            "episodes there), the next suggestion, and the profile of the fit's objective over "
            "each width. Writes OUT/replay-PROBLEM-seedS-N.json."
        ),
    )
    parser.add_argument("--problem", required=True, choices=list(PROBLEMS), help="the problem")
    parser.add_argument("--seed", type=int, required=True, help="the run's seed")
    parser.add_argument(
        "--trials", type=int, default=100, help="trials to replay (default: %(default)s)"
    )
    parser.add_argument(
        "--at",
        nargs="+",
        action="extend",
        default=None,
        metavar="X1,X2,...",
        help="points to predict at, in the problem's units (default: its optimum where known, "
        "and the best trial); repeatable; write --at=-3.1,12.3 for a point that starts with -",
    )
    parser.add_argument(
        "--grid",
        nargs="+",
        type=float,
        default=list(DEFAULT_GRID),
        metavar="WIDTH",
        help="widths (box lengths) of the profile (default: %(default)s, and the fitted one)",
    )
    parser.add_argument(
        "--episodes",
        type=int,
        default=DEFAULT_EPISODES,
        metavar="K",
        help="where the expected reward is unknown (pd): fresh episodes that measure the truth "
        "at each --at point and at the next suggestion, 0 for none (default: %(default)s)",
    )
    parser.add_argument(
        "--merit-settings",
        default="",
        metavar="JSON",
        help="replay a variant of `merit bench peers --merit-settings` (default: the defaults)",
    )
    parser.add_argument("--out", type=Path, default=Path("results"), help="results folder")
    return parser


def main(argv: list[str]) -> int:
    """Runs the replay and gives the process exit code."""
    args = build_parser().parse_args(argv)
    if args.seed < 0 or args.trials < 1 or args.episodes < 0:
        say("--seed and --episodes must be at least 0 and --trials at least 1")
        return 2
    instance = PROBLEMS[args.problem].make(args.seed)
    n_initial = len(instance.initial_points)
    if any(w <= 0 for w in args.grid):
        say("--grid widths must be positive")
        return 2
    try:
        at = None if args.at is None else _points(args.at, instance.bounds.shape[0])
        set_merit_settings(args.merit_settings)
    except ValueError as error:
        say(f"invalid option: {error}")
        return 2
    if at is not None and not np.all((at >= instance.bounds[:, 0]) & (at <= instance.bounds[:, 1])):
        say(f"--at: every point must lie in the problem's box {instance.bounds.tolist()}")
        return 2
    if args.trials <= n_initial:
        say(f"note: the first {n_initial} trials are the shared initial points")
    report = replay(args.problem, args.seed, args.trials, at, tuple(args.grid), args.episodes)
    path = write_json(
        args.out / f"replay-{args.problem}-seed{args.seed}-{args.trials}.json", report
    )
    print(_format(report), flush=True)
    say(f"wrote {path}")
    return 0
