"""`merit demo`: the server, the live dashboard and a MuJoCo worker, as child processes.

Each part runs as `python -m app.cli …`, so this module imports neither viser nor mujoco nor
the worker: the demo is only a supervisor. It prints the URLs, lets the worker run its
episodes, keeps server and dashboard up until Ctrl-C (or SIGTERM), then stops every child —
workers first, the server last — with SIGINT, then SIGTERM, then SIGKILL if one hangs.
"""

from __future__ import annotations

import argparse
import os
import re
import signal
import subprocess
import sys
import threading
import time
from collections.abc import Sequence
from dataclasses import dataclass, field
from typing import IO

import httpx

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
    def start(cls, name: str, argv: Sequence[str]) -> Child:
        """Start ``python -m app.cli ARGV`` in its own session and give the child."""
        process = subprocess.Popen(
            [sys.executable, "-m", "app.cli", *argv],
            stdout=subprocess.PIPE,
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
        assert process.stdout is not None
        child._thread = threading.Thread(target=child._copy, args=(process.stdout,), daemon=True)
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
        try:
            if httpx.get(f"{url}/v1/health", timeout=2.0).status_code == 200:
                return
        except httpx.TransportError:
            pass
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


def _worker_argv(task: str, url: str, args: argparse.Namespace) -> list[str]:
    """Give the `merit worker` arguments for one task of the demo."""
    return [
        "worker",
        task,
        "--server",
        url,
        "--episodes",
        str(args.episodes),
        "--seed",
        str(args.seed),
    ]


def _interrupt(signum: int, frame: object) -> None:
    """Turn SIGTERM into KeyboardInterrupt, so both end the demo the same clean way."""
    raise KeyboardInterrupt


def run(args: argparse.Namespace) -> int:
    """Run the demo until Ctrl-C; give the exit status (0 after a clean stop)."""
    signal.signal(signal.SIGTERM, _interrupt)
    url = f"http://127.0.0.1:{args.port}"
    tasks = ["pd", "grasp"] if args.task == "both" else [args.task]
    children: list[Child] = []
    status = 0
    try:
        server = Child.start("server", ["serve", "--db", args.db, "--port", str(args.port)])
        children.append(server)
        _wait_for_server(server, url)
        dashboard = Child.start(
            "dashboard",
            ["dashboard", "--server", url, "--port", str(args.dashboard_port), "--study", tasks[0]],
        )
        children.append(dashboard)
        dashboard_url = _wait_for_dashboard(dashboard)
        print(
            f"\n  server     {url}\n  API docs   {url}/docs\n  dashboard  {dashboard_url}\n",
            flush=True,
        )
        workers = [Child.start(f"worker-{task}", _worker_argv(task, url, args)) for task in tasks]
        children.extend(workers)
        while any(w.running() for w in workers):
            if not server.running() or not dashboard.running():
                raise DemoError("the server or the dashboard stopped while the workers ran")
            time.sleep(0.5)
        codes = [w.process.returncode for w in workers]
        print(
            f"[demo] workers finished (exit codes {codes}); server and dashboard stay up: "
            f"Ctrl-C to stop",
            flush=True,
        )
        while server.running() and dashboard.running():
            time.sleep(0.5)
        raise DemoError("the server or the dashboard stopped")
    except KeyboardInterrupt:
        print("[demo] stopping", flush=True)
    except DemoError as error:
        print(f"[demo] {error}", file=sys.stderr, flush=True)
        status = 1
    finally:
        # Workers first (they may be telling a trial), the server last.
        for child in reversed(children):
            code = child.stop()
            print(f"[demo] {child.name} stopped (exit code {code})", flush=True)
    return status
