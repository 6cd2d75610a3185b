"""`merit bench bbob`: COCO's noiseless BBOB suite (f1-f24) for Merit and its peers.

The field's standard suite, through the `coco-experiment` package (module `cocoex`, in the
`peers` extra): problems nobody here designed. Every (optimizer, dimension, function, instance)
is one run in a process of its own. The run is told a shared initial design (the scrambled
Sobol points of `benchmarks.problems.sobol_design`, `n_initial_for(d)` of them, drawn from the
run's seed), then asks and is told the reward -f(x) until the largest budget is spent. No
optimizer knows its budget, so the first 20·d trials of a 50·d run are a 20·d run.

The run's seed is 1000·function + instance, the same for every optimizer, so they all start
from the same points. A run is checkpointed under ``--cache`` (outside git) with the version of
the optimizer that made it (for Merit a digest of app/optimizer's source and its settings), so
an interrupted benchmark resumes and a changed Merit reruns only Merit.

Measures, per dimension and per BBOB function group, at each budget B (COCO's terms):
- **targets reached**: the share of the eight targets f - f_opt ≤ 10^k, k in TARGET_EXPONENTS,
  that the best point of the first B trials reaches, averaged over runs (the ECDF's end value);
  the ECDF over evaluations is the figure;
- **final precision**: the median over runs of the best f - f_opt in B trials;
- **learning**: log10 of the mean f - f_opt over all B trials (what every trial cost),
  averaged over runs (a geometric mean, since f - f_opt spans decades between functions);
- **repeats**: the share of asked points (after the design) equal to an earlier trial's point
  (max-norm distance ≤ REPEAT_TOLERANCE of the box), a trial that teaches nothing on these
  deterministic functions.
Merit's standing against the best other optimizer on each is a paired comparison over the
(function, instance) runs (`benchmarks.peers.paired_difference`).
"""

from __future__ import annotations

import argparse
import json
import os
import time
import traceback
from collections.abc import Sequence
from concurrent.futures import ProcessPoolExecutor, as_completed
from dataclasses import dataclass
from multiprocessing import get_context
from pathlib import Path
from typing import Any

import numpy as np

from benchmarks._common import (
    environment,
    machine,
    other_machine,
    save_figure,
    say,
    stream,
    write_json,
)
from benchmarks.peer_adapters import make_peer, merit_settings, peer_version, set_merit_settings
from benchmarks.peers import COLOURS, paired_difference
from benchmarks.problems import n_initial_for, sobol_design

TARGET_EXPONENTS = (2, 1, 0, -1, -2, -3, -5, -8)
GROUPS = {
    "separable": range(1, 6),
    "moderate": range(6, 10),
    "ill-conditioned": range(10, 15),
    "multimodal": range(15, 20),
    "weakly structured": range(20, 25),
}
REPEAT_TOLERANCE = 1e-9
OPTIMIZERS = ("merit", "optuna-gp", "skopt-gp", "random")
_KEY = 77  # the stream of the shared initial design, apart from other benchmarks' streams
_DEFAULT_CACHE = Path(".cache/merit-bench/bbob")


@dataclass(frozen=True)
class RunSpec:
    """One run: an optimizer on one BBOB problem for `trials` trials, checkpointed at `path`."""

    optimizer: str
    dim: int
    function: int
    instance: int
    trials: int
    path: Path
    settings: str  # Merit's --merit-settings (JSON), "" for its defaults


def run_seed(function: int, instance: int) -> int:
    """Gives the seed of a (function, instance): the same for every optimizer and dimension."""
    return 1000 * function + instance


def _variant(settings: str) -> str:
    """Gives the checkpoint folder's suffix of Merit's settings: "" for its defaults."""
    if not settings:
        return ""
    import hashlib

    canonical = json.dumps(json.loads(settings), sort_keys=True)
    return "-" + hashlib.sha256(canonical.encode()).hexdigest()[:10]


def checkpoint_path(cache: Path, optimizer: str, settings: str, dim: int, f: int, i: int) -> Path:
    """Gives where a run keeps its trials."""
    folder = optimizer + (_variant(settings) if optimizer == "merit" else "")
    return cache / folder / f"d{dim}" / f"f{f:02d}-i{i}.json"


