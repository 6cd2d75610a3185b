"""A real `merit dashboard` in its own process, for the tests that reach it over HTTP."""

from __future__ import annotations

import re
import signal
import subprocess
import sys
import time

import pytest

from tests.conftest import REPO, free_port


def start_dashboard(server_url: str, *options: str) -> tuple[str, subprocess.Popen[str]]:
    """Starts `merit dashboard` on the server (polling every 0.5 s); gives its URL and process."""
    port = free_port()
    process = subprocess.Popen(
        [sys.executable, "-m", "app.cli", "dashboard", "--server", server_url,
         "--port", str(port), "--interval", "0.5", *options],
        cwd=REPO,
        stdout=subprocess.PIPE,
        stderr=subprocess.STDOUT,
        text=True,
        start_new_session=True,
    )  # fmt: skip
    assert process.stdout is not None
    seen: list[str] = []
    deadline = time.monotonic() + 60
    while time.monotonic() < deadline:
        line = process.stdout.readline()
        if not line and process.poll() is not None:
            break
        seen.append(line)
        match = re.search(r"dashboard at (http://\S+)", line)
        if match:
            return match.group(1), process
    process.kill()
    pytest.fail("merit dashboard printed no URL:\n" + "".join(seen))


def stop_dashboard(process: subprocess.Popen[str]) -> None:
    """Stops the dashboard with SIGINT; fails the test unless it stops cleanly."""
    process.send_signal(signal.SIGINT)
    assert process.wait(timeout=20) == 0, "merit dashboard did not stop cleanly on SIGINT"
