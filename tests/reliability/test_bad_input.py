"""Every endpoint against malformed input: always a 4xx with a sentence, never a 5xx, and the
database exactly as it was (compared row by row before and after each request).

One study `s` (parameters x in [0, 1], y in [-2, 2]) with trial 1 complete (reward 0.5),
trial 2 failed and trial 3 pending is set up once per backend; each case is one request.
"""

from __future__ import annotations

import uuid
from collections.abc import Iterator
from dataclasses import dataclass
from typing import Any

import httpx
import pytest
from fastapi.testclient import TestClient

from app.db import upgrade_database
from app.main import create_app
from app.settings import ServerSettings
from tests.conftest import PG_ADMIN_URL, _postgres_problem
from tests.reliability.conftest import dump_database

P2 = [{"name": "x", "low": 0.0, "high": 1.0}, {"name": "y", "low": -2.0, "high": 2.0}]
GOOD_POINT = {"x": 0.5, "y": 0.0}


@dataclass(frozen=True)
class Case:
    """One bad request: what it is, and the answer's status and words expected."""

    label: str
    method: str
    path: str
    body: Any = None  # a JSON value, or bytes sent as they are
    status: int = 422
    words: str = ""  # a piece of the `detail` sentence


def _nested(depth: int) -> bytes:
    start = b'{"name": "n", "parameters": [{"name": "x", "low": 0, "high": 1}], "metadata": {"a": '
    return start + b"[" * depth + b"]" * depth + b"}}"


def _study(**changes: Any) -> dict[str, Any]:
    return {"name": "new", "parameters": P2, **changes}


def _param(**changes: Any) -> dict[str, Any]:
    return _study(parameters=[{"name": "x", "low": 0.0, "high": 1.0, **changes}])


