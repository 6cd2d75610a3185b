"""`merit bench latency`: how long one suggestion takes as trials accumulate.

For each number of stored trials N and dimension d, an optimizer is told N seeded trials of a
smooth reward, then asked and told `--repeats` more times; the median ask + tell time is the
figure (wall clock and process CPU time, since other programs share this machine). The first
ask after loading is reported apart: it also fits the hyperparameters, which later asks reuse
until the trial count grows by the refit fraction. Peak memory is the tracemalloc peak of one
extra ask + tell (numpy buffers included) and the process's maximum resident set.

`--peers` also times Optuna's GPSampler and TPE, scikit-optimize's GP and
bayesian-optimization on the same stored trials at d = 8; past N = 200 a peer is skipped at an
N where its previous time, scaled as N², predicts more than `--peer-timeout` seconds (said so
in the JSON).

`--large` instead measures the subset-of-data GP past `max_exact` told trials (default 2000):
ask + tell wall and CPU time and the process's peak resident set at N = `--large-n` (10,000),
d = 8, and the quality it costs at N = `--quality-n` (3,000), where the exact GP is still
affordable: μ and σ of both models near the incumbent, and the exact model's merit and the true
reward of both suggestions. Writes OUT/latency-large.json.
"""

from __future__ import annotations

import argparse
import contextlib
import importlib
import os
import resource
import shlex
import statistics
import time
import tracemalloc
import warnings
from collections.abc import Callable
from functools import partial
from pathlib import Path
from typing import Any

import numpy as np
from tqdm import tqdm

from benchmarks._common import environment, save_figure, say, stream, write_json
from benchmarks.peer_adapters import parse_merit_settings

PEER_NAMES = ("optuna-gp", "optuna-tpe", "skopt-gp", "bayes-opt")
GOALS = {"200x8": 0.05, "1000x8": 0.5, "2000x8": 1.0}
# Peers always run up to this N (the comparison at N = 200 is a goal); beyond, a peer is
# skipped where its last time scaled as N² (its GP fit's per-iteration cost) passes the timeout.
ALWAYS_RUN_UP_TO = 200


def build_parser() -> argparse.ArgumentParser:
    """Gives the command line of `merit bench latency`."""
    parser = argparse.ArgumentParser(
        prog="merit bench latency",
        description=(
            "Median ask + tell time of Merit's optimizer after N stored trials in d dimensions "
            "(seeded data, default settings), with peak memory; optionally the same for peer "
            "optimizers. Writes OUT/latency.json and OUT/latency.png."
        ),
    )
    parser.add_argument("--out", type=Path, default=Path("results"), help="folder for results")
    parser.add_argument("--seed", type=int, default=0, help="seed of the stored trials")
    parser.add_argument(
        "--sizes", default="50,200,1000", help="numbers of stored trials N (default: %(default)s)"
    )
    parser.add_argument("--dims", default="1,6,8", help="dimensions d (default: %(default)s)")
    parser.add_argument(
        "--repeats", type=int, default=5, help="timed ask + tell rounds per case (median)"
    )
    parser.add_argument(
        "--merit-settings",
        type=_settings_json,
        default={},
        help="Merit's settings for a variant, a JSON object such as "
        '\'{"noise_model": "heteroscedastic"}\' (default: Merit\'s defaults)',
    )
    parser.add_argument(
        "--blas-threads",
        type=int,
        default=1,
        help="BLAS threads (default 1: at these sizes threads cost more than they give on a "
        "small shared machine)",
    )
    parser.add_argument(
        "--peers", action="store_true", help="also time the peers at d = 8 on --peer-sizes"
    )
    parser.add_argument(
        "--compare-starts",
        action="store_true",
        help="also measure what starting the mode search from the top-32 stored points by "
        "merit (plus the random ones) costs against starting from every stored point",
    )
    parser.add_argument(
        "--large",
        action="store_true",
        help="measure the subset-of-data GP instead (see --large-n, --quality-n); writes "
        "OUT/latency-large.json",
    )
    parser.add_argument("--large-n", type=int, default=10_000, help="N for --large timings")
    parser.add_argument(
        "--quality-n", type=int, default=3000, help="N for --large exact-vs-subset quality"
    )
    parser.add_argument(
        "--max-exact",
        type=int,
        default=None,
        help="the optimizer's max_exact for --large (default: the setting's default)",
    )
    parser.add_argument(
        "--peer-sizes", default="50,200,1000,2000", help="N for --peers (default: %(default)s)"
    )
    parser.add_argument(
        "--peer-timeout",
        type=float,
        default=60.0,
        help="skip a peer where one ask is predicted to take longer (s, default %(default)s)",
    )
    return parser


