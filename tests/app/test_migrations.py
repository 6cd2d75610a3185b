"""Alembic is the only source of the schema: upgrades keep data, and the models match it."""

from __future__ import annotations

import json
import subprocess
import sys
from pathlib import Path

import pytest
from alembic import command
from alembic.autogenerate import compare_metadata
from alembic.runtime.migration import MigrationContext
from fastapi.testclient import TestClient
from sqlalchemy import text

from app.db import (
    Database,
    _alembic_config,
    current_revision,
    head_revision,
    make_engine,
    upgrade_database,
)
from app.main import create_app
from app.models import Base
from app.settings import ServerSettings


def test_a_database_made_by_the_first_revision_upgrades_with_its_data(db_url: str) -> None:
    upgrade_database(db_url, "0001")
    db = Database(db_url)
    params = json.dumps([{"name": "x", "low": 0.0, "high": 1.0}])
    with db.engine.begin() as connection:
        connection.execute(
            text(
                "INSERT INTO studies (id, name, parameters, settings, seed, created_at) "
                "VALUES (1, 'old', :params, '{}', 0, '2026-01-01 00:00:00')"
            ),
            {"params": params},
        )
        connection.execute(
            text(
                "INSERT INTO trials (study_id, state, params, reward, initial, asked_at, told_at)"
                " VALUES (1, 'complete', '{\"x\": 0.5}', 0.25, false,"
                " '2026-01-01 00:00:01', '2026-01-01 00:00:02')"
            )
        )
    assert current_revision(db.engine) == "0001"
    upgrade_database(db_url)
    assert current_revision(db.engine) == head_revision()
    db.dispose()
    with TestClient(create_app(ServerSettings(db=db_url))) as api:
        study = api.get("/v1/studies/old").json()
        assert study["metadata"] == {} and study["counts"]["complete"] == 1
        trials = api.get("/v1/studies/old/trials").json()
        assert [(t["params"], t["reward"]) for t in trials] == [({"x": 0.5}, 0.25)]


def test_revisions_0003_to_0005_pin_the_kernel_width_cap_and_noise_floor_of_old_studies(
    db_url: str,
) -> None:
    # 0003 pins the Gaussian kernel, 0004 the cap of one box length, 0005 the noise floor of
    # 1e-3, where a study did not choose them; a preset with its own cap (pd: 20) keeps it.
    before = {
        "defaults": {},
        "tuned": {"kappa": 2.0},
        "chosen": {"kernel": "matern52", "max_width": 0.5},
        "pd": {"preset": "pd"},
    }
    floor = {"min_noise": 1e-3}
    upgrade_database(db_url, "0002")
    _insert_studies(db_url, before)
    upgrade_database(db_url, "0005")
    got = _stored_settings(db_url)
    at_0004 = {
        "defaults": {"kernel": "gaussian", "max_width": 1.0},
        "tuned": {"kappa": 2.0, "kernel": "gaussian", "max_width": 1.0},
        "chosen": {"kernel": "matern52", "max_width": 0.5},
        "pd": {"preset": "pd", "kernel": "gaussian"},
    }
    assert got == {name: {**settings, **floor} for name, settings in at_0004.items()}
    at_0003 = {
        "defaults": {"kernel": "gaussian"},
        "tuned": {"kappa": 2.0, "kernel": "gaussian"},
        "chosen": {"kernel": "matern52", "max_width": 0.5},
        "pd": {"preset": "pd", "kernel": "gaussian"},
    }
    for revision, expected in [("0004", at_0004), ("0003", at_0003), ("0002", before)]:
        _downgrade(db_url, revision)
        assert _stored_settings(db_url) == expected, revision


