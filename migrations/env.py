"""Alembic environment: runs the revisions on the connection `app.db.upgrade_database` passes,
or on `sqlalchemy.url` (or `MERIT_DB`) when Alembic is run from the command line."""

from __future__ import annotations

import os

from alembic import context

from app.db import make_engine
from app.models import Base

config = context.config
target_metadata = Base.metadata


def _run(connection: object) -> None:
    # render_as_batch: SQLite cannot ALTER most things, so Alembic copies the table instead.
    context.configure(
        connection=connection,  # type: ignore[arg-type]
        target_metadata=target_metadata,
        render_as_batch=True,
        compare_type=True,
    )
    with context.begin_transaction():
        context.run_migrations()


def run_migrations_online() -> None:
    """Runs the revisions against a live database."""
    connection = config.attributes.get("connection")
    if connection is not None:
        _run(connection)
        return
    url = os.environ.get("MERIT_DB") or config.get_main_option("sqlalchemy.url")
    if not url:
        raise RuntimeError("no database: set MERIT_DB or sqlalchemy.url in alembic.ini")
    engine = make_engine(url)
    try:
        with engine.begin() as live:
            _run(live)
    finally:
        engine.dispose()


if context.is_offline_mode():
    raise RuntimeError("offline (--sql) migrations are not supported; run against a database")
run_migrations_online()
