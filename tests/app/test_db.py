"""The database layer: URLs, SQLite's WAL and busy timeout, immediate write transactions."""

from __future__ import annotations

import sqlite3
import threading

import pytest
from sqlalchemy import select

from app.db import SQLITE_BUSY_TIMEOUT_S, Database, is_sqlite, normalize_url, upgrade_database
from app.errors import ConflictError
from app.models import Study
from app.service import utc_now


def test_postgres_urls_get_the_shipped_driver() -> None:
    assert normalize_url("postgresql://u@h/db") == "postgresql+psycopg://u@h/db"
    assert normalize_url("postgres://u@h/db") == "postgresql+psycopg://u@h/db"
    assert normalize_url("sqlite:///merit.db") == "sqlite:///merit.db"
    assert is_sqlite("sqlite:///x.db") and not is_sqlite("postgresql://u@h/db")


def test_sqlite_runs_in_wal_mode_with_a_busy_timeout(sqlite_url: str) -> None:
    db = Database(sqlite_url)
    with db.engine.connect() as connection:
        assert connection.exec_driver_sql("PRAGMA journal_mode").scalar() == "wal"
        timeout = connection.exec_driver_sql("PRAGMA busy_timeout").scalar()
        assert timeout == int(SQLITE_BUSY_TIMEOUT_S * 1000)
        assert connection.exec_driver_sql("PRAGMA synchronous").scalar() == 2  # FULL
    db.dispose()


def test_a_write_session_takes_the_write_lock_at_once_and_a_read_session_does_not(
    sqlite_url: str,
) -> None:
    upgrade_database(sqlite_url)
    db = Database(sqlite_url)
    path = sqlite_url.removeprefix("sqlite:///")

    def other_writer_can_begin() -> bool:
        other = sqlite3.connect(path, timeout=0, isolation_level=None)
        try:
            other.execute("BEGIN IMMEDIATE")
            other.execute("ROLLBACK")
            return True
        except sqlite3.OperationalError as error:
            assert "locked" in str(error)
            return False
        finally:
            other.close()

    with db.session() as session:
        session.scalars(select(Study)).all()
        assert other_writer_can_begin()
    with db.session(write=True) as session:
        session.scalars(select(Study)).all()  # only a read so far, yet the lock is held
        assert not other_writer_can_begin()
    assert other_writer_can_begin()
    db.dispose()


def test_this_processs_sqlite_writers_take_turns_and_readers_do_not_wait(
    sqlite_url: str,
) -> None:
    upgrade_database(sqlite_url)
    db = Database(sqlite_url)
    inside, events = threading.Event(), []

    def second_writer() -> None:
        inside.wait()
        with db.session(write=True):
            events.append("second writer in")

    thread = threading.Thread(target=second_writer)
    thread.start()
    with db.session(write=True):
        inside.set()
        with db.session() as reader:  # a read beside an open write: no wait
            reader.scalars(select(Study)).all()
            events.append("read")
        thread.join(timeout=0.3)
        assert thread.is_alive()  # waiting for its turn
        events.append("first writer out")
    thread.join(timeout=10)
    assert events == ["read", "first writer out", "second writer in"]
    db.dispose()


def test_the_session_rolls_back_on_error_and_integrity_errors_become_conflicts(
    db_url: str,
) -> None:
    upgrade_database(db_url)
    db = Database(db_url)

    def study(name: str) -> Study:
        return Study(name=name, parameters=[], settings={}, seed=0, meta={}, created_at=utc_now())

    with pytest.raises(RuntimeError), db.session(write=True) as session:
        session.add(study("a"))
        session.flush()
        raise RuntimeError("boom")
    with db.session(write=True) as session:
        session.add(study("a"))
    conflict = pytest.raises(ConflictError, match="conflicts with stored data")
    with conflict, db.session(write=True) as session:
        session.add(study("a"))
    with db.session() as session:
        assert session.scalars(select(Study.name)).all() == ["a"]
    db.dispose()
