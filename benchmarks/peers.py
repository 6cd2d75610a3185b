"""`merit bench peers`: gives Merit's sample efficiency against Optuna, scikit-optimize,
bayesian-optimization and random search, on the same problems, seeds and budgets.

Every (problem, peer, seed) is one run: the peer is told the problem's shared initial points,
then asks and is told until `--trials` trials (the initial ones included) are spent. A run's
trials are scored by their noise-free expected reward where the problem has one (the PD task's
observed return otherwise), and written to a checkpoint under `OUT/peers-runs/`, so an
interrupted benchmark resumes where it stopped. The summary `OUT/peers.json` and one figure
per problem `OUT/peers-PROBLEM.png` are rebuilt from all checkpoints at the end. The checkpoints
are not committed: where a (problem, peer) has none (a new checkout), its summary in the earlier
`OUT/peers.json` is kept, and not run again, while it was made by the same peer version on the
same seeds and trials; the problem then lists the peer under `carried_over`.

Measures, mean and standard error over seeds, at 25, 50 and 100 trials:
- mean reward over all trials so far (the paper's measure: every episode costs);
- best reward found so far, and simple regret where the optimum is known;
- both also normalised to [0, 1] (see benchmarks.problems), so they average across problems;
- time per suggestion: the wall time of one ask plus one tell, the episode excluded.

Every seed's values at each budget are kept too ("per_seed"), so Merit's standing against the
best other peer is also a paired comparison: the mean over seeds of Merit's value minus the
peer's on the same seed (same instance, initial points and noise), its standard error, and a
verdict, "ahead" or "behind" where a two-sided paired t-test at 5 % says the difference is not
zero, "tied" where it cannot tell.
"""

from __future__ import annotations

import argparse
import json
import math
import os
import subprocess
import time
import traceback
from collections.abc import Sequence
from concurrent.futures import ProcessPoolExecutor, as_completed
from dataclasses import dataclass
from multiprocessing import get_context
from pathlib import Path
from typing import Any

import numpy as np
import scipy.stats

from benchmarks._common import (
    environment,
    machine,
    other_machine,
    save_figure,
    say,
    stream,
    write_json,
)
from benchmarks.peer_adapters import (
    PEERS,
    Peer,
    make_peer,
    merit_settings,
    peer_version,
    set_merit_settings,
)
from benchmarks.problems import PROBLEMS, Instance

BUDGETS = (25, 50, 100)
# The paired comparison's test: two-sided, at this level (see merit_standing).
SIGNIFICANCE = 0.05
# Colours fixed per peer so that every figure reads the same; Merit in black, as the paper
# draws its proposed method.
COLOURS = {
    "merit": "black",
    "optuna-tpe": "tab:orange",
    "optuna-gp": "tab:red",
    "skopt-gp": "tab:green",
    "bayes-opt": "tab:blue",
    "random": "tab:gray",
}
SLOW_PEERS = ("skopt-gp", "bayes-opt")
# Merit through its own Optuna sampler is Merit, not a peer: `merit bench optuna` runs it.
DEFAULT_PEERS = tuple(p for p in PEERS if p != "merit-optuna")
_NOISE_KEY = 1000  # the stream of observation noise, apart from the problem's own streams


@dataclass(frozen=True)
class RunSpec:
    """One run of the benchmark: which problem, peer, seed and trial budget, and where to."""

    problem: str
    peer: str
    seed: int
    trials: int
    checkpoint: Path


def checkpoint_path(out: Path, problem: str, peer: str, seed: int) -> Path:
    """Gives where the run (problem, peer, seed) keeps its trials."""
    return out / "peers-runs" / problem / f"{peer}-seed{seed}.json"


