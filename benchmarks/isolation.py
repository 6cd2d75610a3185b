"""`merit bench isolation`: one study with the costliest settings allowed must not stall the others.

A real `merit serve` on a fresh SQLite file holds two studies. The *costly* one has every
setting whose cost grows at its largest allowed value (`LIMITS`, and the deadlines
`search_seconds` and `fit_seconds` at their maximum) and `--prefill` told trials; a thread asks
and tells on it for the whole run, each ask holding a model process for as long as its settings
allow. Meanwhile a client runs ask → tell on an ordinary study (a fixed model, 20 told trials)
for `--seconds` and records how long each ask and each tell took. The run is made once per
value of `--model-processes` (the server's flag): with one model process the ordinary study's
asks queue behind the costly ones; with more, the costly study holds one and the others answer.

Writes results/isolation.json; the goal is a p99 under 1 s for the ordinary study's asks.
"""

from __future__ import annotations

import argparse
import tempfile
import threading
import time
from collections.abc import Sequence
from pathlib import Path
from typing import Any

import numpy as np

from app.client import MeritAPIError, MeritClient, ServerUnreachableError
from benchmarks._common import environment, say, stream, write_json
from benchmarks.service import _percentiles, objective, running_server

GOAL_P99_MS = 1000.0
DIM = 8


def costliest_settings() -> dict[str, Any]:
    """Gives the settings of the costliest study the server accepts."""
    from app.optimizer._settings import LIMITS, MAX_SECONDS

    costly = {k: v for k, v in LIMITS.items() if k not in ("n_initial", "fit_start")}
    return {**costly, "search_seconds": MAX_SECONDS, "fit_seconds": MAX_SECONDS, "n_initial": 2}


def parse_args(argv: Sequence[str]) -> argparse.Namespace:
    parser = argparse.ArgumentParser(
        prog="merit bench isolation",
        description=(
            "Asks on an ordinary study while another study of the same server has the costliest "
            "settings allowed; once per --model-processes value. Writes results/isolation.json."
        ),
    )
    parser.add_argument(
        "--model-processes",
        type=int,
        nargs="+",
        default=[1, 2],
        help="server model processes to compare (default: %(default)s)",
    )
    parser.add_argument(
        "--seconds", type=float, default=60.0, help="how long the ordinary client runs (60)"
    )
    parser.add_argument(
        "--prefill", type=int, default=200, help="told trials of the costly study (200)"
    )
    parser.add_argument("--seed", type=int, default=0, help="random seed (default: 0)")
    parser.add_argument("--out", type=Path, default=Path("results"), help="results folder")
    return parser.parse_args(argv)


def _costly_loop(url: str, stop: threading.Event, asks: list[float]) -> None:
    """Asks and tells on the costly study until told to stop (an ask may outlast the run)."""
    rng = stream(0, 9)
    with MeritClient(url, retries=0, timeout=3600) as client:
        while not stop.is_set():
            start = time.perf_counter()
            try:
                trial = client.ask("costly")
                asks.append(time.perf_counter() - start)
                client.tell("costly", trial["trial_id"], float(rng.random()))
            except (ServerUnreachableError, MeritAPIError):
                if stop.is_set():
                    return  # the server was stopped under the ask at the end of the run
                raise


def measure(processes: int, args: argparse.Namespace) -> dict[str, Any]:
    """Gives the ordinary study's ask and tell times beside the costly study, on a server with
    `processes` model processes."""
    names = [f"p{i}" for i in range(DIM)]
    parameters = [{"name": n, "low": 0.0, "high": 1.0} for n in names]
    rng = stream(args.seed, processes)
    centre = rng.random(DIM)
    with tempfile.TemporaryDirectory(prefix="merit-isolation-") as folder:
        db = f"sqlite:///{Path(folder) / 'merit.db'}"
        with running_server(db, None, ["--model-processes", str(processes)]) as url:
            client = MeritClient(url, retries=0, timeout=3600)
            client.create_study("costly", parameters, settings=costliest_settings())
            client.create_study(
                "ordinary",
                parameters,
                settings={"amplitude": 1.0, "noise": 0.05, "widths": 0.3, "n_initial": 2},
            )
            for name, count in (("costly", args.prefill), ("ordinary", 20)):
                for x in rng.random((count, DIM)):
                    point = dict(zip(names, map(float, x), strict=True))
                    client.add_trial(name, point, objective(x, centre))
            client.ask("ordinary")  # the ordinary study's model is built before the clock
            stop, costly_asks = threading.Event(), list[float]()
            costly = threading.Thread(target=_costly_loop, args=(url, stop, costly_asks))
            costly.start()
            time.sleep(2.0)  # its first ask is under way
            asks, tells = list[float](), list[float]()
            deadline = time.monotonic() + args.seconds
            while time.monotonic() < deadline:
                start = time.perf_counter()
                trial = client.ask("ordinary")
                asks.append(time.perf_counter() - start)
                x = np.array([trial["params"][n] for n in names])
                start = time.perf_counter()
                client.tell("ordinary", trial["trial_id"], objective(x, centre))
                tells.append(time.perf_counter() - start)
            stop.set()
            client.close()
            # The costly ask under way may take up to its deadline: the server is stopped under
            # it (SIGTERM), which the thread sees as an error.
    costly.join(timeout=5)
    result = {
        "model_processes": processes,
        "ordinary_asks": len(asks),
        "ask": _percentiles(asks),
        "tell": _percentiles(tells),
        "costly_asks_done": len(costly_asks),
        "costly_ask_s": [round(s, 2) for s in costly_asks],
        "meets_goal": bool(asks) and _percentiles(asks)["p99_ms"] < GOAL_P99_MS,  # type: ignore[operator]
    }
    return result


def main(argv: Sequence[str]) -> int:
    args = parse_args(argv)
    runs = []
    for processes in args.model_processes:
        say(f"isolation: {processes} model process(es), {args.seconds:g} s beside the costly study")
        run = measure(processes, args)
        say(
            f"  ordinary study: {run['ordinary_asks']} asks, p50 {run['ask']['p50_ms']:.0f} ms, "
            f"p99 {run['ask']['p99_ms']:.0f} ms, max {run['ask']['max_ms']:.0f} ms; tells p99 "
            f"{run['tell']['p99_ms']:.0f} ms; costly asks finished {run['costly_asks_done']} "
            f"({run['costly_ask_s']} s); goal p99 < {GOAL_P99_MS:.0f} ms "
            f"{'met' if run['meets_goal'] else 'NOT met'}"
        )
        runs.append(run)
    path = write_json(
        args.out / "isolation.json",
        {
            "benchmark": "isolation",
            "seed": args.seed,
            "seconds": args.seconds,
            "prefill": args.prefill,
            "dim": DIM,
            "costly_settings": costliest_settings(),
            "goal_p99_ms": GOAL_P99_MS,
            "runs": runs,
            "environment": environment(),
        },
    )
    say(f"wrote {path}")
    return 0
