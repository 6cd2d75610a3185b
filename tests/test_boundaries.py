"""The package boundaries (docs/architecture.md): the optimizer and the client stand alone, the
server loads no robot or viewer (what is imported at all; `lint-imports` checks the imports)."""

from __future__ import annotations

import json
import subprocess
import sys

import pytest


def _modules_loaded_by(code: str, roots: tuple[str, ...]) -> list[str]:
    roots_json = json.dumps(list(roots))
    probe = (
        f"{code}\nimport json, sys\n"
        f"print(json.dumps(sorted({{m.split('.')[0] for m in sys.modules}} & set({roots_json}))))"
    )
    done = subprocess.run([sys.executable, "-c", probe], capture_output=True, text=True)
    assert done.returncode == 0, done.stderr
    loaded: list[str] = json.loads(done.stdout.strip().splitlines()[-1])
    return loaded


@pytest.mark.parametrize(
    ("code", "forbidden"),
    [
        (
            "import app.optimizer",
            ("sqlalchemy", "fastapi", "httpx", "mujoco", "viser", "sim_worker", "dashboard"),
        ),
        (
            "import app.serve, app.main, app.service, app.cli; app.cli.build_parser()",
            ("mujoco", "viser", "sim_worker", "dashboard", "matplotlib"),
        ),
        ("import dashboard.app", ("sqlalchemy", "mujoco", "sim_worker")),
        (
            "import app.client, app.client.tasks",
            ("sqlalchemy", "fastapi", "pydantic", "numpy", "mujoco", "viser", "sim_worker"),
        ),
    ],
)
def test_a_package_imports_only_what_design_allows(code: str, forbidden: tuple[str, ...]) -> None:
    assert _modules_loaded_by(code, forbidden) == []
