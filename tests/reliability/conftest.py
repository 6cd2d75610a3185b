"""Helpers of the reliability tests: worker fleets as OS processes and database dumps."""

from __future__ import annotations

import os
import subprocess
import sys
import time
from collections.abc import Iterator
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import pytest
from sqlalchemy import create_engine, text

from tests.conftest import REPO
from tests.reliability.worker_loop import read_events

FLEET_TIMEOUT_S = 240.0


@dataclass
class Fleet:
    """Worker processes (tests/reliability/worker_loop.py) and their event logs."""

    folder: Path
    processes: list[subprocess.Popen[bytes]] = field(default_factory=list)
    logs: list[Path] = field(default_factory=list)

    def start(self, server: str, study: str, count: int, episodes: int, **options: Any) -> None:
        """Starts `count` workers on the study, each for `episodes` episodes."""
        env = dict(os.environ)
        env["PYTHONPATH"] = os.pathsep.join(filter(None, [str(REPO), env.get("PYTHONPATH")]))
        for _ in range(count):
            index = len(self.processes)
            log = self.folder / f"worker-{index}.jsonl"
            command = [sys.executable, "-m", "tests.reliability.worker_loop"]
            command += ["--server", server, "--study", study, "--episodes", str(episodes)]
            command += ["--seed", str(index), "--name", f"w{index}", "--log", str(log)]
            for key, value in options.items():
                command += [f"--{key.replace('_', '-')}", str(value)]
            self.logs.append(log)
            self.processes.append(
                subprocess.Popen(
                    command,
                    cwd=REPO,
                    env=env,
                    stdout=subprocess.DEVNULL,
                    stderr=(self.folder / f"worker-{index}.err").open("wb"),
                )
            )

    def events(self, index: int | None = None) -> list[dict[str, Any]]:
        """Gives the events of one worker, or of all, each tagged with its worker index."""
        found = []
        for i, log in enumerate(self.logs):
            if (index is None or i == index) and log.exists():
                found += [{**e, "worker": i} for e in read_events(log)]
        return found

    def told_count(self) -> int:
        """Gives how many tells the server has acknowledged so far, over all workers."""
        return sum(e["event"] == "told" for e in self.events())

    def wait(self, timeout: float = FLEET_TIMEOUT_S) -> list[int]:
        """Gives every worker's exit code once all have exited; fails on a timeout."""
        deadline = time.monotonic() + timeout
        for process in self.processes:
            try:
                process.wait(timeout=max(0.1, deadline - time.monotonic()))
            except subprocess.TimeoutExpired:
                pytest.fail(f"workers still running after {timeout} s:\n{self.errors()}")
        return [p.returncode for p in self.processes]

    def errors(self) -> str:
        """Gives the workers' error events and stderr, for failure messages."""
        lines = [str(e) for e in self.events() if e["event"] == "error"]
        for err in sorted(self.folder.glob("worker-*.err")):
            content = err.read_text(errors="replace").strip()
            if content:
                lines.append(f"{err.name}: {content[-2000:]}")
        return "\n".join(lines)

    def status_codes(self) -> dict[int, int]:
        """Gives how often each HTTP status was answered, over all workers."""
        total: dict[int, int] = {}
        for event in self.events():
            if event["event"] == "status":
                for code, count in event["codes"].items():
                    total[int(code)] = total.get(int(code), 0) + count
        return total

    def stop(self) -> None:
        """Kills any worker still running."""
        for process in self.processes:
            if process.poll() is None:
                process.kill()
                process.wait(timeout=10)


@pytest.fixture
def fleet(tmp_path: Path) -> Iterator[Fleet]:
    """Gives an empty fleet of worker processes, killed at the end of the test."""
    folder = tmp_path / "fleet"
    folder.mkdir()
    started = Fleet(folder)
    yield started
    started.stop()


def dump_database(url: str) -> dict[str, list[tuple[Any, ...]]]:
    """Gives every row of the studies and trials tables, in id order (for before/after checks)."""
    engine = create_engine(url)
    try:
        with engine.connect() as connection:
            return {
                table: [
                    tuple(row)
                    for row in connection.execute(text(f"SELECT * FROM {table} ORDER BY id"))
                ]
                for table in ("studies", "trials")
            }
    finally:
        engine.dispose()
