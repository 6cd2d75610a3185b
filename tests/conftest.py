"""Shared fixtures: fresh databases (SQLite file, PostgreSQL database) and real servers.

- `sqlite_url`: a SQLite file of this test's own.
- `postgres_url`: a PostgreSQL schema of this test's own (in the database `test`), dropped
  afterwards; skips when no server answers on 127.0.0.1:5432, fails instead when
  MERIT_REQUIRE_POSTGRES=1.
- `db_url`: each of the two, by parametrisation (`db_url` tests run once per backend).
- `migrated_db_url`: like `db_url`, already at the newest schema revision.
- `api`: an httpx `TestClient` on the app over a fresh `migrated_db_url`.
- `start_server`: starts the real `merit serve` (uvicorn, own process, free port) and waits for
  /v1/health; `merit_server` is one on a fresh SQLite file.
"""

from __future__ import annotations

import os
import shutil
import signal
import socket
import subprocess
import sys
import tempfile
import time
import uuid
from collections.abc import Callable, Iterator
from contextlib import contextmanager
from pathlib import Path

import httpx
import pytest

PG_ADMIN_URL = os.environ.get("MERIT_TEST_POSTGRES", "postgresql://postgres@127.0.0.1:5432/test")
REPO = Path(__file__).resolve().parent.parent
SERVER_START_TIMEOUT_S = 60.0
_pg_state: dict[str, str | None] = {}


def _postgres_problem() -> str | None:
    """Gives why PostgreSQL cannot be used (None when it can); asked once per session."""
    if "problem" not in _pg_state:
        try:
            import psycopg

            with psycopg.connect(PG_ADMIN_URL, connect_timeout=3, autocommit=True):
                _pg_state["problem"] = None
        except Exception as error:
            _pg_state["problem"] = f"no PostgreSQL at {PG_ADMIN_URL}: {error}".strip()
    return _pg_state["problem"]


@pytest.fixture
def sqlite_url(tmp_path: Path) -> str:
    """Gives the URL of a SQLite file that only this test uses (not created yet)."""
    return f"sqlite:///{tmp_path / 'merit.db'}"


def _require_postgres() -> None:
    """Skips the test (fails it under MERIT_REQUIRE_POSTGRES=1) when PostgreSQL is unusable."""
    problem = _postgres_problem()
    if problem is not None:
        if os.environ.get("MERIT_REQUIRE_POSTGRES") == "1":
            pytest.fail(f"MERIT_REQUIRE_POSTGRES=1 but {problem}")
        pytest.skip(problem)


@contextmanager
def _postgres_schema() -> Iterator[str]:
    """Gives the URL of a new, empty schema in the PostgreSQL database, dropped afterwards.

    A schema, not a database: dropping a database waits for a checkpoint (seconds on a busy
    server), dropping a schema is an ordinary transaction. The URL's search_path points every
    connection, Alembic's included, at the schema.
    """
    import psycopg

    name = f"merit_test_{uuid.uuid4().hex[:12]}"
    with psycopg.connect(PG_ADMIN_URL, autocommit=True) as admin:
        admin.execute(f'CREATE SCHEMA "{name}"')
    url = PG_ADMIN_URL.replace("postgresql://", "postgresql+psycopg://", 1)
    try:
        yield f"{url}?options=-csearch_path%3D{name}"
    finally:
        with psycopg.connect(PG_ADMIN_URL, autocommit=True) as admin:
            # A server still stopping may hold a lock for a moment; wait for it, not forever.
            admin.execute("SET lock_timeout = '30s'")
            admin.execute(f'DROP SCHEMA IF EXISTS "{name}" CASCADE')


@pytest.fixture
def postgres_url() -> Iterator[str]:
    """Gives the URL of a new, empty PostgreSQL schema of this test's own, dropped after it."""
    _require_postgres()
    with _postgres_schema() as url:
        yield url


@pytest.fixture(scope="session")
def _migrated_sqlite_template(tmp_path_factory: pytest.TempPathFactory) -> Path:
    """Gives a SQLite file at the newest schema, to copy per test."""
    from app.db import upgrade_database

    path = tmp_path_factory.mktemp("template") / "merit.db"
    upgrade_database(f"sqlite:///{path}")
    return path


@pytest.fixture
def migrated_db_url(request: pytest.FixtureRequest, db_url: str) -> Iterator[str]:
    """Gives a fresh database at the newest schema revision (SQLite: a copy of a template)."""
    if db_url.startswith("sqlite"):
        template: Path = request.getfixturevalue("_migrated_sqlite_template")
        target = Path(db_url.removeprefix("sqlite:///"))
        shutil.copyfile(template, target)
        yield db_url
        return
    from app.db import upgrade_database

    upgrade_database(db_url)
    yield db_url


@pytest.fixture(params=["sqlite", pytest.param("postgres", marks=pytest.mark.postgres)])
def db_url(request: pytest.FixtureRequest) -> str:
    """Gives a fresh database URL, once on SQLite and once on PostgreSQL."""
    fixture = "sqlite_url" if request.param == "sqlite" else "postgres_url"
    url: str = request.getfixturevalue(fixture)
    return url


