"""`merit bench hetero`: tasks whose outcome spreads unevenly over the box (setting
``noise_model``).

Two synthetic families, ``hetero1d`` and ``hetero4d``, where the optimum of the mean sits next
to a region of high noise, and the grasp task, whose outcome is already noisy near the edges:

- instance s of a family: the mean f(x) = exp(-½ ‖x - c‖² / w²) + b exp(-½ ‖x - c'‖² / w'²),
  the optimum c drawn in the inner box, and a second, lower hill c' (height b = 0.7) inside a
  half-space of high noise that begins 0.1 box lengths from c: σ(x) = 0.02 + 0.4 s(x), s a
  logistic step across the half-space's border. A noisy trial there often beats the optimum's
  mean of 1 by luck; a homoscedastic model either believes it or blurs the optimum.
- the reward of a trial is f(x) + σ(x) ε, ε standard normal drawn from rng([seed, problem,
  trial]): every method gets the same ε at its t-th trial (paired).
- the expected reward of a trial is f(x), known: each run's score is the mean of f over its
  trials after the shared initial points, and f at its recommendation (Merit's
  `Optimizer.recommend`, HEBO's best observed point, its own recommendation).

The methods: Merit's defaults (``merit``), Merit with ``noise_model: "heteroscedastic"``
(``merit-hetero``), and HEBO (``hebo``, Cowen-Rivers et al. 2022), all from the same initial
points. HEBO is not a dependency of Merit (its wheel pins numpy < 1.25): ``--hebo-path`` names a
folder it was installed into with ``pip install --no-deps --target``. Runs are checkpointed
under ``--cache``, so a rerun with more seeds or methods computes only what is missing.

``--grasp`` also runs `merit bench grasp`'s protocol (runs × (25 demonstrations + trials)) with
the grasp preset and with it plus ``noise_model: "heteroscedastic"``, and measures the grasp
task's repeat-episode spread: each demonstration of run 0 executed ``--repeats`` times.

Writes results/hetero.json; prints the tables with the seeds and settings.
"""

from __future__ import annotations

import argparse
import json
import sys
import time
from collections.abc import Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from benchmarks._common import environment, git_revision, say, stream, write_json
from benchmarks.peers import paired_difference

METHODS = ("merit", "merit-hetero", "hebo")
HETERO = {"noise_model": "heteroscedastic"}
_DEFAULT_CACHE = Path(".cache/merit-bench/hetero")
# σ(x) = LOW_NOISE + HIGH_NOISE s(x): the noise floor and the step's height.
LOW_NOISE = 0.02
HIGH_NOISE = 0.4
BORDER = 0.1  # the noisy half-space begins this far (box lengths) from the optimum
SECOND_HILL = 0.7  # the noisy region's hill, relative to the optimum's mean of 1


@dataclass(frozen=True)
class Problem:
    """One instance of a family: its mean, its noise level and its initial design."""

    name: str
    dim: int
    optimum: np.ndarray  # (d,) c
    hill: np.ndarray  # (d,) c', inside the noisy half-space
    normal: np.ndarray  # (d,) the unit normal of the half-space, pointing into it
    width: float
    hill_width: float
    initial: np.ndarray  # (n0, d)

    def mean(self, X: np.ndarray) -> np.ndarray:
        """Gives the expected reward f (n,) at points X (n, d) of the unit box."""
        X = np.atleast_2d(X)
        near = np.exp(-0.5 * np.sum((X - self.optimum) ** 2, axis=1) / self.width**2)
        far = np.exp(-0.5 * np.sum((X - self.hill) ** 2, axis=1) / self.hill_width**2)
        return near + SECOND_HILL * far

    def noise(self, X: np.ndarray) -> np.ndarray:
        """Gives σ (n,) at points X (n, d): low, and high past the half-space's border."""
        X = np.atleast_2d(X)
        inside = (X - self.optimum) @ self.normal - BORDER
        return LOW_NOISE + HIGH_NOISE / (1.0 + np.exp(-inside / 0.02))


