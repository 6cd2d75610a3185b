"""The study endpoints against the real app on a fresh database, SQLite and PostgreSQL."""

from __future__ import annotations

from typing import Any

import httpx
import pytest

from app.optimizer import SETTINGS_VERSION, Settings
from tests.app.helpers import FAST, INITIAL, PARAMETERS, ask_tell, make_study, reward_of


def test_health_answers_ok(api: httpx.Client) -> None:
    response = api.get("/v1/health")
    assert response.status_code == 200
    assert response.json() == {"status": "ok"}


def test_created_study_is_given_back_listed_and_read(api: httpx.Client) -> None:
    created = make_study(
        api, "pd", initial_points=INITIAL, metadata={"task": "pd"}, settings={"n_initial": 2}
    )
    assert created["name"] == "pd"
    assert created["parameters"] == PARAMETERS
    assert created["initial_points"] == INITIAL
    assert created["metadata"] == {"task": "pd"}
    # Stored resolved: every key, today's defaults where the study named none.
    assert created["settings"] == Settings.from_dict({**FAST, "n_initial": 2}).to_dict()
    assert created["settings_version"] == SETTINGS_VERSION
    assert created["counts"] == {"pending": 0, "complete": 0, "failed": 0, "expired": 0}
    assert created["best"] is None and created["model"] is None
    assert created["created_at"].endswith("Z")
    assert api.get("/v1/studies/pd").json() == created
    make_study(api, "other")
    assert [s["name"] for s in api.get("/v1/studies").json()] == ["pd", "other"]


def test_a_taken_name_is_a_conflict(api: httpx.Client) -> None:
    make_study(api, "pd")
    response = api.post("/v1/studies", json={"name": "pd", "parameters": PARAMETERS})
    assert response.status_code == 409
    assert "exists already" in response.json()["detail"]


def test_an_unknown_study_is_not_found(api: httpx.Client) -> None:
    for method, path in [
        ("GET", "/v1/studies/nope"),
        ("POST", "/v1/studies/nope/ask"),
        ("GET", "/v1/studies/nope/trials"),
        ("POST", "/v1/studies/nope/trials/1/heartbeat"),
    ]:
        response = api.request(method, path)
        assert response.status_code == 404, (method, path)
        assert "no study named 'nope'" in response.json()["detail"]


@pytest.mark.parametrize(
    ("body", "words"),
    [
        ({"name": "s", "parameters": [{"name": "x", "low": 1.0, "high": 1.0}]}, "low < high"),
        ({"name": "s", "parameters": [{"name": "x", "low": 2.0, "high": 1.0}]}, "low < high"),
        ({"name": "s", "parameters": []}, "parameters"),
        ({"name": "s"}, "parameters"),
        ({"name": "bad name!", "parameters": PARAMETERS}, "name"),
        ({"name": "s", "parameters": PARAMETERS * 2}, "unique"),
        ({"name": "s", "parameters": PARAMETERS, "colour": "red"}, "colour is not a known field"),
        ({"name": "s", "parameters": PARAMETERS, "settings": {"preset": "nope"}}, "nope"),
        ({"name": "s", "parameters": PARAMETERS, "settings": {"lease_seconds": -1}}, "lease"),
        (
            {"name": "s", "parameters": PARAMETERS, "initial_points": [{"x": 0.5, "y": 9.0}]},
            "outside its bounds",
        ),
        (
            {"name": "s", "parameters": PARAMETERS, "initial_points": [{"x": 0.5}]},
            "lacks parameters y",
        ),
        (
            {"name": "s", "parameters": PARAMETERS, "initial_points": [{"x": 0, "y": 0, "z": 1}]},
            "unknown parameters z",
        ),
    ],
)
def test_invalid_studies_are_rejected_with_a_readable_reason(
    api: httpx.Client, body: dict[str, Any], words: str
) -> None:
    response = api.post("/v1/studies", json=body)
    assert response.status_code == 422, response.text
    detail = response.json()["detail"]
    assert isinstance(detail, str) and words in detail
    assert api.get("/v1/studies").json() == []


@pytest.mark.parametrize("literal", ["NaN", "Infinity", "-Infinity"])
def test_non_finite_json_literals_in_bounds_are_rejected(api: httpx.Client, literal: str) -> None:
    content = f'{{"name": "s", "parameters": [{{"name": "x", "low": 0, "high": {literal}}}]}}'
    response = api.post(
        "/v1/studies", content=content, headers={"content-type": "application/json"}
    )
    assert response.status_code == 422
    assert "finite" in response.json()["detail"]


def test_non_finite_metadata_is_rejected(api: httpx.Client) -> None:
    content = '{"name": "s", "parameters": [{"name": "x", "low": 0, "high": 1}], '
    content += '"metadata": {"geometry": {"size": [1.0, NaN]}}}'
    response = api.post(
        "/v1/studies", content=content, headers={"content-type": "application/json"}
    )
    assert response.status_code == 422
    assert "geometry.size[1]" in response.json()["detail"]


def test_a_body_that_is_not_json_is_rejected_readably(api: httpx.Client) -> None:
    response = api.post(
        "/v1/studies", content="{name: s", headers={"content-type": "application/json"}
    )
    assert response.status_code == 422
    assert "not valid JSON" in response.json()["detail"]


