"""A cheap worker process for the load and fault tests: ask, "run", tell, through MeritClient.

`python -m tests.reliability.worker_loop --server URL --study S --episodes N --log FILE` runs N
episodes of a smooth 2-D objective and appends one JSON line per event to FILE, flushed and
fsynced before it goes on, so that a test can trust the log even after killing this process:

- `{"event": "asked", "trial_id", "params"}` once the server answered the ask;
- `{"event": "told", "trial_id", "reward"}` once the server acknowledged the tell;
- `{"event": "status", "codes": {...}}` at the end: every HTTP status the server answered;
- `{"event": "error", "message"}` when the loop stops on an error.

Like `merit worker`, it imports no part of the server: it is a client on another machine.
"""

from __future__ import annotations

import argparse
import json
import os
import sys
import time
from collections import Counter
from collections.abc import Sequence
from pathlib import Path
from typing import Any

import httpx
import numpy as np

from app.client import MeritClient

PARAMETERS = [{"name": "x", "low": 0.0, "high": 1.0}, {"name": "y", "low": -2.0, "high": 2.0}]
# Fixed hyperparameters and a short mode search: these tests measure the service, and an ask
# with fitted hyperparameters costs seconds on a busy 2-core machine (about 0.1 s with these).
CHEAP_SETTINGS = {"preset": "quick", "n_initial": 8}


def reward_of(params: dict[str, float], rng: np.random.Generator) -> float:
    """Gives a noisy return in [0, 1] with its peak at x=0.6, y=0.5 (noise width 0.02)."""
    clean = 1.0 / (1.0 + 4 * (params["x"] - 0.6) ** 2 + 0.25 * (params["y"] - 0.5) ** 2)
    return float(np.clip(clean + rng.uniform(-0.01, 0.01), 0.0, 1.0))


class EventLog:
    """Appends JSON lines that survive a SIGKILL of this process right after they are written."""

    def __init__(self, path: Path) -> None:
        self._file = path.open("a", encoding="utf-8")

    def write(self, **event: Any) -> None:
        """Writes one event and forces it to disk."""
        self._file.write(json.dumps(event) + "\n")
        self._file.flush()
        os.fsync(self._file.fileno())

    def close(self) -> None:
        """Closes the file."""
        self._file.close()


def read_events(path: Path) -> list[dict[str, Any]]:
    """Gives the events of a log (a torn last line, from a kill mid-write, is left out)."""
    events = []
    for line in path.read_text(encoding="utf-8").splitlines():
        try:
            events.append(json.loads(line))
        except json.JSONDecodeError:
            continue
    return events


def parse_args(argv: Sequence[str]) -> argparse.Namespace:
    """Gives the options of one worker."""
    parser = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    parser.add_argument("--server", required=True)
    parser.add_argument("--study", required=True)
    parser.add_argument("--episodes", type=int, default=10)
    parser.add_argument("--seed", type=int, default=0)
    parser.add_argument("--name", default=None)
    parser.add_argument("--token", default=None)
    parser.add_argument("--log", type=Path, required=True, help="JSON-lines event log")
    parser.add_argument("--retries", type=int, default=5, help="client retries per call")
    parser.add_argument(
        "--episode-seconds", type=float, default=0.0, help="how long each episode 'runs'"
    )
    return parser.parse_args(argv)


def main(argv: Sequence[str] | None = None) -> int:
    """Runs the worker; gives 0 when every episode was told, 1 on an error."""
    args = parse_args(sys.argv[1:] if argv is None else argv)
    rng = np.random.default_rng(args.seed)
    name = args.name or f"w{os.getpid()}"
    log = EventLog(args.log)
    codes: Counter[int] = Counter()

    def count(response: httpx.Response) -> None:
        codes[response.status_code] += 1

    client = MeritClient(args.server, token=args.token, retries=args.retries)
    # Every answer, retried ones included: a 5xx that a retry hid still counts.
    client._http.event_hooks["response"].append(count)
    try:
        for _ in range(args.episodes):
            asked = client.ask(args.study, worker=name)
            log.write(event="asked", trial_id=asked["trial_id"], params=asked["params"])
            if args.episode_seconds:
                time.sleep(args.episode_seconds)
            reward = reward_of(asked["params"], rng)
            told = client.tell(args.study, asked["trial_id"], reward)
            log.write(event="told", trial_id=told["id"], reward=told["reward"])
    except Exception as error:
        log.write(event="error", message=f"{type(error).__name__}: {error}")
        return 1
    finally:
        log.write(event="status", codes={str(k): v for k, v in sorted(codes.items())})
        log.close()
        client.close()
    return 0


if __name__ == "__main__":
    sys.exit(main())