def make_problem(family: str, seed: int) -> Problem:
    """Gives instance `seed` of the family "hetero1d" or "hetero4d"."""
    dim = {"hetero1d": 1, "hetero4d": 4}[family]
    rng = stream(seed, dim, 0)
    optimum = rng.uniform(0.3, 0.7, dim)
    normal = rng.standard_normal(dim)
    normal /= np.linalg.norm(normal)
    width = 0.05 if dim == 1 else 0.2
    hill_width = 0.08 if dim == 1 else 0.25
    # The second hill sits in the noisy half-space, 0.25 (1-D) or 0.35 box lengths from c.
    hill = np.clip(optimum + (0.25 if dim == 1 else 0.35) * normal, 0.0, 1.0)
    n0 = 4 if dim == 1 else 10
    initial = stream(seed, dim, 1).random((n0, dim))
    return Problem(family, dim, optimum, hill, normal, width, hill_width, initial)


def reward(problem: Problem, x: np.ndarray, seed: int, trial: int) -> float:
    """Gives the noisy reward of the trial-th trial at x: f(x) + σ(x) ε (paired ε)."""
    eps = float(stream(seed, problem.dim, 2, trial).standard_normal())
    return float(problem.mean(x)[0] + problem.noise(x)[0] * eps)


class _Merit:
    def __init__(self, problem: Problem, seed: int, settings: dict[str, Any]) -> None:
        from app.optimizer import Optimizer

        bounds = [(0.0, 1.0)] * problem.dim
        self.opt = Optimizer(bounds, seed=seed, initial_points=problem.initial, settings=settings)

    def ask(self) -> np.ndarray:
        return np.asarray(self.opt.ask(), dtype=float)

    def tell(self, x: np.ndarray, value: float) -> None:
        self.opt.tell(x, value)

    def recommend(self) -> np.ndarray:
        return np.asarray(self.opt.recommend().x, dtype=float)


class _Hebo:
    """HEBO through its suggest/observe API; it minimises, so it observes -reward."""

    def __init__(self, problem: Problem, seed: int) -> None:
        import pandas as pd
        import torch
        from hebo.design_space.design_space import DesignSpace
        from hebo.optimizers.hebo import HEBO

        torch.set_num_threads(1)
        torch.manual_seed(seed)
        np.random.seed(seed)  # HEBO draws from numpy's and torch's global generators
        self._pd = pd
        self._names = [f"x{i}" for i in range(problem.dim)]
        space = DesignSpace().parse(
            [{"name": n, "type": "num", "lb": 0.0, "ub": 1.0} for n in self._names]
        )
        self.opt = HEBO(space, rand_sample=len(problem.initial), scramble_seed=seed)
        self._initial = [np.asarray(p, dtype=float) for p in problem.initial]

    def ask(self) -> np.ndarray:
        if self._initial:
            return self._initial.pop(0)
        frame = self.opt.suggest(n_suggestions=1)
        return np.array([float(frame[n].values[0]) for n in self._names])

    def tell(self, x: np.ndarray, value: float) -> None:
        row = self._pd.DataFrame([{n: float(v) for n, v in zip(self._names, x, strict=True)}])
        self.opt.observe(row, np.array([[-value]]))

    def recommend(self) -> np.ndarray:
        best = self.opt.best_x
        return np.array([float(best[n].values[0]) for n in self._names])


def run(method: str, family: str, seed: int, trials: int) -> dict[str, Any]:
    """Gives one run: the expected reward of every trial and of the recommendation."""
    problem = make_problem(family, seed)
    peer: Any
    if method == "hebo":
        peer = _Hebo(problem, seed)
    else:
        peer = _Merit(problem, seed, HETERO if method == "merit-hetero" else {})
    n0 = len(problem.initial)
    expected, told, seconds = [], [], 0.0
    for t in range(n0 + trials):
        started = time.perf_counter()
        x = np.clip(peer.ask(), 0.0, 1.0)
        seconds += time.perf_counter() - started
        value = reward(problem, x, seed, t)
        peer.tell(x, value)
        expected.append(float(problem.mean(x)[0]))
        told.append(value)
    best = peer.recommend()
    return {
        "method": method,
        "family": family,
        "seed": seed,
        "trials": trials,
        "n_initial": n0,
        "expected": expected,
        "told": told,
        "mean_expected": float(np.mean(expected[n0:])),
        "recommended": best.tolist(),
        "recommended_expected": float(problem.mean(best)[0]),
        "mean_at_c": float(problem.mean(problem.optimum)[0]),
        "seconds_asking": seconds,
    }