def test_studies_store_their_resolved_settings_and_old_ones_get_the_version_1_defaults(
    db_url: str,
) -> None:
    # 0006 fills in every key of a study made before it, with the defaults it ran with
    # (version 1); a new study stores today's defaults and their version; the downgrade gives
    # the short form back.
    from app.optimizer import SETTINGS_VERSION, Settings

    # Revision 0011 takes blas_threads out again: the server's, no longer a study's.
    version_1 = {k: v for k, v in _revision_module("0006").VERSION_1.items() if k != "blas_threads"}
    before = {
        "defaults": {"kernel": "gaussian", "max_width": 1.0, "min_noise": 1e-3},
        "leased": {"kappa": 2.0, "lease_seconds": 30},
        "pd": {"preset": "pd", "kernel": "gaussian", "min_noise": 1e-3},
    }
    upgrade_database(db_url, "0005")
    _insert_studies(db_url, before)
    upgrade_database(db_url)
    pd_preset = {"amplitude": 0.7071067811865476, "standardize": False, "max_width": 20.0}
    with TestClient(create_app(ServerSettings(db=db_url))) as api:
        got = {n: api.get(f"/v1/studies/{n}").json() for n in before}
        # Revisions 0010 (version 3's warp), 0012 (version 4's noise prior), 0013 (version
        # 5's widths' cap of a noise-free fit) and 0014 (version 6's pending points) for old
        # studies.
        unwarped = {
            "warping": "none",
            "noise_prior": "lognormal",
            "noiseless_max_width": None,
            "no_pending_repeats": False,
        }
        assert got["defaults"]["settings"] == {**version_1, **before["defaults"], **unwarped}
        assert got["leased"]["settings"] == {**version_1, **before["leased"], **unwarped}
        assert got["pd"]["settings"] == {
            **version_1,
            **pd_preset,
            "merge_radius": 0.0,
            **before["pd"],
            **unwarped,
        }
        assert {s["settings_version"] for s in got.values()} == {1}
        made = api.post(
            "/v1/studies",
            json={
                "name": "new",
                "parameters": [{"name": "x", "low": 0, "high": 1}],
                "settings": {"kappa": 1.5, "lease_seconds": 60},
            },
        )
        assert made.status_code == 201, made.text
        assert made.json()["settings"] == {
            **Settings(kappa=1.5).to_dict(),
            "lease_seconds": 60,
        }
        assert made.json()["settings_version"] == SETTINGS_VERSION
        assert api.post("/v1/studies/pd/ask", json={}).status_code == 200  # still usable
    _downgrade(db_url, "0005")
    decoded = _stored_settings(db_url)
    # The short form drops what the preset sets anyway (pd's Gaussian kernel): the same settings.
    assert {k: decoded[k] for k in before} == {
        **before,
        "pd": {"preset": "pd", "min_noise": 1e-3},
    }
    assert decoded["new"] == {"kappa": 1.5, "lease_seconds": 60}


def test_revision_0010_keeps_old_studies_unwarped_and_new_ones_get_the_warp(db_url: str) -> None:
    from app.optimizer import SETTINGS_VERSION, Settings

    upgrade_database(db_url, "0009")
    version_2 = {
        k: v
        for k, v in Settings().to_dict().items()
        if k not in ("warping", "noise_prior", "noiseless_max_width", "no_pending_repeats")
    }
    _insert_studies(db_url, {"old": version_2, "chose": {**version_2, "warping": "power"}})
    upgrade_database(db_url)
    with TestClient(create_app(ServerSettings(db=db_url))) as api:
        assert api.get("/v1/studies/old").json()["settings"]["warping"] == "none"
        assert api.get("/v1/studies/chose").json()["settings"]["warping"] == "power"
        made = api.post(
            "/v1/studies",
            json={"name": "new", "parameters": [{"name": "x", "low": 0, "high": 1}]},
        )
        assert made.json()["settings"]["warping"] == "tail"
        assert made.json()["settings_version"] == SETTINGS_VERSION
        for name in ("old", "new"):
            assert api.post(f"/v1/studies/{name}/ask", json={}).status_code == 200
    _downgrade(db_url, "0009")
    decoded = _stored_settings(db_url)
    assert all("warping" not in settings for settings in decoded.values())  # 0009 refuses it
    assert decoded["old"] == {**version_2, "blas_threads": 1}  # 0011's downgrade puts it back


@pytest.mark.filterwarnings("ignore:setting 'blas_threads':DeprecationWarning")
def test_revision_0011_takes_blas_threads_out_of_the_studies_settings(db_url: str) -> None:
    # Stored with the key (every study resolved before 0011), the study runs without it; a new
    # study that still names it is accepted and stores none; the downgrade puts back the 1
    # that the code of revision 0010 resolves a study with.
    from app.optimizer import Settings

    upgrade_database(db_url, "0010")
    resolved = {**Settings().to_dict(), "blas_threads": 1}
    _insert_studies(db_url, {"old": resolved, "four": {**resolved, "blas_threads": 4}})
    upgrade_database(db_url)
    with TestClient(create_app(ServerSettings(db=db_url))) as api:
        for name in ("old", "four"):
            assert api.get(f"/v1/studies/{name}").json()["settings"] == Settings().to_dict()
            assert api.post(f"/v1/studies/{name}/ask", json={}).status_code == 200
        made = api.post(
            "/v1/studies",
            json={
                "name": "new",
                "parameters": [{"name": "x", "low": 0, "high": 1}],
                "settings": {"blas_threads": 2},
            },
        )
        assert made.status_code == 201, made.text
        assert "blas_threads" not in made.json()["settings"]
        bad = api.post(
            "/v1/studies",
            json={
                "name": "bad",
                "parameters": [{"name": "x", "low": 0, "high": 1}],
                "settings": {"blas_threads": 0},
            },
        )
        assert bad.status_code == 422 and "blas_threads" in bad.text
    _downgrade(db_url, "0010")
    decoded = _stored_settings(db_url)
    assert {decoded[n]["blas_threads"] for n in ("old", "four", "new")} == {1}