def _load_checkpoint(spec: RunSpec) -> dict[str, Any] | None:
    """Gives a finished run's record if its checkpoint holds the trials asked for, of the
    problem as it is defined now (same initial points), else None."""
    if not spec.checkpoint.exists():
        return None
    record: dict[str, Any] = json.loads(spec.checkpoint.read_text())
    if record.get("error") is not None or len(record["scored"]) < spec.trials:
        return None
    design = PROBLEMS[spec.problem].make(spec.seed).initial_points
    k = min(len(design), spec.trials)
    # A checkpoint made before a problem's definition changed is stale: run it again; so is
    # one made by another version of the peer (Merit's source changes while it is developed).
    if record["n_initial"] != len(design) or not np.allclose(record["x"][:k], design[:k]):
        return None
    if record.get("version") != peer_version(spec.peer):
        return None
    return record


def run_one(spec: RunSpec) -> dict[str, Any]:
    """Gives the record of one run, from its checkpoint if it is there, else by running it."""
    done = _load_checkpoint(spec)
    if done is not None:
        return done
    problem = PROBLEMS[spec.problem]
    instance = problem.make(spec.seed)
    record: dict[str, Any] = {
        "problem": spec.problem,
        "peer": spec.peer,
        "seed": spec.seed,
        "trials": spec.trials,
        "n_initial": len(instance.initial_points),
        "version": peer_version(spec.peer),
        "error": None,
    }
    try:
        record.update(_trials(spec, instance))
    except Exception as error:  # a peer that crashes loses this run, not the benchmark
        record["error"] = f"{type(error).__name__}: {error}\n{traceback.format_exc(limit=-8)}"
    write_json(spec.checkpoint, record)
    return record


def noise_stream(problem: str, seed: int) -> np.random.Generator:
    """Gives the observation noise of a (problem, seed): every peer sees the same draws."""
    return stream(seed, PROBLEMS[problem].key, _NOISE_KEY)


def play(
    name: str, peer: Peer, instance: Instance, trials: int, noise: np.random.Generator
) -> tuple[list[np.ndarray], list[float], list[float]]:
    """Gives the points, observed rewards and suggestion times (ask + tell, per ask) of `trials`
    trials of a peer on an instance: the initial points told first, then the peer's asks."""
    low, high = instance.bounds[:, 0], instance.bounds[:, 1]
    points: list[np.ndarray] = []
    observed: list[float] = []
    seconds: list[float] = []
    for x in instance.initial_points[:trials]:
        reward = instance.observe(x, noise)
        peer.tell(x, reward)
        points.append(x)
        observed.append(reward)
    while len(points) < trials:
        start = time.perf_counter()
        x = np.asarray(peer.ask(), dtype=float)
        asked = time.perf_counter() - start
        if x.shape != low.shape or not np.all((x >= low) & (x <= high)):
            raise ValueError(f"{name} asked for {x.tolist()}, outside the bounds")
        reward = instance.observe(x, noise)
        start = time.perf_counter()
        peer.tell(x, reward)
        seconds.append(asked + time.perf_counter() - start)
        points.append(x)
        observed.append(reward)
    return points, observed, seconds


def _trials(spec: RunSpec, instance: Instance) -> dict[str, Any]:
    """Gives the points, observed and scored rewards and suggestion times of one run."""
    peer = make_peer(spec.peer, instance.bounds, spec.seed, instance.initial_points)
    noise = noise_stream(spec.problem, spec.seed)
    points, observed, seconds = play(spec.peer, peer, instance, spec.trials, noise)
    X = np.array(points)  # (trials, d)
    scored = instance.expected(X) if instance.expected is not None else np.array(observed)
    return {
        "x": X,
        "observed": observed,
        "scored": scored,
        "normalised": instance.normalise(scored),
        "best": instance.best,
        "suggestion_seconds": seconds,
    }


def _mean_se(values: np.ndarray) -> dict[str, float]:
    """Gives the mean over seeds (axis 0) and its standard error (nan for one seed)."""
    n = values.shape[0]
    se = float(np.std(values, ddof=1) / math.sqrt(n)) if n > 1 else math.nan
    return {"mean": float(np.mean(values)), "se": se}