def cached_run(
    cache: Path, method: str, family: str, seed: int, trials: int, compute: bool = True
) -> dict[str, Any] | None:
    """Gives `run`, read from the cache when it was computed before with the same code (None
    when it was not and ``compute`` is false)."""
    from benchmarks.peer_adapters import peer_version

    version = peer_version("merit") if method.startswith("merit") else _hebo_version()
    path = cache / method / family / f"t{trials}-s{seed}.json"
    if path.exists():
        known = json.loads(path.read_text())
        if known.get("version") == version:
            return dict(known)
    if not compute:
        return None
    result = run(method, family, seed, trials)
    result["version"] = version
    write_json(path, result)
    return result


def _hebo_version() -> str:
    from importlib import metadata

    return "hebo " + metadata.version("HEBO")


def paired(a: Sequence[float], b: Sequence[float]) -> dict[str, float]:
    """Gives the mean of a - b, its standard error and the paired t-test's two-sided p
    (`benchmarks.peers.paired_difference`, as every benchmark's), with the seeds won and lost."""
    test = paired_difference(a, b)
    diff = np.asarray(a, dtype=float) - np.asarray(b, dtype=float)
    return {
        "mean_difference": float(test["difference"]),
        "stderr": float(test["se"]),
        "p": float(test["p_value"]),
        "wins": int(np.sum(diff > 0)),
        "losses": int(np.sum(diff < 0)),
    }


def summarise(runs: list[dict[str, Any]]) -> dict[str, Any]:
    """Gives per family and trial count each method's mean scores over its seeds, and
    merit-hetero's paired comparisons with each other method on the seeds both ran."""
    out: dict[str, Any] = {}
    for family, trials in sorted({(r["family"], r["trials"]) for r in runs}):
        rows: dict[str, dict[int, dict[str, Any]]] = {}
        for r in runs:
            if r["family"] == family and r["trials"] == trials:
                rows.setdefault(r["method"], {})[r["seed"]] = r
        table: dict[str, Any] = {"trials": trials, "methods": {}}
        for m, by_seed in rows.items():
            kept = [by_seed[k] for k in sorted(by_seed)]
            table["methods"][m] = {
                "seeds": sorted(by_seed),
                "mean_expected": float(np.mean([r["mean_expected"] for r in kept])),
                "recommended_expected": float(np.mean([r["recommended_expected"] for r in kept])),
                "seconds_asking": float(np.mean([r["seconds_asking"] for r in kept])),
            }
        for other in (m for m in rows if m != "merit-hetero" and "merit-hetero" in rows):
            common = sorted(set(rows["merit-hetero"]) & set(rows[other]))
            if len(common) < 2:
                continue
            a = [rows["merit-hetero"][k] for k in common]
            b = [rows[other][k] for k in common]
            table[f"merit-hetero vs {other}"] = {
                "seeds": common,
                **{
                    key: paired([r[key] for r in a], [r[key] for r in b])
                    for key in ("mean_expected", "recommended_expected")
                },
            }
        out[f"{family}, {trials} trials"] = table
    return out


def _parser() -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(
        prog="merit bench hetero",
        description="Merit's noise_model on tasks whose noise varies over the box, against "
        "its homoscedastic default and HEBO.",
    )
    parser.add_argument(
        "--families", nargs="*", default=["hetero1d", "hetero4d"], choices=["hetero1d", "hetero4d"]
    )
    parser.add_argument("--methods", nargs="+", default=list(METHODS), choices=METHODS)
    parser.add_argument("--seeds", type=int, default=10)
    parser.add_argument(
        "--trials", type=int, nargs="+", default=[40], help="trials after the initial points"
    )
    parser.add_argument(
        "--hebo-trials",
        type=int,
        nargs="*",
        default=None,
        help="run HEBO only at these trial counts (default: every one)",
    )
    parser.add_argument(
        "--hebo-seeds", type=int, default=None, help="HEBO's seeds, 0 to N - 1 (default: --seeds)"
    )
    parser.add_argument(
        "--hebo-cached",
        action="store_true",
        help="take HEBO's runs from --cache only, leaving out those not there",
    )
    parser.add_argument("--cache", type=Path, default=_DEFAULT_CACHE)
    parser.add_argument("--hebo-path", default="", help="a folder HEBO was installed into")
    parser.add_argument("--grasp", action="store_true", help="also run the grasp comparison")
    parser.add_argument("--grasp-runs", type=int, default=5)
    parser.add_argument("--grasp-trials", type=int, default=55)
    parser.add_argument("--repeats", type=int, default=10, help="episodes per repeated grasp")
    parser.add_argument("--out", default="results")
    return parser


