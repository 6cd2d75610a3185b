"""`merit serve --token T`: every endpoint but /v1/health and /v1/settings needs
`Authorization: Bearer T`."""

from __future__ import annotations

from collections.abc import Iterator

import httpx
import pytest
from fastapi.testclient import TestClient

from app.db import upgrade_database
from app.main import create_app
from app.settings import ServerSettings
from tests.app.helpers import PARAMETERS

TOKEN = "s3cret-token"


@pytest.fixture
def guarded(sqlite_url: str) -> Iterator[httpx.Client]:
    upgrade_database(sqlite_url)
    with TestClient(create_app(ServerSettings(db=sqlite_url, token=TOKEN))) as client:
        yield client


@pytest.mark.parametrize(
    ("method", "path"),
    [
        ("GET", "/v1/studies"),
        ("POST", "/v1/studies"),
        ("GET", "/v1/studies/s"),
        ("POST", "/v1/studies/s/ask"),
        ("POST", "/v1/studies/s/predict"),
        ("GET", "/v1/studies/s/trials"),
        ("POST", "/v1/studies/s/trials"),
        ("POST", "/v1/studies/s/trials/1/tell"),
        ("POST", "/v1/studies/s/trials/1/fail"),
        ("POST", "/v1/studies/s/trials/1/heartbeat"),
        ("DELETE", "/v1/studies/s"),
        ("GET", "/v1/studies/s/recommendation"),
    ],
)
def test_every_endpoint_needs_the_token(guarded: httpx.Client, method: str, path: str) -> None:
    missing = guarded.request(method, path)
    assert missing.status_code == 401
    assert "Authorization: Bearer" in missing.json()["detail"]
    assert missing.headers["www-authenticate"] == "Bearer"
    wrong = guarded.request(method, path, headers={"Authorization": "Bearer s3cret-tokeX"})
    assert wrong.status_code == 401 and "wrong token" in wrong.json()["detail"]
    basic = guarded.request(method, path, headers={"Authorization": f"Basic {TOKEN}"})
    assert basic.status_code == 401


def test_the_right_token_opens_the_api_and_health_needs_none(guarded: httpx.Client) -> None:
    assert guarded.get("/v1/health").status_code == 200
    assert guarded.get("/v1/settings").status_code == 200  # holds nothing of any study
    headers = {"Authorization": f"Bearer {TOKEN}"}
    created = guarded.post(
        "/v1/studies", json={"name": "s", "parameters": PARAMETERS}, headers=headers
    )
    assert created.status_code == 201
    assert guarded.get("/v1/studies", headers=headers).json()[0]["name"] == "s"


def test_an_empty_token_setting_means_no_token(sqlite_url: str) -> None:
    upgrade_database(sqlite_url)
    with TestClient(create_app(ServerSettings(db=sqlite_url, token=""))) as client:
        assert client.get("/v1/studies").status_code == 200