def _load(spec: RunSpec) -> dict[str, Any] | None:
    """Gives a finished run's record from its checkpoint, or None when it must run (missing,
    shorter than asked, failed, or made by another version of the optimizer)."""
    if not spec.path.exists():
        return None
    record: dict[str, Any] = json.loads(spec.path.read_text())
    if record.get("error") is not None or len(record["precision"]) < spec.trials:
        return None
    set_merit_settings(spec.settings)
    if record.get("version") != peer_version(spec.optimizer):
        return None
    return record


def run_one(spec: RunSpec) -> dict[str, Any]:
    """Gives the record of one run, running it unless its checkpoint has it."""
    done = _load(spec)
    if done is not None:
        return done
    import cocoex

    set_merit_settings(spec.settings)
    problem = cocoex.BareProblem("bbob", spec.function, spec.dim, spec.instance)
    f_opt = float(problem.best_value())
    bounds = np.array([[-5.0, 5.0]] * spec.dim)
    seed = run_seed(spec.function, spec.instance)
    design = sobol_design(bounds, n_initial_for(spec.dim), stream(seed, _KEY))
    record: dict[str, Any] = {
        "optimizer": spec.optimizer,
        "version": peer_version(spec.optimizer),
        "settings": merit_settings() if spec.optimizer == "merit" else None,
        "dim": spec.dim,
        "function": spec.function,
        "instance": spec.instance,
        "seed": seed,
        "n_initial": len(design),
        "f_opt": f_opt,
        "error": None,
    }
    start = time.perf_counter()
    try:
        peer = make_peer(spec.optimizer, bounds, seed, design)
        points: list[np.ndarray] = []
        values: list[float] = []
        seconds: list[float] = []
        for x in design[: spec.trials]:
            fx = float(problem(x))
            peer.tell(x, -fx)
            points.append(x)
            values.append(fx)
        while len(points) < spec.trials:
            tick = time.perf_counter()
            x = np.asarray(peer.ask(), dtype=float)
            asked = time.perf_counter() - tick
            if not np.all((x >= -5.0) & (x <= 5.0)):
                raise ValueError(f"{spec.optimizer} asked for {x.tolist()}, outside the box")
            fx = float(problem(x))
            tick = time.perf_counter()
            peer.tell(x, -fx)
            seconds.append(asked + time.perf_counter() - tick)
            points.append(x)
            values.append(fx)
        record["x"] = np.array(points).tolist()
        record["precision"] = (np.array(values) - f_opt).tolist()
        record["suggestion_seconds"] = seconds
    except Exception:  # a peer's crash is a result to report, not the end of the benchmark
        record["error"] = traceback.format_exc()
    record["seconds"] = time.perf_counter() - start
    spec.path.parent.mkdir(parents=True, exist_ok=True)
    write_json(spec.path, record)
    return record


def repeats(x: np.ndarray, n_initial: int) -> float:
    """Gives the share of the asked points (rows from n_initial on) equal to an earlier row
    within REPEAT_TOLERANCE of the box [-5, 5] (max-norm)."""
    unit = (np.asarray(x, dtype=float) + 5.0) / 10.0  # (n, d)
    asked = range(n_initial, unit.shape[0])
    if not asked:
        return 0.0
    hits = sum(
        bool(np.any(np.max(np.abs(unit[:k] - unit[k]), axis=1) <= REPEAT_TOLERANCE)) for k in asked
    )
    return hits / len(asked)


def run_measures(record: dict[str, Any], budget: int) -> dict[str, float]:
    """Gives one run's measures over its first `budget` trials."""
    precision = np.maximum(np.asarray(record["precision"][:budget], dtype=float), 0.0)
    best = float(np.min(precision))
    targets = 10.0 ** np.array(TARGET_EXPONENTS, dtype=float)
    return {
        "targets_reached": float(np.mean(best <= targets)),
        "final_precision": best,
        "log_mean_precision": float(np.log10(max(float(np.mean(precision)), 1e-12))),
        "repeats": repeats(np.asarray(record["x"][:budget]), int(record["n_initial"])),
    }


def ecdf(records: Sequence[dict[str, Any]], budget: int) -> list[float]:
    """Gives, after each evaluation 1..budget, the share of (run, target) pairs reached."""
    targets = 10.0 ** np.array(TARGET_EXPONENTS, dtype=float)
    curves = []
    for record in records:
        running = np.minimum.accumulate(np.asarray(record["precision"][:budget], dtype=float))
        curves.append(np.mean(running[:, None] <= targets[None, :], axis=1))
    return np.mean(curves, axis=0).tolist() if curves else []