def test_revision_0007_keeps_old_failures_released_as_they_ran(db_url: str) -> None:
    upgrade_database(db_url, "0006")
    _insert_studies(db_url, {"old": {"kappa": 1.0}})
    db = Database(db_url)
    with db.engine.begin() as connection:
        study_id = connection.execute(text("SELECT id FROM studies WHERE name = 'old'")).scalar()
        for state in ("failed", "complete"):
            connection.execute(
                text(
                    "INSERT INTO trials (study_id, state, params, reward, initial, asked_at) "
                    "VALUES (:s, :state, :params, :reward, false, '2026-01-01 00:00:00')"
                ),
                {
                    "s": study_id,
                    "state": state,
                    "params": json.dumps({"x": 0.5}),
                    "reward": 0.4 if state == "complete" else None,
                },
            )
    db.dispose()
    upgrade_database(db_url)
    with TestClient(create_app(ServerSettings(db=db_url))) as api:
        trials = {t["state"]: t for t in api.get("/v1/studies/old/trials").json()}
        assert trials["failed"]["released"] is True  # the model never saw it: it still does not
        assert trials["complete"]["released"] is False
        assert api.post("/v1/studies/old/ask", json={}).status_code == 200


def test_revision_0008_numbers_the_old_trials_of_each_study_in_id_order(db_url: str) -> None:
    upgrade_database(db_url, "0007")
    _insert_studies(db_url, {"one": {}, "two": {}})
    db = Database(db_url)
    with db.engine.begin() as connection:
        ids = dict(connection.execute(text("SELECT name, id FROM studies")).all())
        for name in ("one", "two", "one", "one", "two"):
            connection.execute(
                text(
                    "INSERT INTO trials (study_id, state, params, reward, initial, asked_at, "
                    "released) VALUES (:s, 'complete', :p, 0.5, false, '2026-01-01', false)"
                ),
                {"s": ids[name], "p": json.dumps({"x": 0.5})},
            )
    db.dispose()
    upgrade_database(db_url)
    with TestClient(create_app(ServerSettings(db=db_url))) as api:
        assert [t["number"] for t in api.get("/v1/studies/one/trials").json()] == [0, 1, 2]
        assert [t["number"] for t in api.get("/v1/studies/two/trials").json()] == [0, 1]
        assert api.post("/v1/studies/two/ask", json={}).json()["number"] == 2


def _revision_module(revision: str) -> object:
    """Gives the module of an Alembic revision file (its constants are part of its contract)."""
    import importlib.util

    folder = Path(__file__).resolve().parents[2] / "migrations" / "versions"
    (path,) = folder.glob(f"{revision}_*.py")
    spec = importlib.util.spec_from_file_location(f"revision_{revision}", path)
    assert spec is not None and spec.loader is not None
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    return module


def test_the_models_match_the_migrated_schema(db_url: str) -> None:
    upgrade_database(db_url)
    db = Database(db_url)
    with db.engine.connect() as connection:
        differences = compare_metadata(MigrationContext.configure(connection), Base.metadata)
    db.dispose()
    assert differences == []


def test_the_app_refuses_a_database_that_is_not_upgraded(sqlite_url: str) -> None:
    upgrade_database(sqlite_url, "0001")
    try:
        create_app(ServerSettings(db=sqlite_url))
    except RuntimeError as error:
        assert "merit db upgrade" in str(error) and "0001" in str(error)
    else:
        raise AssertionError("create_app accepted a database at an old revision")


