"""`merit bench optuna`: Merit through its Optuna sampler against the native optimizer.

The problems, seeds, shared initial points and noise of `merit bench peers` (see
benchmarks/peers.py), run twice: by ``app.optimizer.Optimizer`` (peer "merit") and by an Optuna
study with ``MeritSampler`` (peer "merit-optuna", app/integrations/optuna.py). The adapter
should give the same quality, so for each problem the paired difference over seeds of the mean
and best reward is reported with a paired t-test (tied is the expected verdict), and the time
per trial of each (ask + tell), the adapter's overhead being the difference.

Writes OUT/optuna.json; the runs (checkpoints, figures, peers.json) go under CACHE as
`merit bench peers` writes them, so a stopped run resumes.
"""

from __future__ import annotations

import argparse
import json
from pathlib import Path
from typing import Any

from benchmarks._common import environment, say, write_json
from benchmarks.peers import main as peers_main
from benchmarks.peers import paired_difference
from benchmarks.problems import PROBLEMS

DEFAULT_OUT = Path("results") / "optuna"
DEFAULT_CACHE = Path(".cache") / "merit-bench" / "optuna"
PAIR = ("merit-optuna", "merit")


def build_parser() -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(
        prog="merit bench optuna",
        description=(
            "Merit through its Optuna sampler (optuna.create_study(sampler=MeritSampler(...))) "
            "against the native Optimizer on the problems and seeds of `merit bench peers`: "
            "the paired difference of the mean and best reward per problem, and the time per "
            "trial of each. Writes OUT/optuna.json."
        ),
    )
    parser.add_argument(
        "--problems", nargs="+", default=list(PROBLEMS), choices=list(PROBLEMS), metavar="NAME"
    )
    parser.add_argument("--seeds", type=int, default=10, help="seeds 0..N-1 (default: 10)")
    parser.add_argument("--trials", type=int, default=100, help="trials per run (default: 100)")
    parser.add_argument("--out", type=Path, default=DEFAULT_OUT, help="folder of optuna.json")
    parser.add_argument(
        "--cache", type=Path, default=DEFAULT_CACHE, help="folder of the runs (resumable)"
    )
    parser.add_argument("--jobs", type=int, choices=[1, 2], default=2)
    return parser


def compare(peers_json: dict[str, Any], trials: int) -> dict[str, Any]:
    """Gives, per problem, the paired difference (Optuna adapter − native) of the mean and best
    reward at the last budget, and each one's mean time per trial."""
    rows: dict[str, Any] = {}
    budget = str(trials)
    for problem, entry in peers_json["problems"].items():
        peers = entry["peers"]
        if not all(p in peers for p in PAIR):
            continue
        adapter, native = peers[PAIR[0]], peers[PAIR[1]]
        row: dict[str, Any] = {}
        for measure in ("mean_reward", "best_reward"):
            row[measure] = {
                "native": native["at"][budget][measure]["mean"],
                "optuna": adapter["at"][budget][measure]["mean"],
                "paired": paired_difference(
                    adapter["per_seed"][budget][measure], native["per_seed"][budget][measure]
                ),
            }
        native_s = native["suggestion_seconds"]["mean"]
        adapter_s = adapter["suggestion_seconds"]["mean"]
        row["seconds_per_trial"] = {
            "native": native_s,
            "optuna": adapter_s,
            "overhead": adapter_s - native_s,
        }
        rows[problem] = row
    return rows


def table(rows: dict[str, Any]) -> str:
    lines = [
        "| problem | mean reward: native / via Optuna (p) | best: native / via Optuna (p) "
        "| s per trial: native / via Optuna |",
        "|---|---|---|---|",
    ]
    for problem, row in rows.items():
        cells = []
        for measure in ("mean_reward", "best_reward"):
            m = row[measure]
            cells.append(
                f"{m['native']:.4g} / {m['optuna']:.4g} ({m['paired']['p_value']:.2g}, "
                f"{m['paired']['verdict']})"
            )
        t = row["seconds_per_trial"]
        cells.append(f"{t['native']:.3g} / {t['optuna']:.3g}")
        lines.append(f"| {problem} | " + " | ".join(cells) + " |")
    return "\n".join(lines)


def main(argv: list[str]) -> int:
    args = build_parser().parse_args(argv)
    forwarded = [
        "--problems", *args.problems,
        "--peers", *PAIR,
        "--seeds", str(args.seeds),
        "--trials", str(args.trials),
        "--out", str(args.cache),
        "--jobs", str(args.jobs),
    ]  # fmt: skip
    status = peers_main(forwarded)
    path = args.cache / "peers.json"
    if status != 0 or not path.exists():
        say("merit bench optuna: the runs did not complete")
        return status or 1
    rows = compare(json.loads(path.read_text()), args.trials)
    result = {
        "benchmark": "optuna",
        "command": "merit bench optuna " + " ".join(argv),
        "settings": {"problems": args.problems, "seeds": args.seeds, "trials": args.trials},
        "environment": environment(),
        "problems": rows,
    }
    write_json(args.out / "optuna.json", result)
    print(table(rows))
    say(f"wrote {args.out / 'optuna.json'}")
    return 0
