"""How long one dashboard update takes against a real server holding many trials.

`python -m dashboard.bench [--trials 10 100 1000] [--repeats 10] [--seed 0] [--out results]`
starts `merit serve` on a fresh SQLite file, stores a grasp-like 6-D study's trials through
`POST /v1/studies/{name}/trials`, and at each trial count opens a running dashboard (both its
threads) and tells one more trial `--repeats` times, measuring how long until the page's
summary shows it (latency: up to one poll interval of waiting plus one refresh), what each
refresh of the poller took (read trials + compute + draw) and what each model read took.
Writes results/dashboard-refresh.json and .png.

The page is measured without a browser attached: viser then serialises each update once into
its state for future clients; a connected browser adds the websocket send on top.
"""

from __future__ import annotations

import argparse
import json
import math
import platform
import socket
import subprocess
import sys
import tempfile
import time
from pathlib import Path
from typing import Any

import httpx
import numpy as np
import viser
from tqdm import tqdm

from app.client import MeritClient
from dashboard.app import Dashboard, Viewer
from dashboard.source import connect

PARAMETERS: list[dict[str, Any]] = [
    {"name": "x", "low": -0.12, "high": 0.12},
    {"name": "y", "low": -0.06, "high": 0.06},
    {"name": "z", "low": -0.17, "high": 0.10},
    {"name": "azimuth", "low": -math.pi, "high": math.pi},
    {"name": "elevation", "low": -0.3, "high": math.pi / 2},
    {"name": "roll", "low": -math.pi / 2, "high": math.pi / 2},
]
STUDY = "bench-grasp"


def _start_server(db: Path, port: int) -> subprocess.Popen[bytes]:
    """Start `merit serve` and give the process once /v1/health answers."""
    process = subprocess.Popen(
        [sys.executable, "-m", "app.cli", "serve", "--db", f"sqlite:///{db}",
         "--port", str(port), "--log-level", "warning"],
        stdout=subprocess.DEVNULL,
    )  # fmt: skip
    deadline = time.monotonic() + 60
    while time.monotonic() < deadline:
        try:
            if httpx.get(f"http://127.0.0.1:{port}/v1/health", timeout=1).status_code == 200:
                return process
        except httpx.TransportError:
            time.sleep(0.2)
    process.kill()
    raise RuntimeError(f"merit serve did not answer on port {port} within 60 s")


def _store_trial(http: MeritClient, rng: np.random.Generator) -> None:
    """Store one random trial (the dashboard's client retries once if a kept-alive connection
    was closed meanwhile)."""
    body = _random_trial(rng)
    http.add_trial(STUDY, body["params"], body["reward"])


def _random_trial(rng: np.random.Generator) -> dict[str, Any]:
    """Give one stored trial: a uniform pose and a reward in [0, 1]."""
    params = {p["name"]: float(rng.uniform(p["low"], p["high"])) for p in PARAMETERS}
    return {"params": params, "reward": float(rng.uniform())}


def _latency(viewer: Viewer, expected: int, timeout: float = 60.0) -> float:
    """Give the seconds until the page's summary shows ``expected`` complete trials."""
    start = time.perf_counter()
    text = f"{expected} complete"
    while text not in viewer.page.summary.content:
        if time.perf_counter() - start > timeout:
            raise RuntimeError(f"the page did not show {text!r} within {timeout:g} s")
        time.sleep(0.005)
    return time.perf_counter() - start


def _free_port() -> int:
    """Give a TCP port on 127.0.0.1 that was free a moment ago."""
    with socket.socket() as probe:
        probe.bind(("127.0.0.1", 0))
        port: int = probe.getsockname()[1]
        return port


def _median(values: list[float]) -> float:
    """Give the median, NaN for no values."""
    return float(np.median(values)) if values else math.nan


def _measure_page(
    url: str, http: MeritClient, stored: int, repeats: int, rng: np.random.Generator
) -> dict[str, Any]:
    """Open a page on the study, tell ``repeats`` trials one by one, give what it measured."""
    viser_server = viser.ViserServer(host="127.0.0.1", port=0, verbose=False)
    source = connect(url, timeout=120)
    dashboard = Dashboard(viser_server, source, study=STUDY)
    viewer = dashboard.add_server_viewer()
    dashboard.start()
    try:
        # The first sight reads the model in the poll itself (there is none to show yet).
        first_sight = _latency(viewer, stored, timeout=300)
        while not dashboard.timings:
            time.sleep(0.01)  # the refresh records its timing just after drawing
        before, reads_before = len(dashboard.timings), len(dashboard.model_reads)
        latency = []
        for _ in range(repeats):
            _store_trial(http, rng)
            stored += 1
            latency.append(_latency(viewer, stored))
            time.sleep(float(rng.uniform(0.0, 1.0)))  # tell at any phase of the poll
        timings = [t for t in dashboard.timings[before:] if t.changed]
        return {
            "trials": stored - repeats,
            "first_sight_s": first_sight,
            "latency_s": latency,
            "refresh_s": [t.fetch + t.render for t in timings],
            "fetch_s": [t.fetch for t in timings],
            "render_s": [t.render for t in timings],
            "model_read_s": dashboard.model_reads[reads_before:],
        }
    finally:
        dashboard.stop()
        source.close()
        viser_server.stop()