def test_merit_db_upgrade_works_from_another_directory(tmp_path: Path) -> None:
    url = f"sqlite:///{tmp_path / 'elsewhere.db'}"
    done = subprocess.run(
        [sys.executable, "-m", "app.cli", "db", "upgrade", "--db", url],
        cwd=tmp_path,
        capture_output=True,
        text=True,
        check=False,
        env={"PYTHONPATH": str(Path(__file__).resolve().parents[2]), "PATH": "/usr/bin:/bin"},
    )
    assert done.returncode == 0, done.stderr
    db = Database(url)
    assert current_revision(db.engine) == head_revision()
    with db.engine.connect() as connection:
        mode = connection.exec_driver_sql("PRAGMA journal_mode").scalar()
    db.dispose()
    assert mode == "wal"


def _downgrade(db_url: str, revision: str) -> None:
    """Downgrades the database to `revision` in one transaction."""
    config = _alembic_config(db_url)
    engine = make_engine(db_url)
    with engine.begin() as connection:
        config.attributes["connection"] = connection
        command.downgrade(config, revision)
    engine.dispose()


def _stored_settings(db_url: str) -> dict[str, dict]:
    """Gives each study's stored settings by name, decoded (SQLite keeps JSON as text)."""
    engine = make_engine(db_url)
    with engine.connect() as connection:
        rows = dict(connection.execute(text("SELECT name, settings FROM studies")).all())
    engine.dispose()
    return {k: v if isinstance(v, dict) else json.loads(v) for k, v in rows.items()}


def _insert_studies(db_url: str, studies: dict[str, dict]) -> None:
    """Stores one-parameter studies with the given settings, as an older revision's server
    would have (raw SQL: today's models describe the head schema)."""
    db = Database(db_url)
    params = json.dumps([{"name": "x", "low": 0.0, "high": 1.0}])
    with db.engine.begin() as connection:
        for name, settings in studies.items():
            connection.execute(
                text(
                    "INSERT INTO studies (name, parameters, settings, seed, created_at) "
                    "VALUES (:name, :params, :settings, 0, '2026-01-01 00:00:00')"
                ),
                {"name": name, "params": params, "settings": json.dumps(settings)},
            )
    db.dispose()


# A revision that pins a new setting's old default into the studies made before it: the
# revision, the one before (whose code refuses the key), the key, what old studies get, a value
# a study chose, today's default, the settings version that brought it, and the keys that
# revision's studies did not have yet (its own and later ones).
PIN_REVISIONS = [
    (
        "0012",
        "0011",
        "noise_prior",
        "lognormal",
        "adaptive",
        "adaptive",
        4,
        ("noise_prior", "noiseless_max_width", "no_pending_repeats"),
    ),
    (
        "0013",
        "0012",
        "noiseless_max_width",
        None,
        3.0,
        1.0,
        5,
        ("noiseless_max_width", "no_pending_repeats"),
    ),
    ("0014", "0013", "no_pending_repeats", False, True, True, 6, ("no_pending_repeats",)),
]


@pytest.mark.parametrize(
    ("revision", "before", "key", "pinned", "chosen", "default", "version", "later"),
    PIN_REVISIONS,
    ids=["0012-lognormal-noise-prior", "0013-one-widths-cap", "0014-pending-repeats"],
)
def test_a_revision_keeps_old_studies_on_the_default_they_ran_with(
    db_url: str,
    revision: str,
    before: str,
    key: str,
    pinned: object,
    chosen: object,
    default: object,
    version: int,
    later: tuple[str, ...],
) -> None:
    from app.optimizer import SETTINGS_VERSION, Settings

    upgrade_database(db_url, before)
    old = {k: v for k, v in Settings().to_dict().items() if k not in later}
    _insert_studies(db_url, {"old": old, "chose": {**old, key: chosen}})
    upgrade_database(db_url)
    with TestClient(create_app(ServerSettings(db=db_url))) as api:
        assert api.get("/v1/studies/old").json()["settings"][key] == pinned
        assert api.get("/v1/studies/chose").json()["settings"][key] == chosen
        made = api.post(
            "/v1/studies",
            json={"name": "new", "parameters": [{"name": "x", "low": 0, "high": 1}]},
        )
        assert made.json()["settings"][key] == default
        assert made.json()["settings_version"] == SETTINGS_VERSION >= version
        for name in ("old", "new"):
            assert api.post(f"/v1/studies/{name}/ask", json={}).status_code == 200
    _downgrade(db_url, before)
    decoded = _stored_settings(db_url)
    assert all(key not in settings for settings in decoded.values())  # `before` refuses it
    assert decoded["old"] == old
