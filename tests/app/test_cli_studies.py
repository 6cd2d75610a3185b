"""`merit studies list|show|export|delete` and `merit worker --no-create`, against a real
`merit serve`."""

from __future__ import annotations

import json
import os
import subprocess
import sys

from app.client import MeritClient
from tests.conftest import ServerProcess


def _merit(*args: str, stdin: str = "") -> subprocess.CompletedProcess[str]:
    env = {**os.environ, "OPENBLAS_NUM_THREADS": "1"}
    return subprocess.run(
        [sys.executable, "-m", "app.cli", *args],
        input=stdin,
        capture_output=True,
        text=True,
        timeout=120,
        env=env,
    )


def test_studies_are_listed_shown_exported_and_deleted_with_confirmation(
    merit_server: ServerProcess,
) -> None:
    url = merit_server.url
    with MeritClient(url) as client:
        client.create_study("arm", [{"name": "x", "low": 0, "high": 1}])
        for x in (0.2, 0.5, 0.8):
            client.add_trial("arm", {"x": x}, reward=1.0 - (x - 0.5) ** 2)
        client.create_study("typo", [{"name": "x", "low": 0, "high": 1}])
    listed = _merit("studies", "--server", url, "list")
    assert listed.returncode == 0, listed.stderr
    assert "arm\t3 complete" in listed.stdout and "typo\t0 complete" in listed.stdout
    shown = json.loads(_merit("studies", "--server", url, "show", "arm").stdout)
    assert shown["name"] == "arm" and shown["recommendation"]["params"]["x"] == 0.5
    csv_text = _merit("studies", "--server", url, "export", "arm").stdout
    assert csv_text.splitlines()[0].startswith("id,") and len(csv_text.splitlines()) == 4
    exported = json.loads(
        _merit("studies", "--server", url, "export", "arm", "--format", "json").stdout
    )
    assert len(exported) == 3
    kept = _merit("studies", "--server", url, "delete", "typo", stdin="arm\n")
    assert kept.returncode == 1 and "not deleted" in kept.stderr
    deleted = _merit("studies", "--server", url, "delete", "typo", stdin="typo\n")
    assert deleted.returncode == 0 and "deleted study 'typo'" in deleted.stderr
    assert _merit("studies", "--server", url, "delete", "arm", "--yes").returncode == 0
    assert "no study" in _merit("studies", "--server", url, "list").stdout
    missing = _merit("studies", "--server", url, "show", "arm")
    assert missing.returncode == 1 and "404" in missing.stderr


def test_the_worker_says_when_it_creates_a_study_and_no_create_refuses(
    merit_server: ServerProcess,
) -> None:
    url = merit_server.url
    refused = _merit("worker", "pd", "--server", url, "--study", "pdd", "--no-create", "--quiet")
    assert refused.returncode == 1 and "--no-create" in refused.stderr
    made = _merit("worker", "pd", "--server", url, "--study", "pd", "--episodes", "1", "--quiet")
    assert made.returncode == 0, made.stderr
    assert made.stderr.splitlines()[0].startswith("created a new study 'pd'")
    again = _merit("worker", "pd", "--server", url, "--study", "pd", "--episodes", "1", "--quiet")
    assert again.returncode == 0 and "created a new study" not in again.stderr
