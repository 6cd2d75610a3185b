"""`merit bench service`: the server's throughput and latency under concurrent workers.

N clients, each with its own HTTP connection, run ask → tell with a cheap objective against a
real `merit serve` (started here on a fresh SQLite file unless --server or --db says otherwise),
on a study that already holds --prefill completed trials in --dim dimensions. One ask → tell runs
first and is reported apart (`first_ask_ms`): it builds the study's model.

The clients are threads of this process by default. `--client-mode process` gives each a
process of its own, as a fleet's workers are; on a machine with few cores that is the harsher
test, since sixteen client processes then take CPU from the server on an equal footing, where
threads share one GIL and so at most about one core.
Writes results/service.json and results/service.png.
"""

from __future__ import annotations

import argparse
import json
import multiprocessing
import os
import queue
import signal
import socket
import subprocess
import sys
import tempfile
import threading
import time
from collections.abc import Iterator, Sequence
from contextlib import contextmanager
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np
from tqdm import tqdm

from app.client import MeritClient
from benchmarks._common import environment, save_figure, say, stream, write_json

GOALS = {"tell_p99_ms": 50.0, "ask_p50_ms": 100.0}
SERVER_START_TIMEOUT_S = 60.0


def parse_args(argv: Sequence[str]) -> argparse.Namespace:
    """Gives the benchmark's options."""
    parser = argparse.ArgumentParser(
        prog="merit bench service",
        description=(
            "Concurrent clients doing ask -> tell against a real Merit server: asks/s, tells/s, "
            "p50/p99 latency of each, errors. Goal: 16 clients, zero errors, tell p99 < 50 ms, "
            "ask p50 < 100 ms with 200 trials in 8-D."
        ),
    )
    parser.add_argument(
        "--clients", type=int, default=16, help="concurrent clients (default: %(default)s)"
    )
    parser.add_argument(
        "--client-mode",
        choices=("process", "thread"),
        default="thread",
        help="each client a thread of this process, or a process of its own (default: %(default)s)",
    )
    parser.add_argument(
        "--rounds", type=int, default=5, help="ask -> tell rounds per client (default: %(default)s)"
    )
    parser.add_argument(
        "--prefill",
        type=int,
        default=200,
        help="completed trials stored first (default: %(default)s)",
    )
    parser.add_argument(
        "--dim", type=int, default=8, help="number of parameters (default: %(default)s)"
    )
    parser.add_argument(
        "--seed",
        type=int,
        default=0,
        help="seed of the points and objective (default: %(default)s)",
    )
    parser.add_argument(
        "--settings",
        type=json.loads,
        default={},
        help="optimizer settings of the study as JSON, e.g. '{\"max_starts\": 8}' (default: {})",
    )
    parser.add_argument(
        "--timeout",
        type=float,
        default=600.0,
        help="seconds a client waits for one answer; asks queue behind each other (default: 600)",
    )
    parser.add_argument("--server", default=None, help="use this running server instead")
    parser.add_argument("--token", default=os.environ.get("MERIT_TOKEN"), help="its token")
    parser.add_argument(
        "--db", default=None, help="database of the server started here (default: temp SQLite)"
    )
    parser.add_argument("--out", type=Path, default=Path("results"), help="results folder")
    args = parser.parse_args(argv)
    if args.clients < 1 or args.rounds < 1 or args.dim < 1 or args.prefill < 0:
        parser.error("--clients, --rounds and --dim must be >= 1, --prefill >= 0")
    return args


def _free_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        port: int = s.getsockname()[1]
        return port


@contextmanager
def running_server(db_url: str, token: str | None, options: Sequence[str] = ()) -> Iterator[str]:
    """Gives the URL of a `merit serve` (with `options`) started on the database, stopped
    afterwards."""
    port = _free_port()
    command = [sys.executable, "-m", "app.cli", "serve", "--db", db_url, "--port", str(port)]
    command += ["--log-level", "warning"] + (["--token", token] if token else []) + [*options]
    process = subprocess.Popen(command, start_new_session=True)
    url = f"http://127.0.0.1:{port}"
    try:
        deadline = time.monotonic() + SERVER_START_TIMEOUT_S
        with MeritClient(url, token=token, retries=0) as probe:
            while True:
                if process.poll() is not None:
                    raise RuntimeError(f"merit serve exited with {process.returncode}")
                try:
                    probe.health()
                    break
                except Exception:
                    if time.monotonic() > deadline:
                        raise
                    time.sleep(0.1)
        yield url
    finally:
        os.killpg(process.pid, signal.SIGTERM)
        process.wait(timeout=30)


def objective(x: np.ndarray, centre: np.ndarray) -> float:
    """Gives a cheap reward in (0, 1]: a Gaussian bump around `centre` in the unit box."""
    return float(np.exp(-np.sum((x - centre) ** 2) / 0.5))


