"""`merit bench NAME`: each benchmark's module runs with its own options."""

from __future__ import annotations

import argparse

from app.commands import Subcommands

BENCHMARKS = {
    "latency": "benchmarks.latency",
    "paper-1d": "benchmarks.paper_1d",
    "pd": "benchmarks.pd",
    "grasp": "benchmarks.grasp",
    "service": "benchmarks.service",
    "peers": "benchmarks.peers",
    "fuzz": "benchmarks.fuzz",
    "replay": "benchmarks.replay",
    "gym": "benchmarks.gym",
    "bbob": "benchmarks.bbob",
    "optuna": "benchmarks.via_optuna",
    "isolation": "benchmarks.isolation",
    "hetero": "benchmarks.hetero",
}


def _bench(args: argparse.Namespace) -> int:
    import importlib

    module = importlib.import_module(BENCHMARKS[args.name])
    result: int = module.main(args.bench_args)
    return result


def add_parsers(sub: Subcommands) -> None:
    """Adds `bench` to the `merit` command's subparsers."""
    bench = sub.add_parser(
        "bench",
        help="run a benchmark and write results/",
        description=(
            "Benchmarks: " + ", ".join(BENCHMARKS) + ". `merit bench NAME --help` for each."
        ),
    )
    bench.add_argument("name", choices=sorted(BENCHMARKS))
    bench.add_argument("bench_args", nargs=argparse.REMAINDER, help="the benchmark's own options")
    bench.set_defaults(handler=_bench)