def test_study_counts_best_and_model_follow_the_trials(api: httpx.Client) -> None:
    make_study(api, "s", settings={"n_initial": 2, "lease_seconds": 60})
    told = ask_tell(api, "s", 3)
    pending = api.post("/v1/studies/s/ask").json()
    failed = api.post("/v1/studies/s/ask").json()
    api.post(f"/v1/studies/s/trials/{failed['trial_id']}/fail", json={"reason": "fell over"})
    study = api.get("/v1/studies/s").json()
    assert study["counts"] == {"pending": 1, "complete": 3, "failed": 1, "expired": 0}
    best = max(told, key=lambda t: t["reward"])
    assert study["best"]["id"] == best["id"] and study["best"]["reward"] == best["reward"]
    model = study["model"]
    assert set(model["widths"]) == {"x", "y"}
    assert model["amplitude"] > 0 and model["noise"] > 0 and model["kappa"] > 0
    assert pending["trial_id"] not in {t["id"] for t in told}


def test_docs_and_openapi_are_served(api: httpx.Client) -> None:
    assert api.get("/docs").status_code == 200
    schema = api.get("/openapi.json").json()
    assert "/v1/studies/{name}/trials/{trial_id}/tell" in schema["paths"]


def test_the_study_says_when_its_search_exploits_one_mode(api: httpx.Client) -> None:
    # Fixed hyperparameters, κ fixed at 1: far from the data the merit is κσa = 0.3, below the
    # best reward 1.0, and the last five trials sit within a fraction of a width.
    settings = {"amplitude": 0.3, "noise": 0.01, "widths": 0.1, "standardize": False,
                "n_initial": 2, "kappa_growth": 0.0}  # fmt: skip
    parameters = [{"name": "x", "low": 0.0, "high": 1.0}]
    make_study(api, "mode", parameters=parameters, settings=settings)
    points = [(0.1, 0.0), (0.9, 0.0), (0.5, 1.0), (0.51, 1.0), (0.49, 1.0), (0.505, 1.0)]
    for x, reward in points:
        made = api.post("/v1/studies/mode/trials", json={"params": {"x": x}, "reward": reward})
        assert made.status_code == 201, made.text
    model = api.get("/v1/studies/mode").json()["model"]
    assert model["search"] == "exploring"  # five trials after the design are not told yet
    api.post("/v1/studies/mode/trials", json={"params": {"x": 0.495}, "reward": 1.0})
    model = api.get("/v1/studies/mode").json()["model"]
    assert model["search"] == "exploiting one mode"
    assert "below the best told reward" in model["search_note"]
    assert model["merit_at_infinity"] == pytest.approx(0.3)


def test_a_deleted_study_is_gone_with_its_trials_and_its_name_is_free(api: httpx.Client) -> None:
    make_study(api, initial_points=INITIAL)
    for _ in range(3):
        asked = api.post("/v1/studies/s/ask", json={}).json()
        api.post(f"/v1/studies/s/trials/{asked['trial_id']}/tell", json={"reward": 0.5})
    gone = api.delete("/v1/studies/s")
    assert gone.status_code == 204
    assert api.get("/v1/studies/s").status_code == 404
    assert api.get("/v1/studies/s/trials").status_code == 404
    assert api.delete("/v1/studies/s").status_code == 404
    make_study(api, initial_points=INITIAL)  # the same name again: a new, empty study
    assert api.get("/v1/studies/s/trials").json() == []
    first = api.post("/v1/studies/s/ask", json={}).json()
    assert first["params"] == INITIAL[0]
    assert api.get("/v1/studies/s").json()["counts"]["pending"] == 1


def test_the_settings_reference_lists_every_key_default_and_preset(api: httpx.Client) -> None:
    from app.optimizer import PRESETS, SETTINGS_VERSION

    answer = api.get("/v1/settings")
    assert answer.status_code == 200, answer.text
    body = answer.json()
    assert body["version"] == SETTINGS_VERSION
    keys = {k["name"]: k for k in body["keys"]}
    assert set(keys) == set(Settings().to_dict()) | {"lease_seconds"}
    for name, value in Settings().to_dict().items():
        assert keys[name]["default"] == value and keys[name]["meaning"] and keys[name]["bounds"]
    assert "1…1000" in keys["max_iterations"]["bounds"]
    assert set(body["presets"]) == set(PRESETS)
    assert body["presets"]["paper-1d"]["widths"] == 0.1 and body["presets"]["default"] == {}


def test_a_study_that_minimises_finds_the_lowest_cost_and_shows_it_as_told(
    api: httpx.Client,
) -> None:
    made = api.post(
        "/v1/studies",
        json={"name": "cost", "parameters": PARAMETERS, "direction": "minimize", "seed": 1},
    )
    assert made.status_code == 201 and made.json()["direction"] == "minimize"
    costs = []
    for _ in range(16):
        asked = api.post("/v1/studies/cost/ask", json={}).json()
        cost = 3.0 - reward_of(asked["params"])  # lowest at the reward's peak
        costs.append(cost)
        api.post(f"/v1/studies/cost/trials/{asked['trial_id']}/tell", json={"reward": cost})
    study = api.get("/v1/studies/cost").json()
    assert study["best"]["reward"] == pytest.approx(min(costs))
    assert min(costs[8:]) < min(costs[:8])  # the model-chosen trials went down
    rec = api.get("/v1/studies/cost/recommendation").json()
    assert 1.9 < rec["mean"] < 3.0  # in the told units
    assert api.get("/v1/studies/s").status_code == 404
    bad = api.post("/v1/studies", json={"name": "x", "parameters": PARAMETERS, "direction": "down"})
    assert bad.status_code == 422