S, T = "/v1/studies", "/v1/studies/s/trials"
HUGE = 20 * 1024 * 1024
CASES = [
    # --- POST /v1/studies --------------------------------------------------------------
    Case("not JSON", "POST", S, b"{name:", words="not valid JSON"),
    Case("empty body", "POST", S, b"", words="body is required"),
    Case("a list body", "POST", S, [1, 2], words="object"),
    Case("name missing", "POST", S, {"parameters": P2}, words="name"),
    Case("parameters missing", "POST", S, {"name": "new"}, words="parameters"),
    Case("name a number", "POST", S, _study(name=5), words="name"),
    Case("parameters a string", "POST", S, _study(parameters="x"), words="parameters"),
    Case("low a string", "POST", S, _param(low="a"), words="low"),
    Case("low missing", "POST", S, _study(parameters=[{"name": "x", "high": 1}]), words="low"),
    Case("low NaN", "POST", S, b'{"name":"n","parameters":[{"name":"x","low":NaN,"high":1}]}'),
    Case(
        "high Infinity",
        "POST",
        S,
        b'{"name":"n","parameters":[{"name":"x","low":0,"high":Infinity}]}',
    ),
    Case("high 1e400", "POST", S, b'{"name":"n","parameters":[{"name":"x","low":0,"high":1e400}]}'),
    Case("low >= high", "POST", S, _param(low=1.0, high=1.0), words="low < high"),
    Case("unknown field", "POST", S, _study(nmae="x"), words="not a known field"),
    Case("unknown parameter field", "POST", S, _param(step=0.1), words="not a known field"),
    Case("0 parameters", "POST", S, _study(parameters=[]), words="parameters"),
    Case(
        "1001 parameters",
        "POST",
        S,
        _study(parameters=[{"name": f"p{i}", "low": 0, "high": 1} for i in range(1001)]),
        words="parameters",
    ),
    Case("repeated parameter names", "POST", S, _study(parameters=P2 + P2[:1]), words="unique"),
    Case("unicode study name", "POST", S, _study(name="ünïcode"), words="name"),
    Case("emoji parameter name", "POST", S, _param(name="🤖"), words="name"),
    Case("empty name", "POST", S, _study(name=""), words="name"),
    Case("101-character name", "POST", S, _study(name="a" * 101), words="name"),
    Case("lone surrogate name", "POST", S, b'{"name":"\\ud800","parameters":[]}', words="name"),
    Case("seed 10**30", "POST", S, _study(seed=10**30), words="seed"),
    Case("seed -1", "POST", S, _study(seed=-1), words="seed"),
    Case("seed 1.5", "POST", S, _study(seed=1.5), words="seed"),
    Case("settings a list", "POST", S, _study(settings=[]), words="settings"),
    Case("unknown setting", "POST", S, _study(settings={"bogus": 1}), words="bogus"),
    Case("amplitude a string", "POST", S, _study(settings={"amplitude": "x"}), words="amplitude"),
    Case("negative lease", "POST", S, _study(settings={"lease_seconds": -1}), words="lease"),
    Case(
        "NaN in settings",
        "POST",
        S,
        b'{"name":"n","parameters":[{"name":"x","low":0,"high":1}],"settings":{"kappa":NaN}}',
    ),
    Case("metadata a number", "POST", S, _study(metadata=3), words="metadata"),
    Case(
        "NaN in metadata",
        "POST",
        S,
        b'{"name":"n","parameters":[{"name":"x","low":0,"high":1}],"metadata":{"a":[NaN]}}',
        words="finite",
    ),
    Case("metadata 200 levels deep", "POST", S, _nested(200), words="deep"),
    Case("metadata 100000 levels deep", "POST", S, _nested(100_000), status=400),
    Case("a 20 MB body", "POST", S, _study(metadata={"a": "x" * HUGE}), status=413, words="MB"),
    Case(
        "initial point out of bounds",
        "POST",
        S,
        _study(initial_points=[{"x": 2.0, "y": 0.0}]),
        words="outside its bounds",
    ),
    Case("initial point missing y", "POST", S, _study(initial_points=[{"x": 0.5}]), words="lacks"),
    Case("name taken", "POST", S, {"name": "s", "parameters": P2}, status=409, words="exists"),
    # --- GET ----------------------------------------------------------------------------
    Case("unknown study", "GET", "/v1/studies/nope", status=404, words="no study named"),
    Case("delete an unknown study", "DELETE", "/v1/studies/nope", status=404, words="no study"),
    Case(
        "recommend for an unknown study",
        "GET",
        "/v1/studies/nope/recommendation",
        status=404,
        words="no study",
    ),
    Case("unicode study in path", "GET", "/v1/studies/ünï", status=404, words="no study"),
    Case("trials as xml", "GET", f"{T}?format=xml", words="format"),
    Case("trials in a bogus state", "GET", f"{T}?state=bogus", words="state"),
    Case("trials: a misspelt filter", "GET", f"{T}?stat=pending", words="unknown query"),
    Case("studies: a misspelt option", "GET", f"{S}?ful=true", words="unknown query"),
    Case("studies: full not a boolean", "GET", f"{S}?full=maybe", words="full"),
    # --- ask ----------------------------------------------------------------------------
    Case("ask: worker a number", "POST", "/v1/studies/s/ask", {"worker": 5}, words="worker"),
    Case(
        "ask: worker too long", "POST", "/v1/studies/s/ask", {"worker": "w" * 201}, words="worker"
    ),
    Case("ask: NUL in worker", "POST", "/v1/studies/s/ask", {"worker": "a\x00b"}, words="worker"),
    Case("ask: unknown field", "POST", "/v1/studies/s/ask", {"wrker": "w"}, words="known field"),
    Case("ask: a list body", "POST", "/v1/studies/s/ask", [], words="object"),
    Case("ask: unknown study", "POST", "/v1/studies/nope/ask", {}, status=404, words="no study"),
    # --- predict ------------------------------------------------------------------------
    Case("predict: no points", "POST", "/v1/studies/s/predict", {"points": []}, words="points"),
    Case("predict: points missing", "POST", "/v1/studies/s/predict", {}, words="points"),
    Case(
        "predict: a string value", "POST", "/v1/studies/s/predict", {"points": [{"x": "a", "y": 0}]}
    ),
    Case(
        "predict: NaN",
        "POST",
        "/v1/studies/s/predict",
        b'{"points":[{"x":NaN,"y":0}]}',
        words="finite",
    ),
    Case(
        "predict: out of bounds",
        "POST",
        "/v1/studies/s/predict",
        {"points": [{"x": 9, "y": 0}]},
        words="bounds",
    ),
    Case(
        "predict: unknown parameter",
        "POST",
        "/v1/studies/s/predict",
        {"points": [{**GOOD_POINT, "z": 0}]},
        words="unknown",
    ),
    Case(
        "predict: 10001 points",
        "POST",
        "/v1/studies/s/predict",
        {"points": [GOOD_POINT] * 10_001},
        words="points",
    ),
    # --- tell ---------------------------------------------------------------------------
    Case("tell: reward missing", "POST", f"{T}/3/tell", {}, words="reward"),
    Case("tell: reward a string", "POST", f"{T}/3/tell", {"reward": "high"}, words="reward"),
    Case("tell: reward a boolean", "POST", f"{T}/3/tell", {"reward": True}, words="reward"),
    Case("tell: reward a numeric string", "POST", f"{T}/3/tell", {"reward": "0.5"}, words="reward"),
    Case("tell: reward NaN", "POST", f"{T}/3/tell", b'{"reward": NaN}', words="finite"),
    Case("tell: reward Infinity", "POST", f"{T}/3/tell", b'{"reward": Infinity}', words="finite"),
    Case("tell: reward -1e400", "POST", f"{T}/3/tell", b'{"reward": -1e400}', words="finite"),
    Case("tell: info a list", "POST", f"{T}/3/tell", {"reward": 0.1, "info": []}, words="info"),
    Case(
        "tell: unknown field",
        "POST",
        f"{T}/3/tell",
        {"reward": 0.1, "rewrd": 1},
        words="known field",
    ),
    Case(
        "tell: another reward",
        "POST",
        f"{T}/1/tell",
        {"reward": 0.9},
        status=409,
        words="already told",
    ),
    Case(
        "tell: a failed trial", "POST", f"{T}/2/tell", {"reward": 0.9}, status=409, words="failed"
    ),
    Case("tell: trial 0", "POST", f"{T}/0/tell", {"reward": 0.1}, words="trial_id"),
    Case("tell: trial -1", "POST", f"{T}/-1/tell", {"reward": 0.1}, words="trial_id"),
    Case("tell: trial 2**31", "POST", f"{T}/{2**31}/tell", {"reward": 0.1}, words="trial_id"),
    Case("tell: trial 10**30", "POST", f"{T}/{10**30}/tell", {"reward": 0.1}, words="trial_id"),
    Case("tell: trial 'abc'", "POST", f"{T}/abc/tell", {"reward": 0.1}, words="trial_id"),
    Case(
        "tell: unknown trial",
        "POST",
        f"{T}/999/tell",
        {"reward": 0.1},
        status=404,
        words="no trial",
    ),
    Case(
        "tell: unknown study", "POST", "/v1/studies/nope/trials/1/tell", {"reward": 0.1}, status=404
    ),
    # --- fail and heartbeat -------------------------------------------------------------
    Case("fail: reason a number", "POST", f"{T}/3/fail", {"reason": 5}, words="reason"),
    Case("fail: reason too long", "POST", f"{T}/3/fail", {"reason": "r" * 2001}, words="reason"),
    Case("fail: a complete trial", "POST", f"{T}/1/fail", {}, status=409, words="complete"),
    Case("heartbeat: a complete trial", "POST", f"{T}/1/heartbeat", status=409, words="complete"),
    Case("heartbeat: unknown trial", "POST", f"{T}/999/heartbeat", status=404, words="no trial"),
    # --- add a trial --------------------------------------------------------------------
    Case("add: params missing", "POST", T, {"reward": 0.1}, words="params"),
    Case(
        "add: a parameter missing", "POST", T, {"params": {"x": 0.5}, "reward": 0.1}, words="lacks"
    ),
    Case(
        "add: out of bounds",
        "POST",
        T,
        {"params": {"x": 0.5, "y": 3}, "reward": 0.1},
        words="bounds",
    ),
    Case(
        "add: reward 1e400", "POST", T, b'{"params":{"x":0.5,"y":0},"reward":1e400}', words="finite"
    ),
    Case(
        "add: NaN in info",
        "POST",
        T,
        b'{"params":{"x":0.5,"y":0},"reward":0.1,"info":{"a":NaN}}',
        words="finite",
    ),
    Case("add: params a list", "POST", T, {"params": [0.5, 0.0], "reward": 0.1}, words="params"),
    # --- lone surrogates (`\udfff` escapes): stored, they made every later read a 500 ---------
    Case(
        "tell: surrogate in info",
        "POST",
        f"{T}/3/tell",
        rb'{"reward":0.1,"info":{"a":"\udfff"}}',
        words="unicode",
    ),
    Case(
        "add: surrogate info key",
        "POST",
        T,
        rb'{"params":{"x":0.5,"y":0},"reward":0.1,"info":{"\ud800":1}}',
        words="unicode",
    ),
    Case("add: surrogate parameter", "POST", T, rb'{"params":{"x":0.5,"\ud800":0},"reward":0.1}'),
    Case(
        "predict: surrogate parameter",
        "POST",
        "/v1/studies/s/predict",
        rb'{"points":[{"\ud800":0}]}',
    ),
    Case(
        "surrogate in metadata",
        "POST",
        S,
        rb'{"name":"n","parameters":[{"name":"x","low":0,"high":1}],"metadata":{"k":["\udc00"]}}',
        words="unicode",
    ),
    Case("surrogate in a study path", "GET", "/v1/studies/%ED%A0%80", status=404),
]


