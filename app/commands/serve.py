"""`merit serve` and `merit db upgrade`: the server and its database."""

from __future__ import annotations

import argparse
import os
import sys

from app.commands import Subcommands


def _serve(args: argparse.Namespace) -> int:
    from app.serve import run

    return run(args)


def _db(args: argparse.Namespace) -> int:
    from sqlalchemy.exc import SQLAlchemyError

    from app.db import upgrade_database

    try:
        upgrade_database(args.db)
    except (SQLAlchemyError, ValueError) as error:
        print(f"merit db upgrade: cannot upgrade {args.db!r}: {error}", file=sys.stderr)
        return 2
    print(f"database at {args.db} is at the newest revision")
    return 0


def add_parsers(sub: Subcommands) -> None:
    """Adds `serve` and `db` to the `merit` command's subparsers."""
    default_db = os.environ.get("MERIT_DB", "sqlite:///merit.db")
    db_help = (
        "database URL: sqlite:///FILE (WAL mode) or postgresql+psycopg://USER@HOST/DB "
        "(default: %(default)s, or MERIT_DB)"
    )
    serve = sub.add_parser(
        "serve",
        help="run the REST server (upgrades the database first)",
        description=(
            "Run Merit's REST API (docs at /docs) under uvicorn. The database is upgraded to the "
            "newest schema first; every told trial is committed before it is acknowledged."
        ),
    )
    serve.add_argument("--db", default=default_db, help=db_help)
    serve.add_argument(
        "--host",
        default=os.environ.get("MERIT_HOST", "127.0.0.1"),
        help="address to bind; 0.0.0.0 for every interface (default: %(default)s)",
    )
    serve.add_argument(
        "--port",
        type=int,
        default=int(os.environ.get("MERIT_PORT", "8000")),
        help="TCP port (default: %(default)s)",
    )
    serve.add_argument(
        "--token",
        default=None,
        help="require 'Authorization: Bearer TOKEN' on every endpoint but /v1/health (default: "
        "MERIT_TOKEN, which `ps` does not show, else none)",
    )
    serve.add_argument(
        "--workers",
        type=int,
        default=1,
        help="uvicorn worker processes; asks stay serialised across them (default: 1)",
    )
    serve.add_argument(
        "--lease-seconds",
        type=float,
        default=None,
        help="how long an asked trial stays pending without a heartbeat, in seconds, at most 1e8 "
        "(default: MERIT_LEASE_SECONDS, else 900)",
    )
    serve.add_argument(
        "--model-processes",
        type=int,
        default=None,
        help="model processes per server process (default: MERIT_MODEL_PROCESSES, else 2): a "
        "study whose settings make each ask cost seconds holds one, the others serve the "
        "other studies",
    )
    serve.add_argument(
        "--blas-threads",
        type=int,
        default=None,
        help="BLAS threads each study's optimizer computes on, 1 to 64 (default: "
        "MERIT_BLAS_THREADS, else 1): its matrices are small, and more threads mostly spin",
    )
    serve.add_argument(
        "--log-level",
        default="info",
        choices=["critical", "error", "warning", "info", "debug", "trace"],
        help="uvicorn's log level (default: %(default)s)",
    )
    serve.set_defaults(handler=_serve)

    db = sub.add_parser("db", help="database maintenance")
    db_sub = db.add_subparsers(dest="db_command", required=True, metavar="ACTION")
    upgrade = db_sub.add_parser("upgrade", help="upgrade the schema to the newest revision")
    upgrade.add_argument("--db", default=default_db, help=db_help)
    upgrade.set_defaults(handler=_db)