def stored_trials(n: int, d: int, seed: int) -> tuple[np.ndarray, np.ndarray]:
    """Gives n seeded trials (unit box (n, d), rewards (n,)) of a smooth multimodal reward."""
    rng = stream(seed, n, d)
    X = rng.random((n, d))
    return X, reward(X, seed)


def reward(X: np.ndarray, seed: int) -> np.ndarray:
    """Gives a smooth reward with a few bumps, fixed by the seed, at points X (n, d)."""
    rng = stream(seed, 999, X.shape[1])
    centres = rng.random((4, X.shape[1]))
    heights = rng.uniform(0.3, 1.0, 4)
    sq = ((X[:, None, :] - centres[None]) ** 2).sum(-1)
    return (heights * np.exp(-sq / (2 * 0.2**2 * X.shape[1]))).sum(1)


def _timed(step: Callable[[], None]) -> tuple[float, float]:
    """Gives the (wall, cpu) seconds one call of step takes."""
    w, c = time.perf_counter(), time.process_time()
    step()
    return time.perf_counter() - w, time.process_time() - c


def _measure(make_step: Callable[[], Callable[[], None]], repeats: int) -> dict[str, Any]:
    """Gives the first, median wall/cpu times and the tracemalloc peak of ask + tell rounds."""
    step = make_step()
    first_wall, first_cpu = _timed(step)
    walls, cpus = [], []
    for _ in range(repeats):
        w, c = _timed(step)
        walls.append(w)
        cpus.append(c)
    tracemalloc.start()
    step()
    _, peak = tracemalloc.get_traced_memory()
    tracemalloc.stop()
    return {
        "first_ask_tell_s": first_wall,
        "first_ask_tell_cpu_s": first_cpu,
        "median_ask_tell_s": statistics.median(walls),
        "median_ask_tell_cpu_s": statistics.median(cpus),
        "times_s": walls,
        "peak_traced_mib": peak / 2**20,
        "max_rss_mib": resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024,
    }


def _settings_json(text: str) -> dict[str, Any]:
    """Gives the Merit settings of a JSON object, or argparse's error saying what is wrong."""
    try:
        return parse_merit_settings(text)
    except ValueError as error:  # json.JSONDecodeError is one
        raise argparse.ArgumentTypeError(f"not valid Merit settings: {error}") from None


def merit_case(
    n: int, d: int, seed: int, repeats: int, settings: dict[str, Any] | None = None
) -> dict[str, Any]:
    """Gives Merit's timings after n stored trials in d dimensions (with `settings`, else its
    defaults)."""
    from app.optimizer import Optimizer

    def make() -> Callable[[], None]:
        X, y = stored_trials(n, d, seed)
        opt = Optimizer([(0.0, 1.0)] * d, seed=seed, settings=settings)
        for x, r in zip(X, y, strict=True):
            opt.tell(x, float(r))

        def step() -> None:
            x = opt.ask()
            opt.tell(x, float(reward(x[None], seed)[0]))

        return step

    return _measure(make, repeats)


