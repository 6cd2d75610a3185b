"""Parameters as users write them, through the REST API on both backends: a log-scale gain, an
integer count and a choice, asked, told, listed, exported, predicted and recommended in the
user's own values."""

from __future__ import annotations

import csv
import io
import math
from typing import Any

import httpx
import pytest

PARAMETERS: list[dict[str, Any]] = [
    {"name": "kp", "low": 1.0, "high": 10_000.0, "log": True},
    {"name": "n", "low": 1, "high": 8, "type": "int"},
    {"name": "finger", "choices": ["thumb", "index", "middle"]},
    {"name": "x", "low": 0.0, "high": 1.0},
]
SETTINGS = {"amplitude": 1.0, "noise": 0.05, "max_starts": 4, "extra_starts": 1, "n_initial": 6}


def reward(params: dict[str, Any]) -> float:
    """Best at kp = 100 (a decade from either end on the log scale), n = 5, the index finger."""
    bonus = {"thumb": 0.0, "index": 1.0, "middle": 0.3}[params["finger"]]
    return (
        bonus
        - (math.log10(params["kp"]) - 2.0) ** 2
        - 0.1 * (params["n"] - 5) ** 2
        - (params["x"] - 0.5) ** 2
    )


def _create(api: httpx.Client, **extra: Any) -> dict[str, Any]:
    body = {"name": "typed", "parameters": PARAMETERS, "settings": SETTINGS, **extra}
    answer = api.post("/v1/studies", json=body)
    assert answer.status_code == 201, answer.text
    created: dict[str, Any] = answer.json()
    return created


def _check_values(params: dict[str, Any]) -> None:
    assert isinstance(params["kp"], float) and 1.0 <= params["kp"] <= 10_000.0
    assert isinstance(params["n"], int) and 1 <= params["n"] <= 8
    assert params["finger"] in ("thumb", "index", "middle")
    assert isinstance(params["x"], float) and 0.0 <= params["x"] <= 1.0


def test_typed_parameters_are_asked_told_and_shown_in_the_users_values(
    api: httpx.Client,
) -> None:
    study = _create(api)
    kinds = [p.get("type", "float") for p in study["parameters"]]
    assert kinds == ["float", "int", "choice", "float"]
    assert "type" not in study["parameters"][0] and "choices" not in study["parameters"][0]
    assert study["parameters"][0]["log"] is True
    assert study["parameters"][2]["choices"] == ["thumb", "index", "middle"]
    seen_fingers = set()
    for _ in range(30):
        asked = api.post("/v1/studies/typed/ask").json()
        _check_values(asked["params"])
        seen_fingers.add(asked["params"]["finger"])
        told = api.post(
            f"/v1/studies/typed/trials/{asked['trial_id']}/tell",
            json={"reward": reward(asked["params"])},
        )
        assert told.status_code == 200, told.text
        assert told.json()["params"] == asked["params"]
    assert len(seen_fingers) >= 2  # the design tries more than one choice
    best = api.get("/v1/studies/typed").json()["best"]
    assert best["params"]["finger"] == "index", best
    assert 10 <= best["params"]["kp"] <= 1000 and 3 <= best["params"]["n"] <= 7, best
    recommended = api.get("/v1/studies/typed/recommendation").json()
    _check_values(recommended["params"])

    rows = list(csv.DictReader(io.StringIO(api.get("/v1/studies/typed/trials?format=csv").text)))
    assert len(rows) == 30 and {r["finger"] for r in rows} == seen_fingers
    assert all(r["n"].isdigit() for r in rows)

    points = [best["params"], {**best["params"], "finger": "thumb"}]
    mean_best, mean_thumb = (
        p["mean"]
        for p in api.post("/v1/studies/typed/predict", json={"points": points}).json()[
            "predictions"
        ]
    )
    assert mean_best > mean_thumb


def test_initial_points_and_imported_trials_take_choices_and_whole_numbers(
    api: httpx.Client,
) -> None:
    initial = [{"kp": 10.0, "n": 2, "finger": "middle", "x": 0.25}]
    _create(api, initial_points=initial)
    first = api.post("/v1/studies/typed/ask").json()
    assert first["params"] == initial[0] and first["initial"] is True
    added = api.post(
        "/v1/studies/typed/trials",
        json={"params": {"kp": 100, "n": 5.0, "finger": "index", "x": 0.5}, "reward": 1.0},
    )
    assert added.status_code == 201, added.text
    assert added.json()["params"] == {"kp": 100.0, "n": 5, "finger": "index", "x": 0.5}
    assert api.post("/v1/studies/typed/ask").status_code == 200


@pytest.mark.parametrize(
    ("params", "words"),
    [
        ({"kp": 100, "n": 5, "finger": "pinky", "x": 0.5}, "not one of its choices"),
        ({"kp": 100, "n": 2.5, "finger": "index", "x": 0.5}, "whole number"),
        ({"kp": 0.5, "n": 2, "finger": "index", "x": 0.5}, "outside its bounds"),
        ({"kp": 100, "n": 2, "finger": 1, "x": 0.5}, "not one of its choices"),
        ({"kp": "100", "n": 2, "finger": "index", "x": 0.5}, "takes a number"),
        ({"kp": 100, "n": True, "finger": "index", "x": 0.5}, "takes a number"),
    ],
)
def test_a_value_the_parameter_cannot_take_is_refused_and_changes_nothing(
    api: httpx.Client, params: dict[str, Any], words: str
) -> None:
    _create(api)
    answer = api.post("/v1/studies/typed/trials", json={"params": params, "reward": 1.0})
    assert answer.status_code == 422 and words in answer.json()["detail"], answer.text
    assert api.get("/v1/studies/typed").json()["counts"]["complete"] == 0


@pytest.mark.parametrize(
    ("parameter", "words"),
    [
        ({"name": "c", "choices": ["a"]}, "choices"),
        ({"name": "c", "choices": ["a", "a"]}, "repeated choices"),
        ({"name": "c", "choices": ["a", "b"], "low": 0}, "takes no low"),
        ({"name": "k", "low": 0, "high": 10, "log": True}, "low > 0"),
        ({"name": "n", "low": 0.5, "high": 8, "type": "int"}, "whole numbers"),
        ({"name": "n", "low": 0, "type": "int"}, "needs low and high"),
        ({"name": "c", "type": "choice"}, "needs `choices`"),
        ({"name": "k", "low": 1e-300, "high": 1e300, "log": True}, "beyond"),
    ],
)
def test_a_parameter_that_cannot_be_searched_is_refused_with_its_reason(
    api: httpx.Client, parameter: dict[str, Any], words: str
) -> None:
    answer = api.post("/v1/studies", json={"name": "bad", "parameters": [parameter]})
    assert answer.status_code == 422 and words in answer.json()["detail"], answer.text
