"""`merit demo` end to end: it starts the three parts, prints the URLs, keeps the server's log
out of the terminal, starts a new study per run and per round of its campaign, and stops them
all."""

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


def _start_demo(
    tmp_path: Path, *options: str, db: str = "demo.db"
) -> tuple[subprocess.Popen[str], int, int]:
    """Start `merit demo OPTIONS` on free ports in its own session; give it and its ports."""
    port, dashboard_port = free_port(), free_port()
    env = {k: v for k, v in os.environ.items() if not k.startswith("MERIT_")}
    env["PYTHONPATH"] = str(REPO)
    demo = subprocess.Popen(
        [sys.executable, "-m", "app.cli", "demo", "--db", f"sqlite:///{tmp_path / db}",
         "--port", str(port), "--dashboard-port", str(dashboard_port), "--pace", "0", *options],
        cwd=tmp_path,
        env=env,
        stdout=subprocess.PIPE,
        stderr=subprocess.STDOUT,
        text=True,
        start_new_session=True,
    )  # fmt: skip
    return demo, port, dashboard_port


class _Output:
    """The demo's output, read by a thread, waited on line by line."""

    def __init__(self, demo: subprocess.Popen[str]) -> None:
        self.demo, self.lines, self.seen = demo, queue.Queue[str](), list[str]()
        stdout = demo.stdout
        assert stdout is not None

        def read() -> None:
            for line in stdout:
                self.lines.put(line)

        threading.Thread(target=read, daemon=True).start()

    def wait_for(self, text: str) -> None:
        deadline = time.monotonic() + STARTUP_S
        while not any(text in line for line in self.seen):
            assert time.monotonic() < deadline, f"no {text!r} in:\n{self.text}"
            assert self.demo.poll() is None or not self.lines.empty(), "demo exited:\n" + self.text
            with contextlib.suppress(queue.Empty):
                self.seen.append(self.lines.get(timeout=1.0))

    @property
    def text(self) -> str:
        return "".join(self.seen)


def _stop(demo: subprocess.Popen[str], output: _Output) -> None:
    demo.send_signal(signal.SIGINT)
    code = demo.wait(timeout=60)
    with contextlib.suppress(AssertionError):
        output.wait_for("trials stay in")
    assert code == 0, output.text


def test_demo_prints_the_urls_runs_the_worker_and_stops_every_child(tmp_path):
    demo, port, dashboard_port = _start_demo(tmp_path, "--episodes", "2")
    output = _Output(demo)
    try:
        output.wait_for("workers finished (exit codes [0])")
        text = output.text
        assert f"server     http://127.0.0.1:{port}" in text
        assert f"API docs   http://127.0.0.1:{port}/docs" in text
        assert f"dashboard  http://127.0.0.1:{dashboard_port}" in text
        pids = [int(p) for p in re.findall(r"started \S+ \(pid (\d+)\)", text)]
        assert len(pids) == 3  # server, dashboard, PD worker
        # The parts stay up after the worker: the API has the run's own study, the page answers.
        study = httpx.get(f"http://127.0.0.1:{port}/v1/studies/pd-1", timeout=10).json()
        assert study["counts"]["complete"] == 2
        assert httpx.get(f"http://127.0.0.1:{dashboard_port}", timeout=10).status_code == 200
        # The URLs again at the end, with the study's progress.
        output.wait_for("study pd-1: 2 episodes")
        # The server's access log is in its file, not in the terminal.
        log = (tmp_path / "merit-demo-server.log").read_text()
        assert "/v1/studies" in log
        assert "GET /v1/" not in output.text and "POST /v1/" not in output.text
    finally:
        _stop(demo, output)
    assert not [pid for pid in pids if _alive(pid)], "children left running after Ctrl-C"

    # A second run on the same database starts a study of its own.
    demo, port, _ = _start_demo(tmp_path, "--episodes", "1")
    output = _Output(demo)
    try:
        output.wait_for("workers finished (exit codes [0])")
        names = [s["name"] for s in httpx.get(f"http://127.0.0.1:{port}/v1/studies").json()]
        assert names == ["pd-1", "pd-2"]
    finally:
        _stop(demo, output)


def test_the_endless_campaign_starts_a_new_study_with_a_fresh_seed(tmp_path):
    demo, port, _ = _start_demo(tmp_path, "--episodes-per-study", "2", "--seed", "5")
    output = _Output(demo)
    try:
        output.wait_for("pd-3 (seed 7)")
        studies = httpx.get(f"http://127.0.0.1:{port}/v1/studies", timeout=10).json()
        by_name = {s["name"]: s for s in studies}
        assert by_name["pd-1"]["counts"]["complete"] == 2
        assert by_name["pd-2"]["counts"]["complete"] == 2
        # Fresh seeds, so other initial gains: the first trials of the two studies differ.
        first = [
            httpx.get(f"http://127.0.0.1:{port}/v1/studies/{n}/trials", timeout=10).json()[0]
            for n in ("pd-1", "pd-2")
        ]
        assert first[0]["params"] != first[1]["params"]
        assert "workers finished" not in output.text  # it goes on
    finally:
        _stop(demo, output)


def test_the_parts_of_a_killed_demo_stop_by_themselves(tmp_path):
    demo, _, _ = _start_demo(tmp_path, "--episodes", "1000")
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