def compare_starts(n: int, d: int, seed: int, seeds: int = 3) -> dict[str, Any]:
    """Gives the merit lost and CPU time saved by the subset of starts, over a few data sets.

    Both searches get the same posterior and the same random extra starts; the figure is the
    best merit from every stored point minus the best from the optimizer's subset.
    """
    from app.optimizer import Optimizer
    from app.optimizer._mode_search import mode_search

    gaps, cpu_all, cpu_subset = [], [], []
    for k in range(seeds):
        X, y = stored_trials(n, d, seed + k)
        opt = Optimizer([(0.0, 1.0)] * d, seed=seed + k)
        for x, r in zip(X, y, strict=True):
            opt.tell(x, float(r))
        model = opt._model()
        s = opt.settings
        w = model.hyper.widths
        options: dict[str, Any] = {
            "kappa": s.kappa,
            "max_step": s.max_step,
            "tolerance": s.tolerance,
            "max_iterations": s.max_iterations,
            "expansions": s.expansions,
        }
        subset = opt._starts(model, opt._rng())
        every = np.vstack([X, subset[-s.extra_starts :]])
        c = time.process_time()
        best_subset = mode_search(model.gp, subset / w, 1.0 / w, **options).merit.max()
        cpu_subset.append(time.process_time() - c)
        c = time.process_time()
        best_every = mode_search(model.gp, every / w, 1.0 / w, **options).merit.max()
        cpu_all.append(time.process_time() - c)
        gaps.append(float((best_every - best_subset) * opt._reward_scale(model)))
    return {
        "n": n,
        "d": d,
        "seeds": seeds,
        "max_starts": s.max_starts,
        "extra_starts": s.extra_starts,
        "merit_gap_max": max(gaps),
        "merit_gap_mean": float(np.mean(gaps)),
        "cpu_every_start_s": float(np.mean(cpu_all)),
        "cpu_subset_s": float(np.mean(cpu_subset)),
    }


def _told_optimizer(n: int, d: int, seed: int, settings: dict[str, Any]) -> Any:
    """Gives a default optimizer told the n seeded stored trials."""
    from app.optimizer import Optimizer

    X, y = stored_trials(n, d, seed)
    opt = Optimizer([(0.0, 1.0)] * d, seed=seed, settings=settings)
    for x, r in zip(X, y, strict=True):
        opt.tell(x, float(r))
    return opt


def large_case(n: int, d: int, seed: int, repeats: int, max_exact: int) -> dict[str, Any]:
    """Gives ask + tell wall/CPU times and the process's peak RSS after n stored trials."""

    def make() -> Callable[[], None]:
        opt = _told_optimizer(n, d, seed, {"max_exact": max_exact})

        def step() -> None:
            x = opt.ask()
            opt.tell(x, float(reward(x[None], seed)[0]))

        return step

    row = _measure(make, repeats)
    row["max_exact"] = max_exact
    return row


def subset_quality(n: int, d: int, seed: int, max_exact: int, probes: int = 500) -> dict[str, Any]:
    """Gives what the subset GP costs against the exact GP on the same n stored trials.

    Probes are the incumbent (best stored reward) plus Gaussian offsets of a quarter width
    (clipped to the box): where the mode search ends up. Errors are in units of the stored
    rewards' standard deviation; the merit loss is the exact model's merit at the exact
    suggestion minus its merit at the subset's suggestion.
    """
    X, y = stored_trials(n, d, seed)
    exact = _told_optimizer(n, d, seed, {"max_exact": n})
    subset = _told_optimizer(n, d, seed, {"max_exact": max_exact})
    widths = exact._model().hyper.widths
    rng = stream(seed, 7, n)
    Q = np.clip(X[np.argmax(y)] + 0.25 * widths * rng.standard_normal((probes, d)), 0.0, 1.0)
    pe, ps = exact.predict(Q), subset.predict(Q)
    spread = float(np.std(y))
    dmu = (pe.mean - ps.mean) / spread
    dsd = (pe.std - ps.std) / spread
    truth = reward(Q, seed)
    c = time.process_time()
    se = exact.suggest()
    cpu_exact = time.process_time() - c
    c = time.process_time()
    ss = subset.suggest()
    cpu_subset = time.process_time() - c
    merit_at_subset = float(exact.predict(ss.x[None]).merit[0])
    return {
        "n": n,
        "d": d,
        "max_exact": max_exact,
        "probes": probes,
        "reward_std": spread,
        "mean_diff_max": float(np.max(np.abs(dmu))),
        "mean_diff_rms": float(np.sqrt(np.mean(dmu**2))),
        "std_diff_max": float(np.max(np.abs(dsd))),
        "std_diff_rms": float(np.sqrt(np.mean(dsd**2))),
        "true_error_rms_exact": float(np.sqrt(np.mean(((pe.mean - truth) / spread) ** 2))),
        "true_error_rms_subset": float(np.sqrt(np.mean(((ps.mean - truth) / spread) ** 2))),
        "exact_merit_of_exact_suggestion": se.merit,
        "exact_merit_of_subset_suggestion": merit_at_subset,
        "merit_loss": se.merit - merit_at_subset,
        "true_reward_of_exact_suggestion": float(reward(se.x[None], seed)[0]),
        "true_reward_of_subset_suggestion": float(reward(ss.x[None], seed)[0]),
        "suggest_cpu_exact_s": cpu_exact,
        "suggest_cpu_subset_s": cpu_subset,
    }