def _send(client: httpx.Client, case: Case) -> httpx.Response:
    if isinstance(case.body, bytes):
        headers = {"content-type": "application/json"}
        return client.request(case.method, case.path, content=case.body, headers=headers)
    if case.body is None:
        return client.request(case.method, case.path)
    return client.request(case.method, case.path, json=case.body)


@pytest.fixture(
    scope="module", params=["sqlite", pytest.param("postgres", marks=pytest.mark.postgres)]
)
def served(
    request: pytest.FixtureRequest, tmp_path_factory: pytest.TempPathFactory
) -> Iterator[tuple[httpx.Client, str]]:
    """Gives a client on the app over a database holding study `s`, and the database's URL."""
    if request.param == "sqlite":
        url = f"sqlite:///{tmp_path_factory.mktemp('bad-input') / 'merit.db'}"
        name = None
    else:
        problem = _postgres_problem()
        if problem is not None:
            pytest.skip(problem)
        import psycopg

        name = f"merit_test_{uuid.uuid4().hex[:12]}"
        with psycopg.connect(PG_ADMIN_URL, autocommit=True) as admin:
            admin.execute(f'CREATE DATABASE "{name}"')
        base = PG_ADMIN_URL.rsplit("/", 1)[0].replace("postgresql://", "postgresql+psycopg://", 1)
        url = f"{base}/{name}"
    upgrade_database(url)
    app = create_app(ServerSettings(db=url, token=None))
    try:
        with TestClient(app, raise_server_exceptions=False) as client:
            assert client.post(S, json={"name": "s", "parameters": P2}).status_code == 201
            for _ in range(3):
                assert client.post("/v1/studies/s/ask", json={}).status_code == 200
            assert client.post(f"{T}/1/tell", json={"reward": 0.5}).status_code == 200
            assert client.post(f"{T}/2/fail", json={"reason": "r"}).status_code == 200
            yield client, url
    finally:
        if name is not None:
            import psycopg

            with psycopg.connect(PG_ADMIN_URL, autocommit=True) as admin:
                admin.execute(f'DROP DATABASE IF EXISTS "{name}" WITH (FORCE)')


