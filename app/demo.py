"""`merit demo`: the server, the live dashboard and a MuJoCo worker, as child processes.

Each part runs as `python -m app.cli …`, so this module imports neither viser nor mujoco nor
the worker: the demo is only a supervisor. By default it runs an endless campaign that a
person can watch: the worker's episodes are paced (`--pace`), and once a study has had its
`--episodes-per-study` a new study starts with a fresh seed; `--episodes N` runs one study of
N episodes instead and keeps server and dashboard up afterwards. Each run starts a study of its
own (`pd-1`, `pd-2`, … on the same database) unless `--study` is given. The server's output
(its access log) goes to a file, and the URLs are printed again every `--remind` seconds, with
how far the current study has come, and at the end. Ctrl-C (or SIGTERM) stops every child —
workers first, the server last — with SIGINT, then SIGTERM, then SIGKILL if one hangs.
"""

from __future__ import annotations

import argparse
import contextlib
import os
import re
import secrets
import signal
import subprocess
import sys
import threading
import time
from collections.abc import Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import IO

from app.client import MeritAPIError, MeritClient, ServerUnreachableError

STARTUP_SECONDS = 120.0  # the first start upgrades a new database and imports numpy/scipy
STOP_SECONDS = 10.0  # per signal, before the next, stronger one
_DASHBOARD_URL = re.compile(r"dashboard at (http://\S+)")


class DemoError(RuntimeError):
    """A part of the demo did not start; the message says which and why."""


@dataclass
class Child:
    """One child process whose output is copied to ours, each line prefixed by its name."""

    name: str
    process: subprocess.Popen[str]
    lines: list[str] = field(default_factory=list)
    _thread: threading.Thread | None = None

    @classmethod
    def start(cls, name: str, argv: Sequence[str], log: Path | None = None) -> Child:
        """Start ``python -m app.cli ARGV`` in its own session and give the child; its output
        goes to ours, or appended to the file `log`."""
        sink = open(log, "a", encoding="utf-8") if log is not None else None  # noqa: SIM115
        process = subprocess.Popen(
            [sys.executable, "-m", "app.cli", *argv],
            stdout=sink if sink is not None else subprocess.PIPE,
            stderr=subprocess.STDOUT,
            text=True,
            bufsize=1,
            # Its own session: a Ctrl-C in the terminal reaches only the demo, which then
            # stops the children in order instead of all of them at once.
            start_new_session=True,
            # The child ends itself if this process dies without stopping it (SIGKILL).
            env={**os.environ, "PYTHONUNBUFFERED": "1", "MERIT_PARENT_PID": str(os.getpid())},
        )
        child = cls(name, process)
        if sink is not None:
            sink.close()  # the child holds its own copy of the file
        else:
            assert process.stdout is not None
            child._thread = threading.Thread(
                target=child._copy, args=(process.stdout,), daemon=True
            )
            child._thread.start()
        print(f"[demo] started {name} (pid {process.pid}): merit {' '.join(argv)}", flush=True)
        return child

    def _copy(self, stream: IO[str]) -> None:
        """Copy the child's output to ours, keeping the lines for whoever waits on them."""
        for line in stream:
            self.lines.append(line)
            sys.stdout.write(f"[{self.name}] {line}")
            sys.stdout.flush()

    def running(self) -> bool:
        """Give whether the process is still alive."""
        return self.process.poll() is None

    def stop(self) -> int:
        """Stop the child (SIGINT, then SIGTERM, then SIGKILL) and give its exit code."""
        for sig in (signal.SIGINT, signal.SIGTERM, signal.SIGKILL):
            if not self.running():
                break
            self.process.send_signal(sig)
            try:
                self.process.wait(STOP_SECONDS)
            except subprocess.TimeoutExpired:
                print(f"[demo] {self.name} ignored {sig.name}", flush=True)
        code = self.process.wait()
        if self._thread is not None:
            self._thread.join(timeout=2)
        return code


def _wait_for_server(server: Child, url: str) -> None:
    """Return once ``GET /v1/health`` answers; raise DemoError if the server exits first."""
    deadline = time.monotonic() + STARTUP_SECONDS
    while time.monotonic() < deadline:
        if not server.running():
            raise DemoError(f"the server exited with code {server.process.returncode}; see above")
        with (
            MeritClient(url, timeout=2.0, retries=0) as client,
            contextlib.suppress(MeritAPIError, ServerUnreachableError),
        ):
            client.health()
            return
        time.sleep(0.25)
    raise DemoError(f"the server did not answer {url}/v1/health within {STARTUP_SECONDS:g} s")


def _wait_for_dashboard(dashboard: Child) -> str:
    """Give the dashboard's URL once it prints it; raise DemoError if it exits first."""
    deadline = time.monotonic() + STARTUP_SECONDS
    while time.monotonic() < deadline:
        for line in list(dashboard.lines):
            match = _DASHBOARD_URL.search(line)
            if match:
                return match.group(1)
        if not dashboard.running():
            raise DemoError(f"the dashboard exited with code {dashboard.process.returncode}")
        time.sleep(0.1)
    raise DemoError(f"the dashboard printed no URL within {STARTUP_SECONDS:g} s")


def _worker_argv(
    task: str, url: str, study: str, episodes: int, seed: int, pace: float
) -> list[str]:
    """Give the `merit worker` arguments for one study of the demo."""
    return [
        "worker",
        task,
        "--server",
        url,
        "--study",
        study,
        "--episodes",
        str(episodes),
        "--seed",
        str(seed),
        "--pace",
        str(pace),
        "--quiet",
    ]