def _curve(values: np.ndarray) -> dict[str, list[float]]:
    """Gives the per-trial mean over seeds and its standard error, for the figures."""
    n = values.shape[0]
    se = np.std(values, axis=0, ddof=1) / math.sqrt(n) if n > 1 else np.full(values.shape[1], 0.0)
    return {"mean": np.mean(values, axis=0).tolist(), "se": se.tolist()}


def summarise(records: list[dict[str, Any]], trials: int) -> dict[str, Any]:
    """Gives one peer's measures on one problem from its runs (all with >= `trials` trials)."""
    scored = np.array([r["scored"][:trials] for r in records])  # (seeds, trials)
    normalised = np.array([r["normalised"][:trials] for r in records])
    running_mean = np.cumsum(scored, axis=1) / np.arange(1, trials + 1)
    running_best = np.maximum.accumulate(scored, axis=1)
    norm_mean = np.cumsum(normalised, axis=1) / np.arange(1, trials + 1)
    norm_best = np.maximum.accumulate(normalised, axis=1)
    best = records[0]["best"]
    order = np.argsort([r["seed"] for r in records])  # per-seed values in seed order
    at: dict[str, Any] = {}
    per_seed: dict[str, Any] = {}
    for budget in sorted({b for b in BUDGETS if b <= trials} | {trials}):
        i = budget - 1
        per_seed[str(budget)] = {
            "mean_reward": running_mean[order, i].tolist(),
            "best_reward": running_best[order, i].tolist(),
        }
        entry = {
            "mean_reward": _mean_se(running_mean[:, i]),
            "best_reward": _mean_se(running_best[:, i]),
            "mean_normalised": _mean_se(norm_mean[:, i]),
            "best_normalised": _mean_se(norm_best[:, i]),
        }
        if best is not None:
            entry["simple_regret"] = _mean_se(best - running_best[:, i])
        at[str(budget)] = entry
    per_run = [float(np.mean(r["suggestion_seconds"])) for r in records if r["suggestion_seconds"]]
    every = np.concatenate([r["suggestion_seconds"] for r in records]) if per_run else np.zeros(1)
    curves = {
        "reward": _curve(scored),
        "mean_reward": _curve(running_mean),
        "best_reward": _curve(running_best),
    }
    if best is not None:
        curves["simple_regret"] = _curve(best - running_best)
    return {
        "seeds": sorted(r["seed"] for r in records),
        "at": at,
        "per_seed": per_seed,
        "suggestion_seconds": {
            "mean": float(np.mean(per_run)) if per_run else math.nan,
            "median": float(np.median(every)),
            "max": float(np.max(every)),
        },
        "curves": curves,
    }


def paired_difference(ours: Sequence[float], theirs: Sequence[float]) -> dict[str, Any]:
    """Gives the mean of ours - theirs over seeds (paired: index i is seed i in both), its
    standard error, the two-sided paired t-test's p-value and the verdict at SIGNIFICANCE:
    "ahead" (> 0), "behind" (< 0) or "tied" (not distinguishable from 0)."""
    diff = np.asarray(ours, dtype=float) - np.asarray(theirs, dtype=float)
    n = diff.size
    spread = _mean_se(diff)
    mean, se = spread["mean"], spread["se"]
    if not math.isfinite(se):  # one seed (nan)
        p_value = math.nan
    elif se == 0.0:  # every seed the same difference: exact, unless that difference is 0
        p_value = 1.0 if mean == 0.0 else 0.0
    else:
        p_value = float(2.0 * scipy.stats.t.sf(abs(mean) / se, df=n - 1))
    # A nan p-value (one seed) is not a distinguishable difference either.
    distinct = bool(p_value < SIGNIFICANCE)
    verdict = ("ahead" if mean > 0 else "behind") if distinct else "tied"
    return {"difference": mean, "se": se, "p_value": p_value, "seeds": n, "verdict": verdict}