def _print_family(name: str, table: dict[str, Any]) -> None:
    print(f"{name} after the initial points")
    print(
        f"{'method':>14} {'seeds':>6} {'mean E[r] over trials':>22} {'E[r] of recommendation':>23}"
    )
    for m, row in table["methods"].items():
        print(
            f"{m:>14} {len(row['seeds']):>6} {row['mean_expected']:>22.4f} "
            f"{row['recommended_expected']:>23.4f}"
        )
    for key, value in table.items():
        if key.startswith("merit-hetero vs"):
            a, b = value["mean_expected"], value["recommended_expected"]
            print(f"  on seeds {value['seeds']}:")
            print(
                f"  {key}: trials {a['mean_difference']:+.4f} ± {a['stderr']:.4f} (p {a['p']:.3g}, "
                f"{a['wins']}-{a['losses']}); recommendation {b['mean_difference']:+.4f} ± "
                f"{b['stderr']:.4f} (p {b['p']:.3g}, {b['wins']}-{b['losses']})"
            )


def main(argv: Sequence[str] | None = None) -> int:
    """Run the comparison, print its tables and write results/hetero.json; give 0."""
    args = _parser().parse_args(list(argv) if argv is not None else None)
    if args.hebo_path:
        sys.path.insert(0, args.hebo_path)
    runs: list[dict[str, Any]] = []
    for trials in args.trials:
        for family in args.families:
            for method in args.methods:
                seeds = args.seeds
                if method == "hebo":
                    if args.hebo_trials is not None and trials not in args.hebo_trials:
                        continue
                    seeds = args.seeds if args.hebo_seeds is None else args.hebo_seeds
                for seed in range(seeds):
                    compute = not (method == "hebo" and args.hebo_cached)
                    result = cached_run(args.cache, method, family, seed, trials, compute)
                    if result is None:
                        continue
                    say(
                        f"{family} {method} seed {seed}: mean E[r] "
                        f"{result['mean_expected']:.4f}, recommended "
                        f"{result['recommended_expected']:.4f}"
                    )
                    runs.append(result)
    summary = summarise(runs)
    for name, table in summary.items():
        _print_family(name, table)
    data: dict[str, Any] = {
        "benchmark": "hetero",
        "command": "merit bench hetero " + " ".join(argv if argv is not None else sys.argv[1:]),
        "settings": {
            "families": args.families,
            "methods": args.methods,
            "seeds": args.seeds,
            "trials": args.trials,
            "hebo_trials": args.hebo_trials,
            "hebo_seeds": args.hebo_seeds,
            "hebo_cached": args.hebo_cached,
            "merit-hetero": HETERO,
            "noise": {"low": LOW_NOISE, "high": HIGH_NOISE, "border": BORDER},
        },
        "synthetic": summary,
        "environment": environment(),
        "revision": git_revision("app/optimizer", "benchmarks/hetero.py"),
    }
    if args.grasp:
        data["grasp"] = grasp_comparison(
            args.cache, args.grasp_runs, args.grasp_trials, args.repeats
        )
        _print_grasp(data["grasp"])
    path = write_json(Path(args.out) / "hetero.json", data)
    print(f"wrote {path}")
    return 0