def run_large(args: argparse.Namespace, argv: list[str]) -> int:
    """Runs `--large`: subset-GP timings at --large-n and its quality at --quality-n."""
    from app.optimizer import Settings

    max_exact = args.max_exact if args.max_exact is not None else Settings().max_exact
    result: dict[str, Any] = {
        "benchmark": "latency-large",
        "command": "merit bench latency " + shlex.join(argv),
        "settings": {
            "seed": args.seed,
            "d": 8,
            "large_n": args.large_n,
            "quality_n": args.quality_n,
            "max_exact": max_exact,
            "repeats": args.repeats,
            "blas_threads": args.blas_threads,
            "optimizer_settings": f"defaults, max_exact = {max_exact}",
        },
        "environment": {**environment(), "load_average_at_start": os.getloadavg()},
    }
    say(
        f"latency --large: N = {args.large_n} and quality at N = {args.quality_n}, d = 8, "
        f"max_exact {max_exact}, seed {args.seed}, {args.repeats} repeats"
    )
    from threadpoolctl import threadpool_limits

    with threadpool_limits(args.blas_threads):
        steps = tqdm(total=2, desc="large", unit="part")
        # Quality first: the timing's peak RSS is then at least that of the whole process.
        result["quality"] = subset_quality(args.quality_n, 8, args.seed, max_exact)
        steps.update()
        result["large"] = {
            "n": args.large_n,
            "d": 8,
            **large_case(args.large_n, 8, args.seed, args.repeats, max_exact),
        }
        steps.update()
        steps.close()
    result["environment"]["load_average_at_end"] = os.getloadavg()
    rss = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024
    result["process_peak_rss_mib"] = rss
    big = result["large"]
    result["goals"] = {
        "ask_tell_under_2_s_wall": big["median_ask_tell_s"] < 2.0,
        "ask_tell_under_2_s_cpu": big["median_ask_tell_cpu_s"] < 2.0,
        "process_under_1_gib": rss < 1024.0,
    }
    args.out.mkdir(parents=True, exist_ok=True)
    path = write_json(args.out / "latency-large.json", result)
    q = result["quality"]
    print(
        f"N = {big['n']}, d = 8, max_exact {max_exact}: ask + tell median "
        f"{big['median_ask_tell_s']:.3f} s wall, {big['median_ask_tell_cpu_s']:.3f} s cpu "
        f"(first {big['first_ask_tell_s']:.3f} s wall, {big['first_ask_tell_cpu_s']:.3f} s cpu); "
        f"process peak RSS {rss:.0f} MiB"
    )
    print(
        f"quality at N = {q['n']}: near the incumbent |Δμ| max {q['mean_diff_max']:.3g} "
        f"(rms {q['mean_diff_rms']:.3g}), |Δσ| max {q['std_diff_max']:.3g} reward std; "
        f"true-error rms exact {q['true_error_rms_exact']:.3g}, subset "
        f"{q['true_error_rms_subset']:.3g}; merit loss {q['merit_loss']:.3g} "
        f"(of {q['exact_merit_of_exact_suggestion']:.4g}); true reward of the suggestion exact "
        f"{q['true_reward_of_exact_suggestion']:.4g}, subset "
        f"{q['true_reward_of_subset_suggestion']:.4g}; suggest cpu exact "
        f"{q['suggest_cpu_exact_s']:.2f} s, subset {q['suggest_cpu_subset_s']:.2f} s"
    )
    load = result["environment"]
    print(
        f"load average at start {load['load_average_at_start']}, end {load['load_average_at_end']}"
    )
    say(f"wrote {path}")
    return 0


