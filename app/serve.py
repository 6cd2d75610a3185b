"""`merit serve`: upgrade the database, then run the API under uvicorn."""

from __future__ import annotations

import argparse
import copy
import os
import sys
from typing import Any

from sqlalchemy.exc import SQLAlchemyError

from app.db import normalize_url, upgrade_database
from app.settings import MAX_LEASE_SECONDS

GRACEFUL_SHUTDOWN_S = 10


def run(args: argparse.Namespace) -> int:
    """Runs the server until interrupted; gives the process's exit code."""
    import uvicorn

    url = normalize_url(args.db)
    if args.workers < 1:
        print("merit serve: --workers must be at least 1", file=sys.stderr)
        return 2
    if not 1 <= args.model_processes <= 64:
        print("merit serve: --model-processes must be between 1 and 64", file=sys.stderr)
        return 2
    if not 0 < args.lease_seconds <= MAX_LEASE_SECONDS:  # NaN fails this too
        print(
            f"merit serve: --lease-seconds must be above 0 and at most {MAX_LEASE_SECONDS:g} "
            f"(about 3 years), got {args.lease_seconds}",
            file=sys.stderr,
        )
        return 2
    try:
        upgrade_database(url)
    except (SQLAlchemyError, ValueError) as error:
        print(
            f"merit serve: cannot open the database {args.db!r}: {error}\n"
            "check the --db URL (or MERIT_DB) and that the database server is running",
            file=sys.stderr,
        )
        return 2
    # Each uvicorn worker process builds the app from these (app.main:create_app).
    os.environ["MERIT_DB"] = url
    os.environ["MERIT_LEASE_SECONDS"] = repr(float(args.lease_seconds))
    os.environ["MERIT_MODEL_PROCESSES"] = str(args.model_processes)
    if args.token:
        os.environ["MERIT_TOKEN"] = args.token
    else:
        os.environ.pop("MERIT_TOKEN", None)
    if args.workers > 1:
        os.environ["MERIT_SUPERVISOR_PID"] = str(os.getpid())
    else:
        os.environ.pop("MERIT_SUPERVISOR_PID", None)
    shown = "0.0.0.0" if args.host in ("", "0.0.0.0") else args.host
    print(
        f"Merit serving on http://{shown}:{args.port} (API docs at /docs), database {args.db}, "
        f"{'token required' if args.token else 'no token'}, {args.workers} worker(s)",
        flush=True,
    )
    uvicorn.run(
        "app.main:create_app",
        factory=True,
        host=args.host,
        port=args.port,
        workers=args.workers,
        log_level=args.log_level,
        log_config=_log_config(args.log_level),
        # Requests under way get this long to finish on SIGTERM: an ask on a study with costly
        # settings may otherwise hold the shutdown for its whole search deadline.
        timeout_graceful_shutdown=GRACEFUL_SHUTDOWN_S,
    )
    return 0


def _log_config(level: str) -> dict[str, Any]:
    """Gives uvicorn's logging configuration with Merit's own loggers ("merit.*") added, at
    the same level and through the same handler (so `--log-level debug` shows the asks'
    batches)."""
    from uvicorn.config import LOGGING_CONFIG

    config: dict[str, Any] = copy.deepcopy(LOGGING_CONFIG)
    numeric = "DEBUG" if level == "trace" else level.upper()
    config["loggers"]["merit"] = {"handlers": ["default"], "level": numeric, "propagate": False}
    return config