def _percentiles(seconds: list[float]) -> dict[str, float | None]:
    if not seconds:
        return {"p50_ms": None, "p99_ms": None, "mean_ms": None, "max_ms": None}
    ms = 1000.0 * np.asarray(seconds)
    return {
        "p50_ms": float(np.percentile(ms, 50)),
        "p99_ms": float(np.percentile(ms, 99)),
        "mean_ms": float(ms.mean()),
        "max_ms": float(ms.max()),
    }


def measure(url: str, args: argparse.Namespace) -> dict[str, Any]:
    """Gives the measurements of one run against the server at `url`."""
    names = [f"p{i}" for i in range(args.dim)]
    rng = stream(args.seed, 0)
    centre = rng.uniform(0.2, 0.8, args.dim)
    study = f"bench-service-{args.seed}-{time.strftime('%Y%m%d%H%M%S')}-{os.getpid()}"
    with MeritClient(url, token=args.token) as client:
        client.create_study(
            study,
            [{"name": n, "low": 0.0, "high": 1.0} for n in names],
            settings=args.settings,
            metadata={"benchmark": "service"},
            seed=args.seed,
        )
        for x in tqdm(rng.uniform(0, 1, (args.prefill, args.dim)), desc="prefill", unit="trial"):
            client.add_trial(study, dict(zip(names, x.tolist(), strict=True)), objective(x, centre))
        # One ask first, timed apart: it builds the study's model (a fit on the prefilled
        # trials) and is not what the clients' asks cost from then on.
        t0 = time.perf_counter()
        answer = client.ask(study, worker="bench-first")
        first_ask_s = time.perf_counter() - t0
        x = np.array([answer["params"][n] for n in names])
        client.tell(study, answer["trial_id"], objective(x, centre))
    plan = _ClientPlan(url, args.token, args.timeout, study, tuple(names), tuple(centre))
    ask_s, tell_s, errors, wall, load_before = _run_clients(plan, args.clients, args.rounds, args)
    with MeritClient(url, token=args.token) as client:
        counts = client.get_study(study)["counts"]
    ask, tell = _percentiles(ask_s), _percentiles(tell_s)
    return {
        "benchmark": "service",
        "settings": {
            "clients": args.clients,
            "client_mode": args.client_mode,
            "rounds": args.rounds,
            "prefill": args.prefill,
            "dim": args.dim,
            "seed": args.seed,
            "settings": args.settings,
            "timeout_s": args.timeout,
            "server": args.server or "started here",
            "db": args.db or ("temporary SQLite file" if args.server is None else "unknown"),
        },
        "study": study,
        "wall_s": wall,
        "asks": len(ask_s),
        "tells": len(tell_s),
        "first_ask_ms": 1000.0 * first_ask_s,
        "asks_per_s": len(ask_s) / wall,
        "tells_per_s": len(tell_s) / wall,
        "ask": ask,
        "tell": tell,
        "errors": len(errors),
        "error_examples": errors[:5],
        "final_counts": counts,
        "goals": {
            "zero_errors": not errors,
            "tell_p99_under_50_ms": (tell["p99_ms"] or np.inf) < GOALS["tell_p99_ms"],
            "ask_p50_under_100_ms": (ask["p50_ms"] or np.inf) < GOALS["ask_p50_ms"],
        },
        "ask_latencies_ms": [1000 * s for s in ask_s],
        "tell_latencies_ms": [1000 * s for s in tell_s],
        "environment": {
            **environment(),
            "cpus": os.cpu_count(),
            "load_average_1min_before_after": [load_before[0], os.getloadavg()[0]],
        },
    }


@dataclass(frozen=True)
class _ClientPlan:
    """What every client needs: where to go, and the objective (picklable for processes)."""

    url: str
    token: str | None
    timeout: float
    study: str
    names: tuple[str, ...]
    centre: tuple[float, ...]


def _client_loop(plan: _ClientPlan, index: int, rounds: int, start: Any, out: Any) -> None:
    """Runs one client's ask -> tell rounds; puts ("ok", ask s, tell s) or ("error", text) per
    round on `out`, then ("done",)."""
    centre = np.asarray(plan.centre)
    with MeritClient(plan.url, token=plan.token, timeout=plan.timeout, retries=0) as client:
        start.wait()
        for _ in range(rounds):
            try:
                t0 = time.perf_counter()
                answer = client.ask(plan.study, worker=f"bench-{index}")
                t1 = time.perf_counter()
                x = np.array([answer["params"][n] for n in plan.names])
                client.tell(plan.study, answer["trial_id"], objective(x, centre))
                t2 = time.perf_counter()
            except Exception as error:
                out.put(("error", f"{type(error).__name__}: {error}"))
                continue
            out.put(("ok", t1 - t0, t2 - t1))
    out.put(("done",))