@pytest.fixture
def api(migrated_db_url: str) -> Iterator[httpx.Client]:
    """Gives an httpx client on the real app over a fresh, upgraded database."""
    from fastapi.testclient import TestClient

    from app.main import create_app
    from app.settings import ServerSettings

    # The GP work in the request's thread: one child process per test would cost seconds.
    settings = ServerSettings(db=migrated_db_url, token=None, model_process=False, freeze_gc=False)
    with TestClient(create_app(settings)) as client:
        yield client


def free_port() -> int:
    """Gives a TCP port on 127.0.0.1 that was free a moment ago."""
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        port: int = s.getsockname()[1]
        return port


class ServerProcess:
    """A real `merit serve` in its own process, restartable on the same database and port."""

    def __init__(
        self,
        db_url: str,
        token: str | None = None,
        lease_seconds: float | None = None,
        workers: int = 1,
        cwd: Path | None = None,
        model_process: bool = True,
        model_processes: int = 1,
    ) -> None:
        self.db_url, self.token, self.workers = db_url, token, workers
        self.model_process = model_process
        # One model process, not the server's two: each costs a second of start-up (scipy), and
        # the tests start dozens of servers; the ones about several model processes ask for 2.
        self.model_processes = model_processes
        self.lease_seconds, self.cwd = lease_seconds, cwd
        self.port = free_port()
        self.url = f"http://127.0.0.1:{self.port}"
        self.process: subprocess.Popen[bytes] | None = None
        # Beside the database's folder by default, never in the repository.
        folder = cwd or Path(tempfile.mkdtemp(prefix="merit-serve-"))
        self.log_path = folder / f"merit-serve-{self.port}.log"

    def start(self) -> ServerProcess:
        """Starts the server and gives it once /v1/health answers; fails with its log if not."""
        command = [sys.executable, "-m", "app.cli", "serve", "--db", self.db_url]
        command += ["--port", str(self.port), "--workers", str(self.workers)]
        command += ["--log-level", "warning"]
        if self.token:
            command += ["--token", self.token]
        if self.lease_seconds is not None:
            command += ["--lease-seconds", str(self.lease_seconds)]
        env = {k: v for k, v in os.environ.items() if not k.startswith("MERIT_")}
        # False: the GP work in the request threads, sparing a child process start per server.
        env["MERIT_MODEL_PROCESS"] = "1" if self.model_process else "0"
        env["MERIT_MODEL_PROCESSES"] = str(self.model_processes)
        env["PYTHONPATH"] = os.pathsep.join(filter(None, [str(REPO), os.environ.get("PYTHONPATH")]))
        with open(self.log_path, "ab") as log:
            self.process = subprocess.Popen(
                command,
                cwd=self.cwd or REPO,
                env=env,
                stdout=log,
                stderr=subprocess.STDOUT,
                start_new_session=True,
            )
        deadline = time.monotonic() + SERVER_START_TIMEOUT_S
        while time.monotonic() < deadline:
            if self.process.poll() is not None:
                pytest.fail(f"merit serve exited with {self.process.returncode}:\n{self.log()}")
            try:
                if httpx.get(f"{self.url}/v1/health", timeout=1.0).status_code == 200:
                    return self
            except httpx.TransportError:
                pass
            time.sleep(0.1)
        self.stop()
        pytest.fail(
            f"merit serve did not answer /v1/health in {SERVER_START_TIMEOUT_S} s:\n{self.log()}"
        )

    def log(self) -> str:
        """Gives what the server printed so far."""
        return self.log_path.read_text(errors="replace") if self.log_path.exists() else ""

    def kill(self) -> None:
        """Kills the server with SIGKILL (no cleanup, as in a crash) and waits for it."""
        if self.process is not None and self.process.poll() is None:
            # The whole process group: with --workers N, uvicorn's children die with it.
            os.killpg(self.process.pid, signal.SIGKILL)
            self.process.wait(timeout=10)

    def stop(self) -> None:
        """Stops the server gracefully (SIGTERM), killing it if it does not stop in 10 s."""
        if self.process is not None and self.process.poll() is None:
            self.process.terminate()
            try:
                self.process.wait(timeout=10)
            except subprocess.TimeoutExpired:
                self.kill()


@pytest.fixture
def start_server(tmp_path: Path) -> Iterator[Callable[..., ServerProcess]]:
    """Gives a function that starts `merit serve` (db_url, token=, lease_seconds=, workers=,
    model_process=, model_processes=)."""
    started: list[ServerProcess] = []

    def start(db_url: str, **options: object) -> ServerProcess:
        server = ServerProcess(db_url, cwd=tmp_path, **options)  # type: ignore[arg-type]
        started.append(server)
        return server.start()

    yield start
    for server in started:
        server.stop()


@pytest.fixture
def merit_server(start_server: Callable[..., ServerProcess], sqlite_url: str) -> ServerProcess:
    """Gives a running `merit serve` on a fresh SQLite file (its `.url` is the base URL)."""
    return start_server(sqlite_url)