def merit_standing(peers: dict[str, Any]) -> dict[str, Any]:
    """Gives, per budget and measure, whether Merit's mean over seeds is at least as good as the
    best other peer's and, where both summaries hold per-seed values of the same seeds, the
    paired difference (see paired_difference; None otherwise: a summary carried from before
    per-seed values were kept)."""
    if "merit" not in peers:
        return {}
    standing: dict[str, Any] = {}
    for budget, merit in peers["merit"]["at"].items():
        for measure in ("mean_reward", "best_reward"):
            others = {
                name: s["at"][budget][measure]["mean"]
                for name, s in peers.items()
                if not name.startswith("merit") and budget in s["at"]
            }
            if not others:
                continue
            rival = max(others, key=lambda n: others[n])
            ours = merit[measure]["mean"]
            paired = None
            mine, theirs = peers["merit"].get("per_seed"), peers[rival].get("per_seed")
            if mine and theirs and peers["merit"]["seeds"] == peers[rival]["seeds"]:
                paired = paired_difference(mine[budget][measure], theirs[budget][measure])
            standing[f"{measure}@{budget}"] = {
                "merit": ours,
                "best_peer": rival,
                "best_peer_value": others[rival],
                "merit_at_least_as_good": bool(ours >= others[rival]),
                "paired": paired,
            }
    return standing


def _standing_table(summary: dict[str, Any]) -> str:
    """Gives the README's second table: per problem and measure, Merit minus the best other
    peer, paired over seeds, with the verdict."""
    lines = [
        "| problem | measure | best other peer | Merit − peer (paired) | p | verdict |",
        "|---|---|---|---|---|---|",
    ]
    for problem, result in summary["problems"].items():
        for key, entry in result.get("merit_standing", {}).items():
            paired = entry["paired"]
            if paired is None:
                cells = [f"{entry['merit'] - entry['best_peer_value']:+.3g} (means)", "", "n/a"]
            else:
                cells = [
                    f"{paired['difference']:+.3g} ± {paired['se']:.2g}",
                    f"{paired['p_value']:.2g}",
                    paired["verdict"],
                ]
            lines.append("| " + " | ".join([problem, key, entry["best_peer"], *cells]) + " |")
    return "\n".join(lines)


def _table(summary: dict[str, Any], trials: int) -> str:
    """Gives the README's markdown table: per problem and peer, the measures at each budget."""
    budgets = [str(b) for b in sorted({b for b in BUDGETS if b <= trials} | {trials})]
    head = (
        ["problem", "peer", "seeds"]
        + [f"mean@{b}" for b in budgets]
        + [f"best@{b}" for b in budgets]
        + ["s/suggestion"]
    )
    lines = ["| " + " | ".join(head) + " |", "|" + "---|" * len(head)]
    for problem, result in summary["problems"].items():
        peers = result["peers"]
        for name, s in peers.items():
            cells = [problem, name, str(len(s["seeds"]))]
            for measure in ("mean_reward", "best_reward"):
                for b in budgets:
                    if b not in s["at"]:
                        cells.append("")
                        continue
                    v = s["at"][b][measure]
                    top = max(p["at"][b][measure]["mean"] for p in peers.values() if b in p["at"])
                    text = f"{v['mean']:.3g} ± {v['se']:.2g}"
                    cells.append(f"**{text}**" if v["mean"] >= top else text)
            cells.append(f"{s['suggestion_seconds']['mean']:.3g}")
            lines.append("| " + " | ".join(cells) + " |")
    return "\n".join(lines)