def _run_clients(
    plan: _ClientPlan, clients: int, rounds: int, args: argparse.Namespace
) -> tuple[list[float], list[float], list[str], float, tuple[float, float, float]]:
    """Runs the clients (processes or threads) from one start line; gives the ask and tell
    latencies, the errors, the wall time from the start line and the load average there."""
    workers: list[Any]
    if args.client_mode == "process":
        context = multiprocessing.get_context("spawn")
        start: Any = context.Barrier(clients + 1)
        out: Any = context.Queue()
        workers = [
            context.Process(target=_client_loop, args=(plan, i, rounds, start, out))
            for i in range(clients)
        ]
    else:
        start, out = threading.Barrier(clients + 1), queue.Queue()
        workers = [
            threading.Thread(target=_client_loop, args=(plan, i, rounds, start, out))
            for i in range(clients)
        ]
    for worker in workers:
        worker.start()
    # Other work on the machine shares its cores: the load average says how much there was.
    start.wait(timeout=SERVER_START_TIMEOUT_S)
    load_before = os.getloadavg()
    began = time.perf_counter()
    ask_s: list[float] = []
    tell_s: list[float] = []
    errors: list[str] = []
    done = 0
    with tqdm(total=clients * rounds, desc="ask -> tell", unit="trial") as bar:
        while done < clients:
            message = out.get(timeout=args.timeout + SERVER_START_TIMEOUT_S)
            if message[0] == "done":
                done += 1
                continue
            if message[0] == "ok":
                ask_s.append(message[1])
                tell_s.append(message[2])
            else:
                errors.append(message[1])
            bar.update()
    wall = time.perf_counter() - began
    for worker in workers:
        worker.join()
    return ask_s, tell_s, errors, wall, load_before


def _table(result: dict[str, Any]) -> str:
    s = result["settings"]
    lines = [
        f"merit bench service: {s['clients']} clients (one {s['client_mode']} each) x "
        f"{s['rounds']} rounds, "
        f"{s['prefill']} prefilled trials in {s['dim']}-D, seed {s['seed']}, settings "
        f"{json.dumps(s['settings'])}, server {s['server']}",
        f"{'':6} {'count':>6} {'per s':>8} {'p50 ms':>9} {'p99 ms':>9} {'max ms':>9}",
    ]
    for op in ("ask", "tell"):
        stats = result[op]
        lines.append(
            f"{op:6} {result[op + 's']:>6} {result[op + 's_per_s']:>8.1f} "
            f"{stats['p50_ms'] or float('nan'):>9.1f} {stats['p99_ms'] or float('nan'):>9.1f} "
            f"{stats['max_ms'] or float('nan'):>9.1f}"
        )
    load = result["environment"]["load_average_1min_before_after"]
    lines.append(
        f"first ask (builds the model on the prefilled trials, before the clients start): "
        f"{result['first_ask_ms']:.0f} ms"
    )
    lines.append(f"errors {result['errors']}; goals: {result['goals']}")
    lines.append(
        f"machine: {result['environment']['cpus']} CPUs, 1-min load average {load[0]:.1f} "
        f"before, {load[1]:.1f} after"
    )
    return "\n".join(lines)


def _plot(result: dict[str, Any], path: Path) -> None:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    figure, axis = plt.subplots(figsize=(7, 4))
    for op, colour in (("ask", "tab:blue"), ("tell", "tab:orange")):
        ms = np.sort(result[f"{op}_latencies_ms"])
        if ms.size:
            axis.plot(ms, np.arange(1, ms.size + 1) / ms.size, label=op, color=colour)
    for goal, colour in ((GOALS["ask_p50_ms"], "tab:blue"), (GOALS["tell_p99_ms"], "tab:orange")):
        axis.axvline(goal, color=colour, linestyle=":", linewidth=1)
    s = result["settings"]
    axis.set_xscale("log")
    axis.set_xlabel("latency (ms)")
    axis.set_ylabel("fraction of requests")
    axis.set_title(f"{s['clients']} clients, {s['prefill']} trials in {s['dim']}-D (dotted: goals)")
    axis.legend()
    save_figure(figure, path)


def main(argv: Sequence[str]) -> int:
    """Runs the benchmark; gives 0 when it ran (goals missed are reported, not an error)."""
    args = parse_args(argv)
    if args.server:
        result = measure(args.server, args)
    else:
        with tempfile.TemporaryDirectory(prefix="merit-bench-service-") as folder:
            db_url = args.db or f"sqlite:///{Path(folder) / 'bench.db'}"
            with running_server(db_url, args.token) as url:
                result = measure(url, args)
    out = write_json(args.out / "service.json", result)
    _plot(result, args.out / "service.png")
    print(_table(result))
    say(f"wrote {out} and {args.out / 'service.png'}")
    return 0