def _peer_step(name: str, n: int, d: int, seed: int) -> Callable[[], None]:
    """Gives an ask + tell step of the named peer, loaded with n stored trials (untimed)."""
    X, y = stored_trials(n, d, seed)
    names = [f"x{i}" for i in range(d)]
    if name.startswith("optuna"):
        import optuna

        optuna.logging.set_verbosity(optuna.logging.WARNING)
        sampler = (
            optuna.samplers.GPSampler(seed=seed)
            if name == "optuna-gp"
            else optuna.samplers.TPESampler(seed=seed)
        )
        study = optuna.create_study(direction="maximize", sampler=sampler)
        space: dict[str, optuna.distributions.BaseDistribution] = {
            k: optuna.distributions.FloatDistribution(0.0, 1.0) for k in names
        }
        study.add_trials(
            [
                optuna.trial.create_trial(
                    params=dict(zip(names, map(float, x), strict=True)),
                    distributions=space,
                    value=float(r),
                )
                for x, r in zip(X, y, strict=True)
            ]
        )

        def optuna_step() -> None:
            trial = study.ask(space)
            x = np.array([trial.params[k] for k in names])
            study.tell(trial, float(reward(x[None], seed)[0]))

        return optuna_step
    if name == "skopt-gp":
        from skopt import Optimizer as SkoptOptimizer

        opt = SkoptOptimizer(
            [(0.0, 1.0)] * d, base_estimator="GP", n_initial_points=0, random_state=seed
        )
        with warnings.catch_warnings():
            warnings.simplefilter("ignore")
            opt.tell([list(map(float, x)) for x in X], [-float(r) for r in y])

        def skopt_step() -> None:
            with warnings.catch_warnings():
                warnings.simplefilter("ignore")
                x = np.asarray(opt.ask(), dtype=float)
                opt.tell(list(map(float, x)), -float(reward(x[None], seed)[0]))

        return skopt_step
    if name == "bayes-opt":
        from bayes_opt import BayesianOptimization

        bo = BayesianOptimization(
            f=None,
            pbounds={k: (0.0, 1.0) for k in names},
            random_state=seed,
            verbose=0,
            allow_duplicate_points=True,
        )
        for x, r in zip(X, y, strict=True):
            bo.register(params=dict(zip(names, map(float, x), strict=True)), target=float(r))

        def bayes_step() -> None:
            with warnings.catch_warnings():
                warnings.simplefilter("ignore")
                params = bo.suggest()
            x = np.array([params[k] for k in names])
            bo.register(params=params, target=float(reward(x[None], seed)[0]))

        return bayes_step
    raise ValueError(f"unknown peer {name!r}: choose from {', '.join(PEER_NAMES)}")


def _sizes(text: str, what: str) -> list[int]:
    try:
        values = [int(v) for v in text.split(",") if v.strip()]
    except ValueError:
        raise SystemExit(f"{what} must be comma-separated integers, got {text!r}") from None
    if not values or min(values) < 1:
        raise SystemExit(f"{what} must be positive integers, got {text!r}")
    return values


