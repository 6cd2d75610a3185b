"""Database access: engines tuned per backend, one session context, and schema upgrades.

SQLite (the embedded default) runs in WAL mode with a busy timeout, and a write session starts
with `BEGIN IMMEDIATE` so two writers queue instead of failing halfway. PostgreSQL runs the same
code; writers that must be serialised lock a row with `SELECT ... FOR UPDATE`.
"""

from __future__ import annotations

import contextlib
import threading
from collections.abc import Iterator
from contextlib import contextmanager
from pathlib import Path
from typing import Any

from sqlalchemy import Engine, create_engine, event, text
from sqlalchemy.engine import make_url
from sqlalchemy.exc import IntegrityError
from sqlalchemy.orm import Session, sessionmaker

from app.errors import ConflictError

# Seconds a SQLite writer waits for the lock before giving up; asks hold it only briefly.
SQLITE_BUSY_TIMEOUT_S = 60.0
# One connection per threadpool worker (anyio's default is 40 threads) so no request waits
# for a connection while another holds one.
POOL_SIZE = 5
POOL_MAX_OVERFLOW = 35
MIGRATIONS_DIR = Path(__file__).resolve().parent.parent / "migrations"
_WRITE_OPTION = "merit_write"
# Key of the PostgreSQL advisory lock that serialises schema upgrades ("merit" in ASCII).
_UPGRADE_LOCK = 0x6D65726974


def normalize_url(url: str) -> str:
    """Gives the URL with the driver this project ships (psycopg 3) made explicit."""
    if url.startswith("postgresql://") or url.startswith("postgres://"):
        return "postgresql+psycopg://" + url.split("://", 1)[1]
    return url


def is_sqlite(url: str) -> bool:
    """Gives whether the URL names a SQLite database."""
    return make_url(normalize_url(url)).get_backend_name() == "sqlite"


def make_engine(url: str) -> Engine:
    """Gives an engine for the URL, with SQLite set up for WAL, busy waits and immediate writes."""
    url = normalize_url(url)
    if not is_sqlite(url):
        return create_engine(
            url, pool_size=POOL_SIZE, max_overflow=POOL_MAX_OVERFLOW, pool_pre_ping=True
        )
    database = make_url(url).database
    if database and database != ":memory:":
        parent = Path(database).expanduser().resolve().parent
        if not parent.is_dir():
            raise ValueError(
                f"the SQLite database {database!r} cannot be created: its folder {parent} does "
                "not exist; create the folder or pass another --db"
            )
    engine = create_engine(
        url,
        connect_args={"timeout": SQLITE_BUSY_TIMEOUT_S, "check_same_thread": False},
        # A SQLite connection is an open file: keep every one, rather than closing the
        # overflow ones after each request and opening them again (with their PRAGMAs).
        pool_size=POOL_SIZE + POOL_MAX_OVERFLOW,
        max_overflow=0,
    )
    _configure_sqlite(engine)
    return engine


def _configure_sqlite(engine: Engine) -> None:
    """Gives SQLite connections WAL, a busy timeout and transactions that SQLAlchemy controls."""

    @event.listens_for(engine, "connect")
    def _on_connect(dbapi_connection: Any, _record: Any) -> None:
        # Let SQLAlchemy emit BEGIN itself (below) instead of pysqlite's implicit, deferred one.
        dbapi_connection.isolation_level = None
        cursor = dbapi_connection.cursor()
        cursor.execute("PRAGMA journal_mode=WAL")
        cursor.execute(f"PRAGMA busy_timeout={int(SQLITE_BUSY_TIMEOUT_S * 1000)}")
        # FULL: an acknowledged tell survives a power cut too, not only a killed process.
        cursor.execute("PRAGMA synchronous=FULL")
        cursor.execute("PRAGMA foreign_keys=ON")
        cursor.close()

    @event.listens_for(engine, "begin")
    def _on_begin(connection: Any) -> None:
        # A deferred transaction that reads, then writes can fail with "database is locked"
        # without waiting; IMMEDIATE takes the write lock up front and waits for it instead.
        immediate = connection.get_execution_options().get(_WRITE_OPTION, False)
        connection.exec_driver_sql("BEGIN IMMEDIATE" if immediate else "BEGIN")