def group_of(function: int) -> str:
    """Gives the BBOB function group's name of function 1-24."""
    return next(name for name, members in GROUPS.items() if function in members)


def summarise(records: dict[str, list[dict[str, Any]]], dim: int, budget: int) -> dict[str, Any]:
    """Gives the measures of every optimizer at one (dimension, budget), overall and per group,
    with per-problem values (keyed "f-i") for the paired comparison."""
    out: dict[str, Any] = {}
    for name, runs in records.items():
        per_problem = {f"{r['function']}-{r['instance']}": run_measures(r, budget) for r in runs}
        entry: dict[str, Any] = {"runs": len(runs), "per_problem": per_problem}
        for group in ["all", *GROUPS]:
            keys = [
                k for k in per_problem if group == "all" or group_of(int(k.split("-")[0])) == group
            ]
            if not keys:
                continue
            values = {m: np.array([per_problem[k][m] for k in keys]) for m in per_problem[keys[0]]}
            entry[group] = {
                "targets_reached": float(np.mean(values["targets_reached"])),
                "median_final_log10_precision": float(
                    np.log10(max(float(np.median(values["final_precision"])), 1e-12))
                ),
                "log_mean_precision": float(np.mean(values["log_mean_precision"])),
                "repeats": float(np.mean(values["repeats"])),
            }
        entry["ecdf"] = ecdf(runs, budget)
        entry["seconds_per_suggestion"] = float(
            np.mean([np.mean(r["suggestion_seconds"]) for r in runs if r["suggestion_seconds"]])
        )
        out[name] = entry
    return out


def standing(summary: dict[str, Any]) -> dict[str, Any]:
    """Gives Merit minus the best other optimizer (by its mean), paired over the problems both
    ran, on targets reached (higher is better) and learning (lower is better)."""
    if "merit" not in summary:
        return {}
    merit = summary["merit"]["per_problem"]
    verdicts: dict[str, Any] = {}
    for measure, sign in (("targets_reached", 1.0), ("log_mean_precision", -1.0)):
        others = [n for n in summary if n not in ("merit", "random")]
        if not others:
            continue
        best = max(others, key=lambda n: sign * summary[n]["all"][measure])
        keys = sorted(set(merit) & set(summary[best]["per_problem"]))
        ours = [sign * merit[k][measure] for k in keys]
        theirs = [sign * summary[best]["per_problem"][k][measure] for k in keys]
        verdicts[measure] = {"against": best, **paired_difference(ours, theirs)}
    return verdicts


def _table(dim: int, budget: int, summary: dict[str, Any]) -> str:
    """Gives a plain-text table of one (dimension, budget)."""
    lines = [
        f"d = {dim}, budget {budget} ({budget // dim}·d) — targets reached / log10 median "
        "final precision / log10 mean f-fopt over trials / repeats"
    ]
    header = f"{'group':<18}" + "".join(f"{n:>30}" for n in summary)
    lines.append(header)
    for group in ["all", *GROUPS]:
        cells = []
        for name in summary:
            g = summary[name].get(group)
            cells.append(
                f"{g['targets_reached']:.3f} {g['median_final_log10_precision']:6.2f} "
                f"{g['log_mean_precision']:6.2f} {g['repeats']:.2f}"
                if g
                else "-"
            )
        lines.append(f"{group:<18}" + "".join(f"{c:>30}" for c in cells))
    return "\n".join(lines)


