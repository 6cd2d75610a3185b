"""`merit demo` end to end: it starts the three parts, prints the URLs and stops them all."""

from __future__ import annotations

import contextlib
import os
import queue
import re
import signal
import subprocess
import sys
import threading
import time
from pathlib import Path

import httpx

from tests.conftest import REPO, free_port

STARTUP_S = 120.0


def _alive(pid: int) -> bool:
    """Give whether a process with this pid still exists (and is not a zombie)."""
    try:
        state = Path(f"/proc/{pid}/stat").read_text().split(")")[-1].split()[0]
    except (FileNotFoundError, ProcessLookupError):
        return False
    return state != "Z"


def _start_demo(tmp_path: Path, episodes: int) -> tuple[subprocess.Popen[str], int, int]:
    """Start `merit demo` on free ports in its own session; give it and its two ports."""
    port, dashboard_port = free_port(), free_port()
    env = {k: v for k, v in os.environ.items() if not k.startswith("MERIT_")}
    env["PYTHONPATH"] = str(REPO)
    demo = subprocess.Popen(
        [sys.executable, "-m", "app.cli", "demo", "--db", f"sqlite:///{tmp_path / 'demo.db'}",
         "--port", str(port), "--dashboard-port", str(dashboard_port), "--episodes", str(episodes)],
        cwd=tmp_path,
        env=env,
        stdout=subprocess.PIPE,
        stderr=subprocess.STDOUT,
        text=True,
        start_new_session=True,
    )  # fmt: skip
    return demo, port, dashboard_port


def test_demo_prints_the_urls_runs_the_worker_and_stops_every_child(tmp_path):
    demo, port, dashboard_port = _start_demo(tmp_path, episodes=2)
    lines: queue.Queue[str] = queue.Queue()
    stdout = demo.stdout
    assert stdout is not None

    def read() -> None:
        for line in stdout:
            lines.put(line)

    threading.Thread(target=read, daemon=True).start()
    seen: list[str] = []

    def wait_for(text: str) -> None:
        deadline = time.monotonic() + STARTUP_S
        while not any(text in line for line in seen):
            assert time.monotonic() < deadline, f"no {text!r} in:\n{''.join(seen)}"
            assert demo.poll() is None or not lines.empty(), "demo exited:\n" + "".join(seen)
            with contextlib.suppress(queue.Empty):
                seen.append(lines.get(timeout=1.0))

    try:
        wait_for("workers finished (exit codes [0])")
        output = "".join(seen)
        assert f"server     http://127.0.0.1:{port}" in output
        assert f"API docs   http://127.0.0.1:{port}/docs" in output
        assert f"dashboard  http://127.0.0.1:{dashboard_port}" in output
        pids = [int(p) for p in re.findall(r"started \S+ \(pid (\d+)\)", output)]
        assert len(pids) == 3  # server, dashboard, PD worker
        # The parts stay up after the worker: the API has the PD study, the page answers.
        study = httpx.get(f"http://127.0.0.1:{port}/v1/studies/pd", timeout=10).json()
        assert study["counts"]["complete"] == 2
        assert httpx.get(f"http://127.0.0.1:{dashboard_port}", timeout=10).status_code == 200
    finally:
        demo.send_signal(signal.SIGINT)
        code = demo.wait(timeout=60)
    assert code == 0, "".join(seen)
    assert not [pid for pid in pids if _alive(pid)], "children left running after Ctrl-C"


def test_the_parts_of_a_killed_demo_stop_by_themselves(tmp_path):
    demo, _, _ = _start_demo(tmp_path, episodes=1000)
    assert demo.stdout is not None
    output, pids = [], []
    deadline = time.monotonic() + STARTUP_S
    for line in demo.stdout:
        output.append(line)
        pids += [int(p) for p in re.findall(r"started \S+ \(pid (\d+)\)", line)]
        if len(pids) == 3 or time.monotonic() > deadline:
            break
    assert len(pids) == 3, "".join(output)
    demo.kill()  # SIGKILL: the demo cannot stop its children
    demo.wait(timeout=10)
    deadline = time.monotonic() + 60
    while any(_alive(p) for p in pids) and time.monotonic() < deadline:
        time.sleep(0.5)
    assert not [p for p in pids if _alive(p)], "parts left running after the demo was killed"