def plot_problem(problem: str, result: dict[str, Any], path: Path) -> Path:
    """Gives the path of the figure: reward, mean reward so far and best so far against trial."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, axes = plt.subplots(1, 3, figsize=(15, 4.2))
    known = result["best"] is not None
    titles = {
        "reward": "reward of trial t",
        "mean_reward": "mean reward over trials 1..t (paper's measure)",
        # Near the optimum the best reward's differences vanish on a linear scale; the regret
        # on a log scale shows them.
        "simple_regret" if known else "best_reward": (
            "simple regret: optimum - best found in 1..t (log)"
            if known
            else "best reward found in trials 1..t"
        ),
    }
    for ax, (key, title) in zip(axes, titles.items(), strict=True):
        for name, s in result["peers"].items():
            mean = np.array(s["curves"][key]["mean"])
            se = np.array(s["curves"][key]["se"])
            t = np.arange(1, mean.size + 1)
            colour = COLOURS.get(name)
            width = 2.2 if name == "merit" else 1.2
            ax.plot(t, mean, color=colour, lw=width, label=f"{name} ({len(s['seeds'])} seeds)")
            ax.fill_between(t, mean - se, mean + se, color=colour, alpha=0.15, lw=0)
        ax.axvline(result["n_initial"] + 0.5, color="0.6", ls=":", lw=1)
        if key == "simple_regret":
            ax.set_yscale("log")
        elif known:
            ax.axhline(result["best"], color="magenta", ls="--", lw=1)
        ax.set_title(title, fontsize=10)
        ax.set_xlabel("trial")
        ax.grid(alpha=0.3)
    axes[0].set_ylabel("reward (higher is better)")
    axes[2].legend(fontsize=8, loc="lower right")
    optimum = "; dashed: optimum" if known else ""
    fig.suptitle(
        f"{problem}: {result['description']} — mean ± s.e. over seeds; dotted: end of the "
        f"{result['n_initial']} shared initial points{optimum}",
        fontsize=10,
    )
    return save_figure(fig, path, dpi=110)


def _available(problems: Sequence[str], peers: Sequence[str]) -> tuple[list[str], list[str]]:
    """Gives the problems and peers that can run here, saying why each missing one cannot."""
    ok_problems = []
    for name in problems:
        try:
            PROBLEMS[name].make(0)
        except ImportError as error:
            say(f"problem {name} left out: {error} (its module is not written yet)")
            continue
        ok_problems.append(name)
    ok_peers = []
    for name in peers:
        try:
            make_peer(name, np.array([[0.0, 1.0]]), 0, np.array([[0.5]]))
        except ImportError as error:
            say(f"peer {name} left out: {error} (install the `peers` extra, or wait for it)")
            continue
        ok_peers.append(name)
    return ok_problems, ok_peers


def run_all(specs: list[RunSpec], jobs: int) -> None:
    """Runs every spec whose checkpoint is missing, in a pool of `jobs` processes, with progress."""
    from tqdm import tqdm

    todo = [s for s in specs if _load_checkpoint(s) is None]
    say(f"{len(specs) - len(todo)} of {len(specs)} runs found in checkpoints; running {len(todo)}")
    if not todo:
        return
    # One BLAS/torch thread per process: the pool is the parallelism, and the machine is shared.
    for var in ("OMP_NUM_THREADS", "OPENBLAS_NUM_THREADS", "MKL_NUM_THREADS"):
        os.environ.setdefault(var, "1")
    with (
        ProcessPoolExecutor(max_workers=jobs, mp_context=get_context("spawn")) as pool,
        tqdm(total=len(todo), desc="peers runs", unit="run") as bar,
    ):
        futures = {pool.submit(run_one, spec): spec for spec in todo}
        for future in as_completed(futures):
            spec = futures[future]
            record = future.result()
            if record["error"] is not None:
                bar.write(f"{spec.problem}/{spec.peer}/seed {spec.seed} failed: {record['error']}")
            bar.set_postfix_str(f"{spec.problem}/{spec.peer}/seed {spec.seed}")
            bar.update()


def collect(out: Path, problems: list[str], peers: list[str], seeds: int, trials: int) -> dict:
    """Gives the summary of every finished checkpoint of the requested grid.

    A (problem, peer) without any checkpoint keeps its summary from the OUT/peers.json there is
    when that summary was made by the same version of the peer, on the same seeds and trials
    (see _carried); the problem lists it under "carried_over".
    """
    summary: dict[str, Any] = {"problems": {}}
    previous = _previous(out)
    for problem in problems:
        instance = PROBLEMS[problem].make(0)
        result: dict[str, Any] = {
            "description": PROBLEMS[problem].description,
            "dim": PROBLEMS[problem].dim,
            "noise": PROBLEMS[problem].noise,
            "n_initial": len(instance.initial_points),
            "best": instance.best,
            "normaliser": {"worst": instance.worst, "top": instance.top},
            "peers": {},
            "failed": [],
        }
        for peer in peers:
            records = []
            for seed in range(seeds):
                spec = RunSpec(
                    problem, peer, seed, trials, checkpoint_path(out, problem, peer, seed)
                )
                record = _load_checkpoint(spec)
                if record is not None:
                    records.append(record)
                elif spec.checkpoint.exists():
                    result["failed"].append({"peer": peer, "seed": seed})
            if records:
                result["peers"][peer] = summarise(records, trials)
            elif (kept := _carried(previous, problem, peer, seeds, trials)) is not None:
                result["peers"][peer] = kept
                result.setdefault("carried_over", []).append(peer)
        result["merit_standing"] = merit_standing(result["peers"])
        summary["problems"][problem] = result
    return summary


def _carried(
    previous: dict[str, Any] | None, problem: str, peer: str, seeds: int, trials: int
) -> dict[str, Any] | None:
    """Gives the summary of (problem, peer) in an earlier peers.json if it still stands: made
    by the peer's current version, over the same seeds and trials, on the problem as it is
    defined now (same initial design size and normaliser). Its checkpoints may be gone (a new
    checkout), but rerunning would give the same trials, every run being seeded, on a machine
    whose CPU and BLAS kernels are those it was made on (`made_on`); on another, a GP peer's
    runs take other paths, which `main` says (see machine)."""
    if previous is None:
        return None
    settings = previous.get("settings", {})
    if settings.get("seeds") != seeds or settings.get("trials") != trials:
        return None
    if previous.get("peer_versions", {}).get(peer) != peer_version(peer):
        return None
    old = previous.get("problems", {}).get(problem)
    if old is None or peer not in old.get("peers", {}):
        return None
    instance = PROBLEMS[problem].make(0)
    if old.get("n_initial") != len(instance.initial_points) or old.get("normaliser") != {
        "worst": instance.worst,
        "top": instance.top,
    }:
        return None
    kept: dict[str, Any] = old["peers"][peer]
    if kept.get("seeds") != list(range(seeds)):
        return None
    made_at = kept.get("carried_from") or previous.get("environment", {}).get("commit", "unknown")
    made_on = kept.get("made_on") or machine(previous.get("environment", {}))
    return {**kept, "carried_from": made_at, "made_on": made_on}


def _other_machines(summary: dict[str, Any]) -> list[str]:
    """Gives "problem/peer (cpu; blas)" for each carried summary made on another machine than
    this run's (a known field that differs; an unknown one is not taken as a difference)."""
    found = []
    for problem, result in summary["problems"].items():
        for peer in result.get("carried_over", []):
            there = machine(result["peers"][peer].get("made_on", {}))
            if other_machine(there, summary["environment"]):
                found.append(f"{problem}/{peer} ({there['cpu']}; {there['blas']})")
    return found