def next_study_name(existing: Sequence[str], base: str) -> str:
    """Give `BASE-K` with K one past the largest K of the existing `BASE-K` names (from 1)."""
    pattern = re.compile(rf"^{re.escape(base)}-(\d+)$")
    numbers = [int(m.group(1)) for name in existing if (m := pattern.match(name))]
    return f"{base}-{max(numbers, default=0) + 1}"


def _study_names(url: str) -> list[str]:
    with MeritClient(url, timeout=30.0, retries=0) as client:
        return [str(s["name"]) for s in client.studies()]


def _progress(url: str, study: str) -> str:
    """Give how far a study has come, in a few words (or why that is unknown)."""
    try:
        with MeritClient(url, timeout=10.0, retries=0) as client:
            info = client.get_study(study)
    except MeritAPIError as error:
        if error.status_code == 404:
            return f"study {study}: starting"
        return f"study {study}: unknown ({error})"
    except ServerUnreachableError as error:
        return f"study {study}: unknown ({error})"
    best = info.get("best") or {}
    reward = best.get("reward")
    best_text = f", best return {reward:.3f}" if isinstance(reward, int | float) else ""
    return f"study {study}: {info['counts']['complete']} episodes{best_text}"


def _banner(url: str, dashboard_url: str, log: Path, lines: Sequence[str] = ()) -> None:
    text = [
        "",
        f"  server     {url}",
        f"  API docs   {url}/docs",
        f"  dashboard  {dashboard_url}",
        f"  server log {log}",
        *(f"  {line}" for line in lines),
        "",
    ]
    print("\n".join(text), flush=True)


def _interrupt(signum: int, frame: object) -> None:
    """Turn SIGTERM into KeyboardInterrupt, so both end the demo the same clean way."""
    raise KeyboardInterrupt


@dataclass
class _Campaign:
    """The studies the demo's workers run: one per task per round, a fresh seed each round."""

    args: argparse.Namespace
    url: str
    tasks: list[str]
    names: dict[str, str] = field(default_factory=dict)  # task -> its current study
    round: int = 0
    seed: int = 0

    def next_round(self) -> list[tuple[str, list[str]]]:
        """Give (child name, argv) of the workers of the next round, naming its studies."""
        self.round += 1
        if self.round == 1:
            self.seed = self.args.seed if self.args.seed is not None else secrets.randbelow(10**6)
        else:
            self.seed += 1
        existing = _study_names(self.url)
        episodes = self.args.episodes or self.args.episodes_per_study
        workers = []
        for task in self.tasks:
            if self.args.study is None:
                name = next_study_name(existing, task)
            else:
                base = self.args.study if len(self.tasks) == 1 else f"{self.args.study}-{task}"
                name = base if self.round == 1 else f"{base}-{self.round}"
            self.names[task] = name
            argv = _worker_argv(task, self.url, name, episodes, self.seed, self.args.pace)
            workers.append((f"worker-{task}", argv))
        return workers

    def progress(self) -> list[str]:
        return [_progress(self.url, name) for name in self.names.values()]


def run(args: argparse.Namespace) -> int:
    """Run the demo until Ctrl-C; give the exit status (0 after a clean stop)."""
    signal.signal(signal.SIGTERM, _interrupt)
    url = f"http://127.0.0.1:{args.port}"
    tasks = ["pd", "grasp"] if args.task == "both" else [args.task]
    log = Path(args.server_log).resolve()
    children: list[Child] = []
    status = 0
    dashboard_url = "(not started)"
    campaign = _Campaign(args, url, tasks)
    try:
        server = Child.start(
            "server", ["serve", "--db", args.db, "--port", str(args.port)], log=log
        )
        children.append(server)
        print(f"[demo] the server's output goes to {log}", flush=True)
        _wait_for_server(server, url)
        starts = campaign.next_round()
        dashboard = Child.start(
            "dashboard",
            ["dashboard", "--server", url, "--port", str(args.dashboard_port), "--follow",
             "--study", campaign.names[tasks[0]]],
        )  # fmt: skip
        children.append(dashboard)
        dashboard_url = _wait_for_dashboard(dashboard)
        _banner(url, dashboard_url, log)
        reminded = time.monotonic()
        while True:
            workers = [Child.start(name, argv) for name, argv in starts]
            children.extend(workers)
            print(f"[demo] {', '.join(campaign.names.values())} (seed {campaign.seed})", flush=True)
            while any(w.running() for w in workers):
                if not server.running() or not dashboard.running():
                    raise DemoError("the server or the dashboard stopped while the workers ran")
                if time.monotonic() - reminded > args.remind:
                    _banner(url, dashboard_url, log, campaign.progress())
                    reminded = time.monotonic()
                time.sleep(0.5)
            codes = [w.process.returncode for w in workers]
            for w in workers:
                children.remove(w)
            if args.episodes is not None or any(code != 0 for code in codes):
                break
            starts = campaign.next_round()
        print(
            f"[demo] workers finished (exit codes {codes}); server and dashboard stay up: "
            f"Ctrl-C to stop",
            flush=True,
        )
        _banner(url, dashboard_url, log, campaign.progress())
        while server.running() and dashboard.running():
            time.sleep(0.5)
        raise DemoError("the server or the dashboard stopped")
    except KeyboardInterrupt:
        print("[demo] stopping", flush=True)
    except (DemoError, MeritAPIError, ServerUnreachableError) as error:
        print(f"[demo] {error}", file=sys.stderr, flush=True)
        status = 1
    finally:
        reached = campaign.progress() if children and children[0].running() else []
        # Workers first (they may be telling a trial), the server last.
        for child in reversed(children):
            code = child.stop()
            print(f"[demo] {child.name} stopped (exit code {code})", flush=True)
        if reached:
            print(f"[demo] the trials stay in {args.db}: {'; '.join(reached)}", flush=True)
    return status
