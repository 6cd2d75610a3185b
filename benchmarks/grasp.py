"""`merit bench grasp`: the paper's Sec. III-C and its Fig. 4 on the MuJoCo grasp task.

Five runs (by default) of the `grasp` task: the 25 demonstrated grasps (handle, blade edge,
orthogonal to the blade) executed first, the kernel widths fitted on them (the "grasp"
preset), then 55 trials of Merit's mode search, in-process, no server. Writes
results/grasp.json and results/grasp.png (Fig. 4: A the return per trial with the merit of a
point at infinity, B the shift between successive grasps in width units, C the share of the
merit from the confidence term with the 50 % line; mean ± 2 std over runs). The paper's goal:
a success rate of 76.4 % and a mean return of 0.701 over the 55 trials, and the exploration
share falling.

Seeds: run r draws its demonstrations from rng([seed, r, 1]), the optimizer from
rng([seed, r, 2]) and the episodes' noise (pose estimate, placement) from rng([seed, r, 3]).
"""

from __future__ import annotations

import argparse
import sys
from collections import Counter
from collections.abc import Sequence
from pathlib import Path
from typing import Any

import numpy as np

from benchmarks._common import save_figure
from benchmarks._robot import Run, mean_std, robot_parser, run_and_record
from sim_worker.tasks.grasp import GraspTask, grasp_region

PAPER = {"success_rate": 0.764, "mean_return": 0.701, "trials": 55, "runs": 5}
THIRD = 18  # trials compared at the start and the end for the exploration trend


def _parser() -> argparse.ArgumentParser:
    return robot_parser(
        "grasp",
        "The paper's grasp learning (Sec. III-C, Fig. 4) on the MuJoCo paddle task.",
        runs=5,
        count_flag="--trials",
        count=55,
        count_help="trials after the 25 demonstrations",
    )


def summarise(runs: list[Run]) -> dict[str, Any]:
    """Give the success rate, the mean return and the exploration trend over the trials."""
    n0 = runs[0].n_initial
    rewards = np.array([r.rewards[n0:] for r in runs])  # (runs, trials)
    shares = np.array([r.confidence_shares[n0:] for r in runs], dtype=float)
    successes = np.array([[bool(i["success"]) for i in r.infos[n0:]] for r in runs])
    demo_rewards = np.array([r.rewards[:n0] for r in runs])
    regions: dict[str, dict[str, int]] = {}
    for r in runs:
        for params, info in zip(r.params[n0:], r.infos[n0:], strict=True):
            counts = regions.setdefault(grasp_region(params), {"trials": 0, "successes": 0})
            counts["trials"] += 1
            counts["successes"] += int(bool(info["success"]))
    reasons = Counter(str(i["reason"]) for r in runs for i in r.infos[n0:] if not i["success"])
    early = float(np.nanmean(shares[:, :THIRD]))
    late = float(np.nanmean(shares[:, -THIRD:]))
    success_rate = float(successes.mean())
    mean_return = float(rewards.mean())
    return {
        "success_rate": success_rate,
        "mean_return": mean_return,
        "per_run": [
            {
                "run": r.run,
                "success_rate": float(s.mean()),
                "mean_return": float(w.mean()),
                "best": float(w.max()),
                "demonstrations_success_rate": float(np.mean(d > 0)),
                "demonstrations_mean_return": float(d.mean()),
                "seconds_optimizer": r.seconds_optimizer,
                "seconds_episodes": r.seconds_episodes,
            }
            for r, s, w, d in zip(runs, successes, rewards, demo_rewards, strict=True)
        ],
        "confidence_share_first": early,
        "confidence_share_last": late,
        "exploration_falls": late < early,
        "failure_reasons": dict(reasons.most_common()),
        "regions": regions,
        "goal": "success rate >= 0.764 and mean return >= 0.701 over the trials; "
        "the confidence share falling",
        "goal_met": success_rate >= PAPER["success_rate"]
        and mean_return >= PAPER["mean_return"]
        and late < early,
    }


def plot(runs: list[Run], path: Path) -> Path:
    """Give the path of Fig. 4 A-C: mean ± 2 std over runs, trial by trial."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    n0 = runs[0].n_initial
    trials = np.arange(1, len(runs[0].rewards) - n0 + 1)
    panels = [
        ("A  return", [r.rewards[n0:] for r in runs], (0.0, 1.05)),
        ("B  shift between successive grasps (width units)", [r.shifts[n0:] for r in runs], None),
        (
            "C  share of the merit from the confidence term (%)",
            [[100 * v for v in r.confidence_shares[n0:]] for r in runs],
            (0.0, 105.0),
        ),
    ]
    fig, axes = plt.subplots(3, 1, figsize=(7, 9), sharex=True)
    for ax, (title, rows, ylim) in zip(axes, panels, strict=True):
        mean, std = mean_std(rows)
        ax.errorbar(trials, mean, yerr=2 * std, fmt="-", color="black", ecolor="0.75", lw=1.2)
        ax.set_title(title, loc="left", fontsize=10)
        if ylim is not None:
            ax.set_ylim(*ylim)
    at_infinity, _ = mean_std([r.merit_at_infinity[n0:] for r in runs])
    axes[0].plot(trials, at_infinity, color="tab:blue", lw=1, label="merit of a point at infinity")
    axes[0].legend(loc="lower right", fontsize=8)
    axes[2].axhline(50.0, color="tab:blue", lw=1)
    axes[2].set_xlabel("trial (after the 25 demonstrations)")
    fig.suptitle(f"Grasping a paddle, {len(runs)} runs, mean ± 2 std (cf. paper Fig. 4)")
    return save_figure(fig, path)


def main(argv: Sequence[str] | None = None) -> int:
    """Run the benchmark, print its table, write results/grasp.json and grasp.png; give 0."""
    args = _parser().parse_args(list(argv) if argv is not None else None)
    task = GraspTask()
    settings = {
        "runs": args.runs,
        "trials": args.trials,
        "seed": args.seed,
        "demonstrations": 25,
        "optimizer": task.settings,
        "jobs": args.jobs,
    }
    summary = run_and_record(task, args, argv, args.trials, settings, summarise, plot, PAPER)
    print(
        f"grasp: {args.runs} runs x (25 demonstrations + {args.trials}) trials, "
        f"seed {args.seed}, settings {task.settings}"
    )
    print(f"{'run':>3} {'success':>8} {'mean return':>11} {'best':>6}")
    for p in summary["per_run"]:
        print(
            f"{p['run']:>3} {p['success_rate']:>8.1%} {p['mean_return']:>11.3f} {p['best']:>6.3f}"
        )
    print(
        f"all {summary['success_rate']:>8.1%} {summary['mean_return']:>11.3f}   "
        f"(paper: {PAPER['success_rate']:.1%}, {PAPER['mean_return']:.3f})"
    )
    print(
        f"confidence share: first {THIRD} trials {summary['confidence_share_first']:.1%}, "
        f"last {THIRD} {summary['confidence_share_last']:.1%}; goal "
        f"{'met' if summary['goal_met'] else 'MISSED'}"
    )
    print(
        "trials by region (successes/trials): "
        + ", ".join(f"{k} {v['successes']}/{v['trials']}" for k, v in summary["regions"].items())
    )
    out = Path(args.out)
    print(f"wrote {out / 'grasp.json'} and {out / 'grasp.png'}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