def _previous(out: Path) -> dict[str, Any] | None:
    """Gives the earlier OUT/peers.json, or None."""
    path = out / "peers.json"
    return json.loads(path.read_text()) if path.exists() else None


def _standing(
    out: Path, problems: list[str], peers: list[str], seeds: int, trials: int
) -> set[tuple[str, str]]:
    """Gives the (problem, peer) pairs whose runs need not be made: none of their runs has a
    checkpoint and the earlier OUT/peers.json holds a summary of them that still stands."""
    previous = _previous(out)
    return {
        (problem, peer)
        for problem in problems
        for peer in peers
        if not any((out / "peers-runs" / problem).glob(f"{peer}-seed*.json"))
        and _carried(previous, problem, peer, seeds, trials) is not None
    }


def _code_state() -> dict[str, str]:
    """Gives the git commit the benchmark ran at and whether Merit's source differed from it."""
    root = Path(__file__).resolve().parent.parent

    def git(*args: str) -> str:
        done = subprocess.run(["git", *args], cwd=root, capture_output=True, text=True)
        return done.stdout.strip() if done.returncode == 0 else "unknown"

    dirty = git("status", "--porcelain", "--", "app/optimizer")
    return {"commit": git("rev-parse", "HEAD"), "optimizer_uncommitted": str(bool(dirty))}