class Database:
    """Gives sessions on one database: reads run concurrently, writes queue on SQLite."""

    def __init__(self, url: str) -> None:
        self.url = normalize_url(url)
        self.engine = make_engine(self.url)
        self.sqlite = is_sqlite(self.url)
        self._read = sessionmaker(self.engine, expire_on_commit=False)
        self._write = sessionmaker(
            self.engine.execution_options(**{_WRITE_OPTION: True}), expire_on_commit=False
        )
        self._writers = threading.Lock()  # SQLite: this process's writers, one at a time

    @contextmanager
    def session(self, write: bool = False) -> Iterator[Session]:
        """Gives a session that commits on success, rolls back on any error, and closes.

        On SQLite the write sessions of this process take turns on a lock first: SQLite's own
        busy handler, which still orders writers of different processes, retries after sleeps
        that grow to 100 ms, so sixteen tells arriving together waited up to 370 ms for a write
        lock held a few milliseconds at a time.
        """
        with self._writers if write and self.sqlite else contextlib.nullcontext():
            session = (self._write if write else self._read)()
            try:
                yield session
                session.commit()
            except IntegrityError as error:
                session.rollback()
                raise ConflictError(
                    f"the change conflicts with stored data: {error.orig}"
                ) from error
            except BaseException:
                session.rollback()
                raise
            finally:
                session.close()

    def dispose(self) -> None:
        """Closes every pooled connection."""
        self.engine.dispose()


def _alembic_config(url: str) -> Any:
    """Gives an Alembic config that finds the migrations next to the package, from any cwd."""
    from alembic.config import Config

    config = Config()
    config.set_main_option("script_location", str(MIGRATIONS_DIR))
    # ConfigParser treats % as interpolation; URLs may contain %-escapes.
    config.set_main_option("sqlalchemy.url", normalize_url(url).replace("%", "%%"))
    return config


def upgrade_database(url: str, revision: str = "head") -> None:
    """Upgrades the database at the URL to the revision (default: the newest), creating it."""
    from alembic import command

    config = _alembic_config(url)
    engine = make_engine(url)
    try:
        # Several servers starting at once on a new database raced to create the tables and
        # all but one failed: the upgrade runs under a lock (SQLite: the write lock).
        with engine.execution_options(**{_WRITE_OPTION: True}).begin() as connection:
            if engine.dialect.name == "postgresql":
                connection.execute(
                    text("SELECT pg_advisory_xact_lock(:key)"), {"key": _UPGRADE_LOCK}
                )
            config.attributes["connection"] = connection
            command.upgrade(config, revision)
    finally:
        engine.dispose()


def head_revision() -> str:
    """Gives the newest schema revision shipped with this code."""
    from alembic.script import ScriptDirectory

    head = ScriptDirectory.from_config(_alembic_config("sqlite://")).get_current_head()
    assert head is not None, f"no Alembic revisions found in {MIGRATIONS_DIR}"
    return head


def current_revision(engine: Engine) -> str | None:
    """Gives the schema revision the database is at, or None when it has never been upgraded."""
    from alembic.runtime.migration import MigrationContext

    with engine.connect() as connection:
        return MigrationContext.configure(connection).get_current_revision()


def require_head(database: Database) -> None:
    """Raises RuntimeError, saying how to fix it, unless the schema is at the newest revision."""
    current, head = current_revision(database.engine), head_revision()
    if current != head:
        raise RuntimeError(
            f"the database {database.engine.url.render_as_string(hide_password=True)} is at "
            f"schema revision {current or 'none'}, this code needs {head}: run "
            f"`merit db upgrade --db URL` (or start `merit serve`, which upgrades on start)"
        )
