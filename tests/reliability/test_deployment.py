"""Deployment: several servers starting at once on one new database, and docker-compose.yml read
as data (no Docker engine runs here) for the services, health checks and volume it promises."""

from __future__ import annotations

import os
import subprocess
import sys
from pathlib import Path
from typing import Any

import yaml

from tests.conftest import REPO

COMPOSE = REPO / "docker-compose.yml"


def test_servers_starting_at_once_on_a_new_database_all_upgrade_it(db_url: str) -> None:
    env = {k: v for k, v in os.environ.items() if not k.startswith("MERIT_")}
    env["PYTHONPATH"] = str(REPO)
    command = [sys.executable, "-m", "app.cli", "db", "upgrade", "--db", db_url]
    upgrades = [
        subprocess.Popen(command, env=env, stdout=subprocess.PIPE, stderr=subprocess.STDOUT)
        for _ in range(3)
    ]
    outputs = [p.communicate(timeout=120)[0].decode(errors="replace") for p in upgrades]
    assert [p.returncode for p in upgrades] == [0, 0, 0], "\n".join(outputs)


def _compose() -> dict[str, Any]:
    data: dict[str, Any] = yaml.safe_load(COMPOSE.read_text())
    return data


def test_compose_runs_postgres_the_server_the_dashboard_and_two_workers() -> None:
    services = _compose()["services"]
    assert services["db"]["image"].startswith("postgres:")
    commands = {name: " ".join(str(s.get("command", "")).split()) for name, s in services.items()}
    assert commands["server"].startswith("merit serve") and "--workers 2" in commands["server"]
    assert "postgresql+psycopg://" in commands["server"] and "@db:5432/" in commands["server"]
    assert commands["dashboard"].startswith("merit dashboard")
    workers = [n for n, c in commands.items() if c.startswith("merit worker")]
    assert len(workers) == 2
    for name in ["dashboard", *workers]:
        assert "--server http://server:8000" in commands[name], name
        assert services[name]["depends_on"]["server"]["condition"] == "service_healthy"
    assert services["server"]["depends_on"]["db"]["condition"] == "service_healthy"
    # Every Merit service can build the image itself, so none needs it in a registry.
    for name in ["server", "dashboard", *workers]:
        assert services[name]["build"] == "." and services[name]["image"] == "merit:latest"


def test_compose_has_health_checks_and_a_named_volume_for_the_data() -> None:
    compose = _compose()
    services = compose["services"]
    for name in ("db", "server", "dashboard"):
        assert services[name]["healthcheck"]["test"], name
    assert "/v1/health" in " ".join(services["server"]["healthcheck"]["test"])
    volume = services["db"]["volumes"][0].split(":")[0]
    assert volume in compose["volumes"]
    # An unset MERIT_TOKEN reaches the containers as "" which the server reads as no token
    # (tests/reliability/test_auth.py starts one that way).
    for name in ("server", "dashboard", "worker-1", "worker-2"):
        assert services[name]["environment"]["MERIT_TOKEN"] == "${MERIT_TOKEN:-}"


def test_the_image_installs_the_package_and_serves_on_all_interfaces() -> None:
    dockerfile = (REPO / "Dockerfile").read_text()
    for folder in ("app", "migrations", "sim_worker", "dashboard", "benchmarks"):
        assert f"COPY {folder} ./{folder}" in dockerfile
        assert Path(REPO / folder).is_dir()
    assert "pip install" in dockerfile and "USER merit" in dockerfile
    assert '"--host", "0.0.0.0"' in dockerfile