def plot(results: dict[str, Any], path: Path) -> Path:
    """Gives the ECDF figure: one panel per (dimension, budget), one line per optimizer."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    keys = list(results)
    fig, axes = plt.subplots(1, len(keys), figsize=(4.2 * len(keys), 3.6), squeeze=False)
    for ax, key in zip(axes[0], keys, strict=True):
        entry = results[key]
        for name, measures in entry["optimizers"].items():
            curve = measures["ecdf"]
            evals = np.arange(1, len(curve) + 1) / entry["dim"]
            ax.plot(evals, curve, label=name, color=COLOURS.get(name, None))
        ax.set_xscale("log")
        ax.set_ylim(0, 1)
        ax.set_xlabel("evaluations / dimension")
        ax.set_ylabel("share of (run, target) reached")
        ax.set_title(f"BBOB f1-f24, d = {entry['dim']}, {entry['budget'] // entry['dim']}·d")
        ax.grid(alpha=0.3)
    axes[0][0].legend(loc="upper left", fontsize=8)
    return save_figure(fig, path)


def run_all(specs: list[RunSpec], jobs: int) -> None:
    """Runs every spec not in its checkpoint, each in a fresh process, with progress."""
    from tqdm import tqdm

    todo = [s for s in specs if _load(s) is None]
    say(f"{len(specs) - len(todo)} of {len(specs)} runs found in checkpoints; running {len(todo)}")
    if not todo:
        return
    for var in ("OMP_NUM_THREADS", "OPENBLAS_NUM_THREADS", "MKL_NUM_THREADS"):
        os.environ.setdefault(var, "1")
    # Cheap runs first (low dimension, Merit and random before the slow GP peers).
    todo.sort(key=lambda s: (s.dim, s.optimizer not in ("merit", "random"), s.function))
    with (
        ProcessPoolExecutor(
            max_workers=jobs, mp_context=get_context("spawn"), max_tasks_per_child=1
        ) as pool,
        tqdm(total=len(todo), desc="bbob runs", unit="run") as bar,
    ):
        futures = {pool.submit(run_one, spec): spec for spec in todo}
        for future in as_completed(futures):
            spec = futures[future]
            record = future.result()
            label = f"{spec.optimizer} d{spec.dim} f{spec.function} i{spec.instance}"
            if record["error"] is not None:
                bar.write(f"{label} failed: {record['error'].splitlines()[-1]}")
            bar.set_postfix_str(label)
            bar.update()


def _functions(text: str) -> list[int]:
    """Gives the function numbers of "1-24" or "1,5,10"."""
    out: list[int] = []
    for part in text.split(","):
        low, _, high = part.partition("-")
        out.extend(range(int(low), int(high or low) + 1))
    if not out or min(out) < 1 or max(out) > 24:
        raise argparse.ArgumentTypeError(f"functions must lie in 1-24, got {text!r}")
    return out


def _per_dim(items: Sequence[str]) -> dict[int, list[int]]:
    """Gives {dim: [values]} of "DIM:A,B" items; raises ValueError on another form."""
    out: dict[int, list[int]] = {}
    for item in items:
        dim, values = item.split(":")
        out[int(dim)] = [int(v) for v in values.split(",")]
    return out


def build_parser() -> argparse.ArgumentParser:
    """Gives the command line of `merit bench bbob`."""
    parser = argparse.ArgumentParser(
        prog="merit bench bbob",
        description=(
            "COCO's BBOB suite (f1-f24) for Merit, Optuna GP, scikit-optimize and random "
            "search: targets reached, final precision, mean precision over the trials and "
            "repeated points, per dimension and function group. Resumable: finished runs are "
            "read from --cache. Needs the `peers` extra (coco-experiment)."
        ),
    )
    parser.add_argument("--dims", type=int, nargs="+", default=[2, 5, 10])
    parser.add_argument("--functions", type=_functions, default=_functions("1-24"))
    parser.add_argument("--instances", type=int, nargs="+", default=[1, 2, 3])
    parser.add_argument(
        "--dim-instances",
        nargs="*",
        default=[],
        metavar="DIM:I,J",
        help="instances for one dimension instead of --instances, e.g. 10:1 (a costly one)",
    )
    parser.add_argument(
        "--budgets",
        type=int,
        nargs="+",
        default=[20, 50],
        help="budgets in evaluations per dimension (default 20 50); the largest is run",
    )
    parser.add_argument(
        "--dim-budgets",
        nargs="*",
        default=[],
        metavar="DIM:B,C",
        help="budgets for one dimension instead of --budgets, e.g. 10:20 (a costly one)",
    )
    parser.add_argument("--optimizers", nargs="+", default=list(OPTIMIZERS))
    parser.add_argument(
        "--skip",
        nargs="*",
        default=[],
        metavar="OPT:DIM",
        help="optimizer and dimension pairs not to run, e.g. skopt-gp:10 (too slow here)",
    )
    parser.add_argument("--jobs", type=int, default=2, help="runs at once (default 2)")
    parser.add_argument("--out", type=Path, default=Path("results/bbob"))
    parser.add_argument("--cache", type=Path, default=_DEFAULT_CACHE)
    parser.add_argument(
        "--merit-settings",
        default="",
        help="a JSON object of Merit settings for a variant (default: Merit's defaults)",
    )
    parser.add_argument(
        "--cocopp",
        type=Path,
        default=None,
        metavar="DIR",
        help="also write the runs in COCO's data format and COCO's cocopp pages under DIR "
        "(hundreds of files: keep DIR outside git), and cocopp's ECDF figure as "
        "OUT/bbob-cocopp.png",
    )
    parser.add_argument("--quiet", action="store_true", help="do not print the tables")
    parser.add_argument(
        "--summarise-only",
        action="store_true",
        help="run nothing: summarise the runs found in --cache (missing ones are left out and "
        "each optimizer's run count says so)",
    )
    return parser


def main(argv: list[str]) -> int:
    """Runs the benchmark and writes OUT/bbob.json and OUT/bbob-ecdf.png."""
    args = build_parser().parse_args(argv)
    try:
        import cocoex  # noqa: F401
    except ImportError:
        say("merit bench bbob needs coco-experiment: pip install -e '.[peers]'")
        return 2
    try:
        set_merit_settings(args.merit_settings)
    except ValueError as error:
        say(f"--merit-settings: {error}")
        return 2
    skip = {tuple(s.split(":")) for s in args.skip}
    try:
        by_dim = _per_dim(args.dim_instances)
        budgets_by_dim = _per_dim(args.dim_budgets)
    except ValueError:
        say(
            "--dim-instances and --dim-budgets take DIM:I,J pairs, got "
            f"{args.dim_instances} and {args.dim_budgets}"
        )
        return 2
    budgets = {d: sorted(budgets_by_dim.get(d, args.budgets)) for d in args.dims}
    if min(min(b) for b in budgets.values()) < 1:
        say(f"budgets must be at least 1 evaluation per dimension, got {budgets}")
        return 2
    specs = [
        RunSpec(
            name,
            d,
            f,
            i,
            max(budgets[d]) * d,
            checkpoint_path(args.cache, name, args.merit_settings, d, f, i),
            args.merit_settings,
        )
        for d in args.dims
        for name in args.optimizers
        if (name, str(d)) not in skip
        for f in args.functions
        for i in by_dim.get(d, args.instances)
    ]
    if not args.summarise_only:
        run_all(specs, args.jobs)
    results: dict[str, Any] = {}
    measured: dict[str, list[dict[str, Any]]] = {}  # every dimension's compared runs
    for d in args.dims:
        by_name: dict[str, list[dict[str, Any]]] = {}
        for spec in specs:
            if spec.dim != d:
                continue
            record = _load(spec)
            if record is not None:
                by_name.setdefault(spec.optimizer, []).append(record)
        if not by_name:
            continue
        # Every optimizer is measured on the problems all of them finished (a summary of an
        # unfinished grid compares like with like).
        common = set.intersection(
            *[{(r["function"], r["instance"]) for r in runs} for runs in by_name.values()]
        )
        by_name = {
            name: [r for r in runs if (r["function"], r["instance"]) in common]
            for name, runs in by_name.items()
        }
        for name, runs in by_name.items():
            measured.setdefault(name, []).extend(runs)
        for multiple in budgets[d]:
            budget = multiple * d
            summary = summarise(by_name, d, budget)
            results[f"d{d}-{multiple}d"] = {
                "dim": d,
                "budget": budget,
                "optimizers": summary,
                "merit_standing": standing(summary),
            }
            if not args.quiet:
                print(_table(d, budget, summary))
                for measure, verdict in results[f"d{d}-{multiple}d"]["merit_standing"].items():
                    print(
                        f"  merit vs {verdict['against']} on {measure}: "
                        f"{verdict['difference']:+.3f} ± {verdict['se']:.3f} "
                        f"(p = {verdict['p_value']:.2g}, {verdict['verdict']})"
                    )
    if not results:
        # A run that measured nothing (a --summarise-only on an empty cache, every run failed)
        # must not replace an earlier summary with an empty one.
        say(
            f"no finished run in {args.cache} for these dimensions and optimizers: nothing to "
            f"summarise, {args.out / 'bbob.json'} left as it was"
        )
        return 1
    set_merit_settings(args.merit_settings)
    here = environment()
    carried = _carry(args.out / "bbob.json", results, merit_settings())
    results = dict(sorted(results.items(), key=lambda item: (item[1]["dim"], item[1]["budget"])))
    data = {
        "benchmark": "bbob",
        "command": "merit bench bbob " + " ".join(argv),
        "settings": {
            "dims": args.dims,
            "functions": args.functions,
            "instances": {str(d): by_dim.get(d, args.instances) for d in args.dims},
            "budgets_per_dim": {str(d): budgets[d] for d in args.dims},
            "optimizers": args.optimizers,
            "skipped": sorted(":".join(s) for s in skip),
            "seed": "1000 * function + instance (shared initial design, Sobol)",
            "targets": [10.0**k for k in TARGET_EXPONENTS],
            "merit_settings": merit_settings(),
            "versions": {name: peer_version(name) for name in args.optimizers},
        },
        "environment": here,
        "results": results,
    }
    args.out.mkdir(parents=True, exist_ok=True)
    write_json(args.out / "bbob.json", data)
    for key in carried:
        kept = results[key]["carried"]
        say(f"{key} kept from the earlier bbob.json ({kept['command']}): not run here")
        if other_machine(kept["made_on"], here):
            say(
                f"warning: {key} was made on another machine ({kept['made_on']['cpu']}; "
                f"{kept['made_on']['blas']}) than this run: a GP method's runs differ between "
                "CPUs whose BLAS kernels differ; rerun that cell here to compare within one machine"
            )
        if kept["versions"].get("merit") not in (None, peer_version("merit")):
            say(
                f"{key}: made with Merit {kept['versions']['merit']}, not this "
                f"{peer_version('merit')}: rerun it (its --dims and --dim-budgets) to refresh it"
            )
    plot(results, args.out / "bbob-ecdf.png")
    say(f"wrote {args.out / 'bbob.json'}")
    if args.cocopp is not None and measured:
        return _cocopp(measured, args.cocopp, args.out)
    return 0


def _carry(path: Path, results: dict[str, Any], settings: dict[str, Any]) -> list[str]:
    """Keeps in `results` each (dimension, budget) cell of the earlier OUT/bbob.json that this
    run did not measure, with what it was made by (`carried`: command, versions, machine), so
    that a run of one costly cell does not erase the others; gives the keys kept. Nothing is
    kept from a file of another Merit variant (--merit-settings). (A run that measured nothing
    writes no file at all: main returns before this.)"""
    if not path.exists():
        return []
    try:
        previous = json.loads(path.read_text())
    except (OSError, ValueError):
        return []
    if previous.get("benchmark") != "bbob":
        return []
    old_settings = previous.get("settings", {})
    if old_settings.get("merit_settings", {}) != settings:
        return []
    kept = []
    for key, cell in previous.get("results", {}).items():
        if key in results:
            continue
        carried = cell.get("carried") or {
            "command": previous.get("command", "unknown"),
            "versions": old_settings.get("versions", {}),
            "made_on": machine(previous.get("environment", {})),
        }
        results[key] = {**cell, "carried": carried}
        kept.append(key)
    return kept


def _cocopp(records: dict[str, list[dict[str, Any]]], folder: Path, out: Path) -> int:
    """Writes the runs in COCO's format and cocopp's pages under folder, and cocopp's ECDF
    figures, side by side, as out/bbob-cocopp.png."""
    from benchmarks import coco_export

    try:
        coco_export.import_cocopp()
    except ImportError:
        say("--cocopp needs cocopp: pip install -e '.[peers]'")
        return 2
    if folder.exists() and not folder.is_dir():
        say(f"--cocopp takes a folder; {folder} is a file")
        return 2
    say(f"writing the runs in COCO's data format under {folder / 'exdata'}")
    data = coco_export.export_runs(records, folder)
    say("running cocopp (COCO's post-processing; a minute or two)")
    pages = coco_export.run_cocopp(list(data.values()), folder / "cocopp")
    figures = coco_export.ecdf_figures(pages)
    if not figures:
        say(f"cocopp wrote no ECDF figure; see {folder / 'cocopp' / 'cocopp.log'}")
        return 1
    coco_export.combine(figures, out / "bbob-cocopp.png")
    say(f"wrote {pages / 'index.html'} and {out / 'bbob-cocopp.png'}")
    return 0
