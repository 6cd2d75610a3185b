"""`merit serve`: upgrade the database, then run the API under uvicorn."""

from __future__ import annotations

import argparse
import copy
import os
import sys
from typing import Any

from pydantic import ValidationError
from sqlalchemy.exc import SQLAlchemyError

from app.db import normalize_url, upgrade_database
from app.settings import MAX_LEASE_SECONDS, ServerSettings

GRACEFUL_SHUTDOWN_S = 10


# Each setting's flag, for the messages about a value the settings refuse.
_FLAGS = {
    "db": "--db",
    "token": "--token",
    "lease_seconds": "--lease-seconds",
    "model_processes": "--model-processes",
    "blas_threads": "--blas-threads",
}


def server_settings(args: argparse.Namespace) -> ServerSettings:
    """Gives the server's settings, read once: each flag given, else its `MERIT_*` variable,
    else the default; ValueError with a sentence per value they refuse."""
    given = {
        "db": normalize_url(args.db),
        "token": args.token,
        "lease_seconds": args.lease_seconds,
        "model_processes": args.model_processes,
        "blas_threads": args.blas_threads,
    }
    try:
        return ServerSettings(**{k: v for k, v in given.items() if v is not None})
    except ValidationError as error:
        problems = []
        for e in error.errors():
            field = str(e["loc"][0]) if e["loc"] else ""
            where = f"{_FLAGS.get(field, field)} (or MERIT_{field.upper()})"
            if field == "lease_seconds":
                problems.append(
                    f"{where} must be above 0 and at most {MAX_LEASE_SECONDS:g} (about 3 "
                    f"years), got {e.get('input')}"
                )
            else:
                problems.append(f"{where}: {e['msg']}, got {e.get('input')!r}")
        raise ValueError("; ".join(problems)) from None


def run(args: argparse.Namespace) -> int:
    """Runs the server until interrupted; gives the process's exit code."""
    import uvicorn

    if args.workers < 1:
        print("merit serve: --workers must be at least 1", file=sys.stderr)
        return 2
    try:
        settings = server_settings(args)
    except ValueError as error:
        print(f"merit serve: {error}", file=sys.stderr)
        return 2
    url = settings.db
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
    os.environ["MERIT_LEASE_SECONDS"] = repr(settings.lease_seconds)
    os.environ["MERIT_MODEL_PROCESSES"] = str(settings.model_processes)
    os.environ["MERIT_BLAS_THREADS"] = str(settings.blas_threads)
    if settings.token:
        os.environ["MERIT_TOKEN"] = settings.token
    else:
        os.environ.pop("MERIT_TOKEN", None)
    if args.workers > 1:
        os.environ["MERIT_SUPERVISOR_PID"] = str(os.getpid())
    else:
        os.environ.pop("MERIT_SUPERVISOR_PID", None)
    shown = "0.0.0.0" if args.host in ("", "0.0.0.0") else args.host
    print(
        f"Merit serving on http://{shown}:{args.port} (API docs at /docs), database {args.db}, "
        f"{'token required' if settings.token else 'no token'}, {args.workers} worker(s)",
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