def _plot(result: dict[str, Any], path: Path) -> None:
    """Writes the time-against-N figure."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, ax = plt.subplots(figsize=(6, 4))
    cases = result["merit"]
    for d in sorted({c["d"] for c in cases}):
        rows = sorted((c["n"], c["median_ask_tell_s"]) for c in cases if c["d"] == d)
        ax.plot(*zip(*rows, strict=True), "o-", label=f"Merit, d = {d}")
    for name, rows in result.get("peers", {}).items():
        done = sorted((r["n"], r["median_ask_tell_s"]) for r in rows if "median_ask_tell_s" in r)
        if done:
            ax.plot(*zip(*done, strict=True), "s--", label=f"{name}, d = 8")
    ax.set_xscale("log")
    ax.set_yscale("log")
    ax.set_xlabel("stored trials N")
    ax.set_ylabel("median ask + tell (s, wall)")
    ax.set_title(f"one suggestion, seed {result['settings']['seed']}")
    ax.grid(True, which="both", alpha=0.3)
    ax.legend(fontsize=7)
    save_figure(fig, path)


def main(argv: list[str]) -> int:
    """Runs the latency benchmark; gives the exit status."""
    args = build_parser().parse_args(argv)
    sizes = _sizes(args.sizes, "--sizes")
    dims = _sizes(args.dims, "--dims")
    peer_sizes = _sizes(args.peer_sizes, "--peer-sizes")
    if args.repeats < 1:
        raise SystemExit("--repeats must be at least 1")
    # Load every BLAS first: threadpoolctl only caps the libraries already loaded.
    import scipy.linalg  # noqa: F401
    from threadpoolctl import threadpool_limits

    import app.optimizer  # noqa: F401

    if args.large:
        if min(args.large_n, args.quality_n) < 2:
            raise SystemExit("--large-n and --quality-n must be at least 2")
        return run_large(args, argv)
    if args.peers:
        for module in ("optuna", "skopt", "bayes_opt", "sklearn.gaussian_process"):
            with contextlib.suppress(ImportError):
                importlib.import_module(module)

    merit_cases = [(n, d) for d in dims for n in sizes]
    if args.peers:
        merit_cases += [(n, 8) for n in peer_sizes if (n, 8) not in merit_cases]
    result: dict[str, Any] = {
        "benchmark": "latency",
        "command": "merit bench latency " + shlex.join(argv),
        "settings": {
            "seed": args.seed,
            "sizes": sizes,
            "dims": dims,
            "repeats": args.repeats,
            "blas_threads": args.blas_threads,
            "optimizer_settings": args.merit_settings or "defaults",
        },
        "environment": {**environment(), "load_average_at_start": os.getloadavg()},
        "goals_s": GOALS,
        "merit": [],
    }
    say(f"latency: Merit at N in {sizes} x d in {dims}, seed {args.seed}, {args.repeats} repeats")
    with threadpool_limits(args.blas_threads):
        for n, d in tqdm(merit_cases, desc="merit", unit="case"):
            timings = merit_case(n, d, args.seed, args.repeats, args.merit_settings)
            result["merit"].append({"n": n, "d": d, **timings})
        if args.peers:
            result["peers"] = _run_peers(args, peer_sizes)
        if args.compare_starts:
            result["starts"] = [
                compare_starts(n, d, args.seed)
                for n, d in tqdm([(200, 8), (1000, 8), (200, 2)], desc="starts", unit="case")
            ]
    result["environment"]["load_average_at_end"] = os.getloadavg()
    _summarise(result)
    args.out.mkdir(parents=True, exist_ok=True)
    path = write_json(args.out / "latency.json", result)
    _plot(result, args.out / "latency.png")
    _print_table(result)
    say(f"wrote {path} and {args.out / 'latency.png'}")
    return 0


def _run_peers(args: argparse.Namespace, sizes: list[int]) -> dict[str, list[dict[str, Any]]]:
    """Gives each peer's timings at d = 8, or why a size was skipped."""
    out: dict[str, list[dict[str, Any]]] = {}
    for name in PEER_NAMES:
        rows: list[dict[str, Any]] = []
        last: tuple[int, float] | None = None
        for n in tqdm(sizes, desc=name, unit="N"):
            if last is not None and n > ALWAYS_RUN_UP_TO:
                predicted = last[1] * (n / last[0]) ** 2
                if predicted > args.peer_timeout:
                    rows.append(
                        {
                            "n": n,
                            "skipped": f"predicted {predicted:.0f} s per ask (from N = {last[0]} "
                            f"scaled as N²) > --peer-timeout {args.peer_timeout:g} s",
                        }
                    )
                    continue
            repeats = args.repeats if last is None or last[1] < 2.0 else 1
            try:
                row = _measure(partial(_peer_step, name, n, 8, args.seed), repeats)
            except ImportError as exc:
                rows.append({"n": n, "skipped": f"not installed: {exc}"})
                break
            rows.append({"n": n, **row})
            last = (n, max(row["median_ask_tell_s"], row["first_ask_tell_s"]))
        out[name] = rows
    return out


