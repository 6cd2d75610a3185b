"""The `merit` command: one entry point whose subcommands import only what they need.

`merit serve` must not import mujoco and `merit worker` must not import SQLAlchemy, so every
handler imports its module inside the function that runs it. The subcommands' parsers and
handlers are in `app.commands` (serve and db, studies, worker/dashboard/demo, bench).
"""

from __future__ import annotations

import argparse
import os
import signal
import sys
import threading
import time
from collections.abc import Sequence

from app.commands import DEFAULT_SERVER, bench, run, serve, studies
from app.commands.bench import BENCHMARKS

__all__ = ["BENCHMARKS", "DEFAULT_SERVER", "build_parser", "main"]

# Set by `merit demo` for its children: the pid of the demo, whose death ends them too.
PARENT_ENV = "MERIT_PARENT_PID"
PARENT_CHECK_S = 1.0
PARENT_GONE_GRACE_S = 10.0


def build_parser() -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(
        prog="merit",
        description=(
            "Merit tunes a robot's parameters with few, safe trials: a Gaussian-process model "
            "of the return and the mode search of Kroemer & Peters (2011) over its upper "
            "confidence bound, served over HTTP to workers that run the episodes."
        ),
    )
    sub = parser.add_subparsers(dest="command", required=True, metavar="COMMAND")

    serve.add_parsers(sub)  # serve, db
    run.add_worker(sub)
    studies.add_parsers(sub)
    run.add_dashboard(sub)
    run.add_demo(sub)
    bench.add_parsers(sub)
    return parser


def _follow_parent() -> None:
    """Ends this process once the `merit demo` that started it is gone (a SIGKILLed demo
    cannot stop its children): SIGTERM to itself, so each part stops as on Ctrl-C, then an
    exit if that did not end it."""
    text = os.environ.get(PARENT_ENV, "")
    if not text.isdigit() or os.getppid() != int(text):
        return  # not started by a demo, or that demo is not our parent
    parent = int(text)

    def watch() -> None:
        while os.getppid() == parent:
            time.sleep(PARENT_CHECK_S)
        os.kill(os.getpid(), signal.SIGTERM)
        time.sleep(PARENT_GONE_GRACE_S)
        os._exit(1)

    threading.Thread(target=watch, name="merit-follow-parent", daemon=True).start()


def main(argv: Sequence[str] | None = None) -> int:
    _follow_parent()
    args = build_parser().parse_args(argv)
    try:
        return int(args.handler(args) or 0)
    except KeyboardInterrupt:
        print("interrupted", file=sys.stderr)
        return 130


if __name__ == "__main__":
    sys.exit(main())
