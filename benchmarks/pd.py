"""`merit bench pd`: the paper's Sec. III-B and its Fig. 3 on the MuJoCo PD-gain task.

Three runs (by default) of the `pd` task: 30 clustered initial configurations, then 100 episodes
of Merit's mode search with the task's settings (σa² = 0.5), in-process, no server. Writes
results/pd.json (every return, suggestion and setting) and results/pd.png (mean return per
episode ± 1 std over runs, the best initial return marked). The paper's goal: the final returns
about twice the best initial one (0.393 → about 0.8); here, the mean return over the last 20
episodes against twice the best initial return.

Seeds: run r draws its initial points from rng([seed, r, 1]), the optimizer from
rng([seed, r, 2]) and the episodes' noise from rng([seed, r, 3]).
"""

from __future__ import annotations

import argparse
import sys
from collections.abc import Sequence
from pathlib import Path
from typing import Any

import numpy as np

from benchmarks._common import save_figure, write_json
from benchmarks._robot import Run, mean_std, robot_parser, run_and_record
from sim_worker.tasks.pd import PDTask

PAPER = {"best_initial": [0.393, 0.367, 0.379], "final": 0.8}
LAST = 20


def _parser() -> argparse.ArgumentParser:
    parser = robot_parser(
        "pd",
        "The paper's PD-gain tuning (Sec. III-B, Fig. 3) on the MuJoCo 4-DoF arm.",
        runs=3,
        count_flag="--episodes",
        count=100,
        count_help="episodes after the 30 initial ones",
    )
    parser.add_argument(
        "--log-gains",
        action="store_true",
        help="the variant whose gains are searched on a log scale over their top three decades "
        "(writes pd-log.json and pd-log.png)",
    )
    parser.add_argument(
        "--landscape",
        type=int,
        default=0,
        metavar="N",
        help="instead: the returns of N uniformly random gains and of the initial sets of each "
        "run, to see how much of the gain box is poor (writes pd.landscape.json)",
    )
    return parser


def landscape(task: PDTask, samples: int, runs: int, seed: int) -> dict[str, Any]:
    """Give quantiles of the return over random gains and the best return of each initial set."""
    from benchmarks._common import stream
    from benchmarks._robot import INITIAL_KEY

    rng = stream(seed, 9001)
    low = np.array([p["low"] for p in task.parameters])
    high = np.array([p["high"] for p in task.parameters])
    rewards = [
        task.run_episode(
            task.as_params(low + rng.uniform(size=len(low)) * (high - low)), rng
        ).reward
        for _ in range(samples)
    ]
    best_initial = [
        max(
            task.run_episode(p, rng).reward
            for p in task.initial_points(stream(seed, r, INITIAL_KEY))
        )
        for r in range(runs)
    ]
    levels = [0.1, 0.25, 0.5, 0.75, 0.9, 0.99, 1.0]
    return {
        "samples": samples,
        "seed": seed,
        "quantiles": dict(
            zip([str(q) for q in levels], np.quantile(rewards, levels).tolist(), strict=True)
        ),
        "share_above_0.3": float(np.mean(np.array(rewards) > 0.3)),
        "best_initial_per_run": best_initial,
    }


def summarise(runs: list[Run]) -> dict[str, Any]:
    """Give, per run and averaged, the best initial return and the last episodes' mean."""
    per_run = []
    for r in runs:
        rewards = np.array(r.rewards)
        best_initial = float(rewards[: r.n_initial].max())
        last = float(rewards[-LAST:].mean())
        per_run.append(
            {
                "run": r.run,
                "best_initial": best_initial,
                f"mean_last_{LAST}": last,
                "best": float(rewards.max()),
                "ratio": last / best_initial if best_initial > 0 else float("inf"),
                "goal_met": last >= 2.0 * best_initial,
                "seconds_optimizer": r.seconds_optimizer,
                "seconds_episodes": r.seconds_episodes,
            }
        )
    return {
        "runs": per_run,
        "best_initial_mean": float(np.mean([p["best_initial"] for p in per_run])),
        f"mean_last_{LAST}": float(np.mean([p[f"mean_last_{LAST}"] for p in per_run])),
        "goal": f"mean return over the last {LAST} episodes >= 2 x best initial return",
        "goal_met_all_runs": all(bool(p["goal_met"]) for p in per_run),
    }


def plot(runs: list[Run], path: Path) -> Path:
    """Give the path of Fig. 3: mean return per episode ± 1 std over runs, best initial marked."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    n0 = runs[0].n_initial
    mean, std = mean_std([r.rewards[n0:] for r in runs])
    episodes = np.arange(1, len(mean) + 1)
    best_initial = float(np.mean([max(r.rewards[:n0]) for r in runs]))
    fig, ax = plt.subplots(figsize=(7, 4))
    ax.errorbar(episodes, mean, yerr=std, fmt="-", color="black", ecolor="0.7", lw=1.2)
    ax.axhline(best_initial, color="tab:red", ls="--", label=f"best initial ({best_initial:.3f})")
    ax.axhline(2 * best_initial, color="tab:red", ls=":", label="twice the best initial")
    ax.set(xlabel="episode (after the 30 initial ones)", ylabel="return", ylim=(0, 1))
    ax.set_title(f"PD gains, {len(runs)} runs: mean return ± 1 std (cf. paper Fig. 3)")
    ax.legend(loc="lower right")
    return save_figure(fig, path)


def main(argv: Sequence[str] | None = None) -> int:
    """Run the benchmark, print its table, write results/pd.json and pd.png; give 0."""
    args = _parser().parse_args(list(argv) if argv is not None else None)
    task = PDTask(log_gains=args.log_gains)
    if args.landscape > 0:
        result = landscape(task, args.landscape, args.runs, args.seed)
        path = write_json(Path(args.out) / "pd.landscape.json", result)
        print(f"pd landscape, {args.landscape} random gains, seed {args.seed}:")
        print(
            "  return quantiles "
            + ", ".join(f"{k}: {v:.3f}" for k, v in result["quantiles"].items())
        )
        print(f"  share above 0.3: {result['share_above_0.3']:.1%}")
        print(
            f"  best initial return per run: {np.round(result['best_initial_per_run'], 3).tolist()}"
        )
        print(f"wrote {path}")
        return 0
    settings = {
        "runs": args.runs,
        "episodes": args.episodes,
        "seed": args.seed,
        "initial": 30,
        "optimizer": task.settings,
        "jobs": args.jobs,
    }
    summary = run_and_record(task, args, argv, args.episodes, settings, summarise, plot, PAPER)
    print(
        f"{task.name}: {args.runs} runs x ({settings['initial']} initial + {args.episodes}) "
        f"episodes, seed {args.seed}, settings {task.settings}"
    )
    print(f"{'run':>3} {'best initial':>12} {'last-20 mean':>12} {'ratio':>6} {'best':>6} goal")
    for p in summary["runs"]:
        print(
            f"{p['run']:>3} {p['best_initial']:>12.3f} {p[f'mean_last_{LAST}']:>12.3f} "
            f"{p['ratio']:>6.2f} {p['best']:>6.3f} {'met' if p['goal_met'] else 'MISSED'}"
        )
    print(f"paper: best initial {PAPER['best_initial']}, final about {PAPER['final']}")
    out = Path(args.out)
    print(f"wrote {out / f'{task.name}.json'} and {out / f'{task.name}.png'}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