def _summarise(result: dict[str, Any]) -> None:
    """Adds the goals' verdicts and the peers' ratios to Merit."""
    merit = {(c["n"], c["d"]): c for c in result["merit"]}
    verdicts = {}
    for key, goal in GOALS.items():
        n, d = (int(v) for v in key.split("x"))
        if (n, d) in merit:
            t = merit[(n, d)]["median_ask_tell_s"]
            cpu = merit[(n, d)]["median_ask_tell_cpu_s"]
            verdicts[key] = {
                "median_s": t,
                "median_cpu_s": cpu,
                "goal_s": goal,
                "met": t <= goal,
                "met_in_cpu_time": cpu <= goal,
            }
    result["goals_met"] = verdicts
    for rows in result.get("peers", {}).values():
        for row in rows:
            if "median_ask_tell_s" in row and (row["n"], 8) in merit:
                row["ratio_to_merit"] = (
                    row["median_ask_tell_s"] / merit[(row["n"], 8)]["median_ask_tell_s"]
                )


def _print_table(result: dict[str, Any]) -> None:
    """Prints what was measured, one line per case."""
    s = result["settings"]
    print(f"latency, seed {s['seed']}, {s['repeats']} repeats, BLAS threads {s['blas_threads']}")
    print(f"{'who':>11} {'N':>6} {'d':>3} {'median s':>9} {'cpu s':>8} {'first s':>8} {'MiB':>7}")
    for c in result["merit"]:
        print(
            f"{'merit':>11} {c['n']:>6} {c['d']:>3} {c['median_ask_tell_s']:>9.4f} "
            f"{c['median_ask_tell_cpu_s']:>8.4f} {c['first_ask_tell_s']:>8.3f} "
            f"{c['peak_traced_mib']:>7.1f}"
        )
    for name, rows in result.get("peers", {}).items():
        for r in rows:
            if "skipped" in r:
                print(f"{name:>11} {r['n']:>6} {8:>3}  skipped: {r['skipped']}")
            else:
                print(
                    f"{name:>11} {r['n']:>6} {8:>3} {r['median_ask_tell_s']:>9.4f} "
                    f"{r['median_ask_tell_cpu_s']:>8.4f} {r['first_ask_tell_s']:>8.3f} "
                    f"{r['peak_traced_mib']:>7.1f}  x{r.get('ratio_to_merit', float('nan')):.1f}"
                )
    for c in result.get("starts", []):
        print(
            f"starts N={c['n']} d={c['d']}: merit lost by the top-{c['max_starts']} subset "
            f"max {c['merit_gap_max']:.2e} (mean {c['merit_gap_mean']:.2e}); cpu "
            f"{c['cpu_subset_s']:.3f} s instead of {c['cpu_every_start_s']:.3f} s"
        )
    for key, v in result["goals_met"].items():
        print(
            f"goal {key}: median {v['median_s']:.4f} s wall, {v['median_cpu_s']:.4f} s cpu "
            f"<= {v['goal_s']} s: wall {v['met']}, cpu {v['met_in_cpu_time']}"
        )
    load = result["environment"]
    print(
        f"load average at start {load['load_average_at_start']}, end {load['load_average_at_end']}"
    )