@pytest.mark.parametrize("case", CASES, ids=[c.label for c in CASES])
def test_bad_input_gets_a_4xx_sentence_and_changes_nothing(
    served: tuple[httpx.Client, str], case: Case
) -> None:
    client, url = served
    before = dump_database(url)
    response = _send(client, case)
    assert response.status_code == case.status, response.text[:500]
    detail = response.json()["detail"]
    assert isinstance(detail, str) and len(detail) >= 20, detail
    assert case.words.lower() in detail.lower(), detail
    assert dump_database(url) == before


def test_the_table_covers_every_operation_of_the_api(served: tuple[httpx.Client, str]) -> None:
    client, _ = served
    operations = {
        (method.upper(), path)
        for path, item in client.get("/openapi.json").json()["paths"].items()
        for method in item
    }
    templates = {
        "/v1/studies/s": "/v1/studies/{name}",
        "/v1/studies/nope": "/v1/studies/{name}",
    }
    covered = set()
    for case in CASES:
        path = case.path.split("?")[0]
        parts = path.split("/")
        if len(parts) > 3:
            parts[3] = "{name}"
        if len(parts) > 5:
            parts[5] = "{trial_id}"
        covered.add((case.method, templates.get(path, "/".join(parts))))
    # Health and the settings reference take no input at all.
    inputless = {("GET", "/v1/health"), ("GET", "/v1/settings")}
    assert operations - inputless <= covered, operations - inputless - covered