def _priority(spec: RunSpec) -> float:
    """Gives a run's place in the queue: seed by seed, the slow peers' seeds at a third of the
    pace."""
    # scikit-optimize and bayesian-optimization take 5 to 15 times as long per run as the
    # others (NOTES.md, and seen here: 250 s for skopt on Hartmann-6): if the time runs out,
    # every peer has a few seeds and the fast ones have all of them, rather than all peers
    # stopping at the same seed.
    return spec.seed * (3.0 if spec.peer in SLOW_PEERS else 1.0)


def build_parser() -> argparse.ArgumentParser:
    """Gives the parser of `merit bench peers`."""
    parser = argparse.ArgumentParser(
        prog="merit bench peers",
        description=(
            "Sample efficiency of Merit against Optuna TPE, Optuna GPSampler, scikit-optimize's "
            "GP, bayesian-optimization and random search: every peer gets the same problems, "
            "seeds, initial points and trial budget. Writes OUT/peers.json, one figure "
            "OUT/peers-PROBLEM.png per problem, and a checkpoint per (problem, peer, seed) under "
            "OUT/peers-runs/ so that a stopped run resumes. Prints the README's two tables: the "
            "measures per peer, and Merit against the best other peer, paired over seeds (a "
            "paired t-test at 5 %: ahead, tied or behind)."
        ),
    )
    parser.add_argument(
        "--problems",
        nargs="+",
        choices=list(PROBLEMS),
        default=list(PROBLEMS),
        metavar="NAME",
        help=f"problems to run (default: all of {', '.join(PROBLEMS)})",
    )
    parser.add_argument(
        "--peers",
        nargs="+",
        choices=list(PEERS),
        default=list(PEERS),
        metavar="NAME",
        help=f"peers to run (default: all of {', '.join(PEERS)})",
    )
    parser.add_argument("--seeds", type=int, default=10, help="seeds 0..N-1 (default: %(default)s)")
    parser.add_argument(
        "--trials",
        type=int,
        default=100,
        help="trials per run, the initial points included (default: %(default)s)",
    )
    parser.add_argument("--out", type=Path, default=Path("results"), help="results folder")
    parser.add_argument(
        "--jobs",
        type=int,
        default=2,
        choices=[1, 2],
        help="processes running seeds and peers side by side (default: %(default)s)",
    )
    parser.add_argument(
        "--merit-settings",
        default="",
        metavar="JSON",
        help="run Merit with these settings instead of its defaults, e.g. '{\"kappa\": 1.5}' "
        "(a variant: its runs are kept apart by version; use its own --out)",
    )
    parser.add_argument(
        "--rerun",
        nargs="*",
        choices=list(PEERS),
        default=None,
        metavar="NAME",
        help="run these peers (all of --peers when no name follows) even where the earlier "
        "peers.json holds a summary that still stands, e.g. to have the per-seed values of a "
        "summary carried from before they were kept; checkpoints there are still used",
    )
    parser.add_argument(
        "--summarise-only",
        action="store_true",
        help="run nothing: rebuild peers.json and the figures from the checkpoints there are",
    )
    return parser