def measure(counts: list[int], repeats: int, seed: int) -> list[dict[str, Any]]:
    """Give per trial count: tell-to-page latency, poll refresh and model read times (s)."""
    rng = np.random.default_rng(seed)
    rows = []
    with tempfile.TemporaryDirectory() as folder:
        port = _free_port()
        server = _start_server(Path(folder) / "bench.db", port)
        url = f"http://127.0.0.1:{port}"
        http = connect(url, timeout=120)
        try:
            http.create_study(STUDY, PARAMETERS, metadata={"task": "grasp"})
            stored = 0
            for count in counts:
                # Stored with no page open: a page re-reading the model every few seconds would
                # keep the server refitting and slow the storing down, which measures nothing.
                for _ in tqdm(range(count - stored), desc=f"storing up to {count} trials"):
                    _store_trial(http, rng)
                stored = count
                row = _measure_page(url, http, stored, repeats, rng)
                stored += repeats
                rows.append(row)
                print(
                    f"{count:5d} trials: tell → page median {np.median(row['latency_s']):.3f} s, "
                    f"max {max(row['latency_s']):.3f} s; poll refresh median "
                    f"{np.median(row['refresh_s']):.3f} s (render "
                    f"{np.median(row['render_s']):.3f} s); model read (study + predict, "
                    f"its own thread) median {_median(row['model_read_s']):.3f} s; a new page "
                    f"shows the study after {row['first_sight_s']:.3f} s",
                    flush=True,
                )
        finally:
            http.close()
            server.terminate()
            try:
                server.wait(timeout=20)
            except subprocess.TimeoutExpired:
                # uvicorn waits for a model refit in flight; the numbers are already taken.
                server.kill()
                server.wait()
    return rows


def _plot(rows: list[dict[str, Any]], path: Path, title: str) -> None:
    """Save median and max refresh time against the number of trials."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    n = [r["trials"] for r in rows]
    fig, ax = plt.subplots(figsize=(6, 4))
    series = {
        "latency_s": "tell → page",
        "refresh_s": "poll refresh",
        "render_s": "render",
        "model_read_s": "model read (own thread)",
    }
    for key, label in series.items():
        medians = [np.median(r[key]) if r[key] else np.nan for r in rows]
        ax.plot(n, medians, marker="o", label=f"{label} (median)")
    ax.plot(n, [max(r["latency_s"]) for r in rows], "k--", label="tell → page (max)")
    ax.axhline(1.0, color="red", lw=0.8, label="1 s goal")
    ax.set_xscale("log")
    ax.set_xlabel("trials in the study")
    ax.set_ylabel("seconds")
    ax.set_title(title, fontsize=9)
    ax.legend(fontsize=8)
    fig.tight_layout()
    fig.savefig(path, dpi=120)
    plt.close(fig)


def main(argv: list[str] | None = None) -> int:
    """Run the measurement and write results/dashboard-refresh.{json,png}."""
    parser = argparse.ArgumentParser(
        prog="python -m dashboard.bench",
        description=__doc__,
        formatter_class=argparse.RawDescriptionHelpFormatter,
    )
    parser.add_argument("--trials", type=int, nargs="+", default=[10, 100, 1000])
    parser.add_argument("--repeats", type=int, default=10, help="refreshes per trial count")
    parser.add_argument("--seed", type=int, default=0)
    parser.add_argument("--out", type=Path, default=Path("results"))
    args = parser.parse_args(argv)
    counts = sorted(args.trials)
    print(f"dashboard refresh: trials {counts}, {args.repeats} repeats, seed {args.seed}")
    rows = measure(counts, args.repeats, args.seed)
    args.out.mkdir(parents=True, exist_ok=True)
    result = {
        "benchmark": "dashboard-refresh",
        "settings": {"trials": counts, "repeats": args.repeats, "seed": args.seed},
        "machine": {"python": platform.python_version(), "machine": platform.machine()},
        "rows": rows,
    }
    json_path = args.out / "dashboard-refresh.json"
    json_path.write_text(json.dumps(result, indent=1) + "\n")
    png_path = args.out / "dashboard-refresh.png"
    _plot(rows, png_path, f"dashboard: a new trial reaches the page (seed {args.seed})")
    print(f"wrote {json_path} and {png_path}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