def grasp_spread(repeats: int, seed: int = 0) -> dict[str, Any]:
    """Gives the grasp task's repeat-episode spread: each of run 0's 25 demonstrations
    executed ``repeats`` times (episode noise from rng([seed, 0, 9, k])), the standard
    deviation of its returns and its success rate, summarised by region."""
    from benchmarks._robot import INITIAL_KEY
    from sim_worker.tasks.grasp import GraspTask, grasp_region

    task = GraspTask()
    points = task.initial_points(stream(seed, 0, INITIAL_KEY))
    per_point: list[dict[str, Any]] = []
    for k, params in enumerate(points):
        rng = stream(seed, 0, 9, k)
        episodes = [task.run_episode(params, rng) for _ in range(repeats)]
        returns = np.array([e.reward for e in episodes])
        per_point.append(
            {
                "region": grasp_region(params),
                "mean": float(returns.mean()),
                "std": float(returns.std(ddof=1)),
                "success_rate": float(np.mean([bool(e.info["success"]) for e in episodes])),
            }
        )
    regions: dict[str, Any] = {}
    for name in sorted({p["region"] for p in per_point}):
        rows = [p for p in per_point if p["region"] == name]
        regions[name] = {
            "points": len(rows),
            "mean_return": float(np.mean([p["mean"] for p in rows])),
            "mean_std": float(np.mean([p["std"] for p in rows])),
            "largest_std": float(np.max([p["std"] for p in rows])),
            "success_rate": float(np.mean([p["success_rate"] for p in rows])),
        }
    return {"repeats": repeats, "seed": seed, "regions": regions, "points": per_point}


def grasp_comparison(
    cache: Path, runs: int, trials: int, repeats: int, seed: int = 0
) -> dict[str, Any]:
    """Gives `merit bench grasp`'s protocol (runs × (25 demonstrations + trials), the same
    streams) with the grasp preset and with it plus noise_model "heteroscedastic", paired by
    run, and the task's repeat-episode spread (`grasp_spread`); read from the cache when it
    was computed before with the same code."""
    from benchmarks._robot import run_task
    from benchmarks.peer_adapters import peer_version

    path = cache / "grasp" / f"r{runs}-t{trials}-k{repeats}-s{seed}.json"
    if path.exists():
        known = json.loads(path.read_text())
        if known.get("version") == peer_version("merit"):
            return dict(known)
    from sim_worker.tasks.grasp import GraspTask

    class _Hetero(GraspTask):
        @property
        def settings(self) -> dict[str, Any]:
            return {**super().settings, **HETERO}

    out: dict[str, Any] = {"runs": runs, "trials": trials, "seed": seed, "variants": {}}
    for name, task in (
        ("grasp preset", GraspTask()),
        ("grasp preset + heteroscedastic", _Hetero()),
    ):
        success, returns = [], []
        for r in range(runs):
            result = run_task(task, seed, r, trials, progress=False)
            n0 = result.n_initial
            success.append(float(np.mean([bool(i["success"]) for i in result.infos[n0:]])))
            returns.append(float(np.mean(result.rewards[n0:])))
            say(f"grasp {name} run {r}: success {success[-1]:.1%}, mean return {returns[-1]:.3f}")
        out["variants"][name] = {
            "settings": task.settings,
            "success_rate": float(np.mean(success)),
            "mean_return": float(np.mean(returns)),
            "per_run_success_rate": success,
            "per_run_mean_return": returns,
        }
    base, hetero = out["variants"].values()
    if runs >= 2:
        out["paired"] = {
            "success_rate": paired(hetero["per_run_success_rate"], base["per_run_success_rate"]),
            "mean_return": paired(hetero["per_run_mean_return"], base["per_run_mean_return"]),
        }
    out["spread"] = grasp_spread(repeats, seed)
    out["version"] = peer_version("merit")
    write_json(path, out)
    return out


def _print_grasp(grasp: dict[str, Any]) -> None:
    print(
        f"grasp: {grasp['runs']} runs x (25 demonstrations + {grasp['trials']}) trials, "
        f"seed {grasp['seed']}"
    )
    for name, row in grasp["variants"].items():
        print(
            f"  {name:>32}: success {row['success_rate']:.1%}, mean return {row['mean_return']:.3f}"
        )
    spread = grasp["spread"]
    print(f"  repeat-episode spread ({spread['repeats']} episodes per demonstration):")
    for region, row in spread["regions"].items():
        print(
            f"    {region:>12}: {row['points']} points, return {row['mean_return']:.3f}, std "
            f"{row['mean_std']:.3f} (largest {row['largest_std']:.3f}), success "
            f"{row['success_rate']:.0%}"
        )


if __name__ == "__main__":
    sys.exit(main())