def main(argv: list[str]) -> int:
    """Runs the benchmark and gives the process exit code."""
    args = build_parser().parse_args(argv)
    if args.seeds < 1 or args.trials < 1:
        say("--seeds and --trials must be at least 1")
        return 2
    try:
        set_merit_settings(args.merit_settings)  # the defaults unless asked for
    except ValueError as error:
        say(f"--merit-settings is not valid Merit settings: {error}")
        return 2
    peer_version.cache_clear()  # Merit's version names its settings
    problems, peers = _available(args.problems, args.peers)
    if not problems or not peers:
        say("nothing to run: no problem or no peer is available")
        return 1
    for problem in problems:
        n_initial = len(PROBLEMS[problem].make(0).initial_points)
        if n_initial >= args.trials:
            say(f"{problem}: its {n_initial} initial points use the whole budget of {args.trials}")
    specs = sorted(
        (
            RunSpec(
                problem, peer, seed, args.trials, checkpoint_path(args.out, problem, peer, seed)
            )
            for seed in range(args.seeds)
            for problem in problems
            for peer in peers
        ),
        key=_priority,
    )
    say(
        f"peers: problems {problems}, peers {peers}, seeds 0..{args.seeds - 1}, "
        f"{args.trials} trials, {args.jobs} process(es), out {args.out}"
    )
    if not args.summarise_only:
        standing = _standing(args.out, problems, peers, args.seeds, args.trials)
        if args.rerun is not None:
            rerun = set(args.rerun or peers)
            standing = {(problem, peer) for problem, peer in standing if peer not in rerun}
        run_all([s for s in specs if (s.problem, s.peer) not in standing], args.jobs)
    summary = collect(args.out, problems, peers, args.seeds, args.trials)
    summary["settings"] = {
        "command": "merit bench peers " + " ".join(argv),
        "problems": problems,
        "peers": peers,
        "seeds": args.seeds,
        "trials": args.trials,
        "jobs": args.jobs,
        "budgets": [b for b in BUDGETS if b <= args.trials],
        "merit_settings": merit_settings(),
        "scored_by": "noise-free expected reward of each trial's point (PD: observed return)",
        "time_per_suggestion": "wall time of ask + tell, episode excluded, with "
        f"{args.jobs} run(s) side by side on a shared machine",
    }
    summary["environment"] = {**environment(), **_code_state()}
    summary["peer_versions"] = {peer: peer_version(peer) for peer in peers}
    write_json(args.out / "peers.json", summary)
    for problem, result in summary["problems"].items():
        if result["peers"]:
            plot_problem(problem, result, args.out / f"peers-{problem}.png")
    print(_table(summary, args.trials))
    print()
    print(_standing_table(summary))
    carried = sorted({p for r in summary["problems"].values() for p in r.get("carried_over", [])})
    if carried:
        say(
            f"summaries of {', '.join(carried)} kept from the earlier peers.json (no checkpoints "
            "here; same peer versions, seeds and trials): see carried_over per problem"
        )
    elsewhere = _other_machines(summary)
    if elsewhere:
        say(
            f"warning: {len(elsewhere)} carried summaries were made on another machine than "
            f"this run ({summary['environment'].get('cpu')}; {summary['environment'].get('blas')})"
            f": {', '.join(elsewhere)}. A GP method's runs differ between CPUs whose BLAS "
            "kernels differ, so paired verdicts against them mix machines; rerun those peers "
            "here (--rerun NAME) to compare within one machine"
        )
    say(f"wrote {args.out / 'peers.json'} and {len(problems)} figure(s) peers-*.png")
    return 0
