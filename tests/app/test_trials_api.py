"""Ask, tell, fail, heartbeat, leases, added trials, listing and predictions, on both backends."""

from __future__ import annotations

import csv
import io
import time
from typing import Any

import httpx
import numpy as np
import pytest

from tests.app.helpers import FAST, INITIAL, PARAMETERS, ask_tell, make_study, reward_of


def _ask(api: httpx.Client, study: str = "s", worker: str | None = None) -> dict[str, Any]:
    response = api.post(f"/v1/studies/{study}/ask", json={"worker": worker})
    assert response.status_code == 200, response.text
    answer: dict[str, Any] = response.json()
    return answer


def _tell(api: httpx.Client, trial_id: object, reward: object, study: str = "s") -> httpx.Response:
    return api.post(f"/v1/studies/{study}/trials/{trial_id}/tell", json={"reward": reward})


def test_initial_points_are_served_first_in_order(api: httpx.Client) -> None:
    make_study(api, initial_points=INITIAL)
    first, second = _ask(api, worker="w1"), _ask(api)
    assert first["params"] == INITIAL[0] and second["params"] == INITIAL[1]
    assert first["initial"] is True and second["initial"] is True
    assert first["trial_id"] != second["trial_id"]
    trial = api.get("/v1/studies/s/trials").json()[0]
    assert trial["state"] == "pending" and trial["worker"] == "w1"
    assert trial["lease_expires_at"] == first["lease_expires_at"]
    assert set(first) >= {"trial_id", "params", "mean", "std", "merit", "confidence_share"}


def test_asks_after_the_initial_design_are_modes_inside_the_bounds(api: httpx.Client) -> None:
    make_study(api, settings={"n_initial": 2})
    ask_tell(api, "s", 4)
    answer = _ask(api)
    assert answer["initial"] is False
    params = answer["params"]
    assert isinstance(params, dict)
    assert 0.0 <= params["x"] <= 1.0 and -2.0 <= params["y"] <= 2.0
    mean, std, merit = answer["mean"], answer["std"], answer["merit"]
    assert isinstance(mean, float) and isinstance(std, float) and isinstance(merit, float)
    # Sec. II: the merit is the upper confidence bound μ + κσ (κ from the study's model).
    kappa = api.get("/v1/studies/s").json()["model"]["kappa"]
    assert merit == pytest.approx(mean + kappa * std, rel=1e-9, abs=1e-12)


@pytest.mark.parametrize("settings", [FAST, {}], ids=["fixed", "fitted"])
@pytest.mark.timeout(120)
def test_the_server_answers_as_an_optimizer_rebuilt_from_its_trials(
    api: httpx.Client, settings: dict[str, Any]
) -> None:
    """The cached model is never stale: every ask equals a fresh rebuild's suggestion."""
    from app.optimizer import Optimizer

    chosen = {**settings, "n_initial": 3}
    body = {"name": "s", "parameters": PARAMETERS, "settings": chosen, "seed": 7}
    study = api.post("/v1/studies", json=body).json()
    bounds = [(p["low"], p["high"]) for p in study["parameters"]]
    told: list[tuple[list[float], float]] = []
    pending: list[list[float]] = []
    for round_ in range(7):
        fresh = Optimizer(bounds, seed=7, settings=chosen)
        for x, reward in told:
            fresh.tell(np.array(x), reward)
        fresh.set_pending(np.array(pending).reshape(len(pending), 2))
        expected = fresh.suggest()
        if told:
            # Refits run in the background: the server answers as the rebuild once its fit is in.
            _wait_for_fit(api, fresh.hyperparameters["fitted_trials"])
        answer = _ask(api)
        params = answer["params"]
        assert isinstance(params, dict)
        x = [params["x"], params["y"]]
        np.testing.assert_allclose(x, expected.x, rtol=1e-9, atol=1e-12)
        if round_ % 3 == 2:
            pending.append(x)  # left pending: a believer in every later ask
            continue
        reward = reward_of(params)
        assert _tell(api, answer["trial_id"], reward).status_code == 200
        told.append((x, reward))
    fresh.tell(np.array(told[-1][0]), told[-1][1])
    fresh.set_pending(np.array(pending))
    hyper = fresh.hyperparameters
    _wait_for_fit(api, hyper["fitted_trials"])
    model = api.get("/v1/studies/s").json()["model"]
    assert model["fitted_trials"] == hyper["fitted_trials"]
    assert model["amplitude"] == pytest.approx(hyper["amplitude"], rel=1e-12)
    assert list(model["widths"].values()) == pytest.approx(hyper["widths"], rel=1e-12)
    assert model["merit_at_infinity"] == pytest.approx(hyper["merit_at_infinity"], rel=1e-12)


def _wait_for_fit(api: httpx.Client, fitted_trials: int | None, timeout: float = 60.0) -> None:
    deadline = time.monotonic() + timeout
    while api.get("/v1/studies/s").json()["model"]["fitted_trials"] != fitted_trials:
        assert time.monotonic() < deadline, f"no fit on {fitted_trials} trials in {timeout} s"
        time.sleep(0.02)


def test_a_tell_completes_the_trial_and_repeating_it_is_safe(api: httpx.Client) -> None:
    make_study(api)
    trial_id = _ask(api)["trial_id"]
    body = {"reward": 0.5, "info": {"steps": 3}}
    first = api.post(f"/v1/studies/s/trials/{trial_id}/tell", json=body)
    assert first.status_code == 200
    trial = first.json()
    assert trial["state"] == "complete" and trial["reward"] == 0.5
    assert trial["info"] == {"steps": 3} and trial["told_at"].endswith("Z")
    again = api.post(f"/v1/studies/s/trials/{trial_id}/tell", json=body)
    assert again.status_code == 200 and again.json() == trial
    other = _tell(api, trial_id, 0.7)
    assert other.status_code == 409
    assert "already told reward 0.5" in other.json()["detail"]
    other_info = api.post(
        f"/v1/studies/s/trials/{trial_id}/tell", json={"reward": 0.5, "info": {"steps": 4}}
    )
    assert other_info.status_code == 409
    assert api.get("/v1/studies/s/trials").json()[0]["reward"] == 0.5


@pytest.mark.parametrize("literal", ["NaN", "Infinity", "-Infinity", '"high"', "null"])
def test_a_reward_that_is_not_a_finite_number_is_rejected(api: httpx.Client, literal: str) -> None:
    make_study(api)
    trial_id = _ask(api)["trial_id"]
    response = api.post(
        f"/v1/studies/s/trials/{trial_id}/tell",
        content=f'{{"reward": {literal}}}',
        headers={"content-type": "application/json"},
    )
    assert response.status_code == 422
    assert "reward" in response.json()["detail"]
    assert api.get("/v1/studies/s/trials").json()[0]["state"] == "pending"


def test_a_tell_without_a_reward_says_so(api: httpx.Client) -> None:
    make_study(api)
    trial_id = _ask(api)["trial_id"]
    response = api.post(f"/v1/studies/s/trials/{trial_id}/tell", json={"info": {}})
    assert response.status_code == 422
    assert response.json()["detail"] == "reward: Field required"
    assert response.json()["errors"][0]["loc"] == ["body", "reward"]


def test_unknown_trials_are_not_found(api: httpx.Client) -> None:
    make_study(api, "a")
    make_study(api, "b")
    trial_id = _ask(api, "a")["trial_id"]
    for path in ["/tell", "/fail", "/heartbeat"]:
        body = {"reward": 0.1} if path == "/tell" else None
        response = api.post(f"/v1/studies/a/trials/999{path}", json=body)
        assert response.status_code == 404
        assert "has no trial 999" in response.json()["detail"]
        # A trial is addressed through its own study only.
        assert api.post(f"/v1/studies/b/trials/{trial_id}{path}", json=body).status_code == 404


def test_a_failed_trial_is_known_to_the_model_and_cannot_be_told(api: httpx.Client) -> None:
    make_study(api, initial_points=INITIAL)
    asked = _ask(api)
    failed = api.post(f"/v1/studies/s/trials/{asked['trial_id']}/fail", json={"reason": "e-stop"})
    assert failed.status_code == 200
    assert failed.json()["state"] == "failed" and failed.json()["reason"] == "e-stop"
    assert failed.json()["released"] is False
    again = api.post(f"/v1/studies/s/trials/{asked['trial_id']}/fail")
    assert again.status_code == 200 and again.json()["reason"] == "e-stop"
    told = _tell(api, asked["trial_id"], 0.3)
    assert told.status_code == 409 and "marked failed (e-stop)" in told.json()["detail"]
    # The model counts the failure at its point: the next initial point comes next.
    assert _ask(api)["params"] == INITIAL[1]


def test_retry_releases_the_point_until_it_has_failed_twice(api: httpx.Client) -> None:
    make_study(api, initial_points=INITIAL)
    first = _ask(api)
    body = {"reason": "flaky", "retry": True}
    released = api.post(f"/v1/studies/s/trials/{first['trial_id']}/fail", json=body)
    assert released.status_code == 200 and released.json()["released"] is True
    second = _ask(api)
    assert second["params"] == INITIAL[0]  # released: tried again
    api.post(f"/v1/studies/s/trials/{second['trial_id']}/fail", json=body)
    assert _ask(api)["params"] == INITIAL[1]  # failed twice there: never a third time


def test_repeated_failures_always_get_new_points(api: httpx.Client) -> None:
    make_study(api, initial_points=INITIAL)
    for _ in range(12):  # a study with told trials, then a policy that always crashes
        asked = _ask(api)
        assert _tell(api, asked["trial_id"], reward_of(asked["params"])).status_code == 200
    seen = []
    for _ in range(6):
        asked = _ask(api)
        point = tuple(sorted(asked["params"].items()))
        assert point not in seen, f"{asked['params']} handed out again after failing"
        seen.append(point)
        response = api.post(f"/v1/studies/s/trials/{asked['trial_id']}/fail", json={})
        assert response.status_code == 200


def test_a_complete_trial_cannot_fail(api: httpx.Client) -> None:
    make_study(api)
    trial_id = _ask(api)["trial_id"]
    _tell(api, trial_id, 0.2)
    response = api.post(f"/v1/studies/s/trials/{trial_id}/fail", json={"reason": "late"})
    assert response.status_code == 409 and "cannot fail" in response.json()["detail"]


def test_heartbeat_extends_the_lease_of_a_pending_trial_only(api: httpx.Client) -> None:
    make_study(api, settings={"lease_seconds": 30})
    asked = _ask(api)
    time.sleep(0.05)
    beat = api.post(f"/v1/studies/s/trials/{asked['trial_id']}/heartbeat")
    assert beat.status_code == 200 and beat.json()["state"] == "pending"
    assert beat.json()["lease_expires_at"] > str(asked["lease_expires_at"])
    _tell(api, asked["trial_id"], 0.4)
    late = api.post(f"/v1/studies/s/trials/{asked['trial_id']}/heartbeat")
    assert late.status_code == 409 and "is complete" in late.json()["detail"]


def test_an_expired_trial_is_no_longer_pending_but_a_late_tell_is_stored(
    api: httpx.Client,
) -> None:
    make_study(api, initial_points=INITIAL, settings={"lease_seconds": 0.3})
    asked = _ask(api)
    time.sleep(0.5)
    assert api.get("/v1/studies/s/trials").json()[0]["state"] == "expired"
    assert api.get("/v1/studies/s").json()["counts"]["expired"] == 1
    beat = api.post(f"/v1/studies/s/trials/{asked['trial_id']}/heartbeat")
    assert beat.status_code == 409 and "lease ran out" in beat.json()["detail"]
    # Expired, so not a believer any more: its initial point is handed out again.
    again = _ask(api)
    assert again["params"] == INITIAL[0] and again["trial_id"] != asked["trial_id"]
    late = _tell(api, asked["trial_id"], 0.9)
    assert late.status_code == 200 and late.json()["state"] == "complete"
    assert api.get("/v1/studies/s").json()["counts"]["complete"] == 1


def test_added_trials_are_complete_and_validated(api: httpx.Client) -> None:
    make_study(api)
    response = api.post(
        "/v1/studies/s/trials", json={"params": {"x": 0.1, "y": 0.2}, "reward": 0.3}
    )
    assert response.status_code == 201
    trial = response.json()
    assert trial["state"] == "complete" and trial["params"] == {"x": 0.1, "y": 0.2}
    assert trial["mean"] is None and trial["lease_expires_at"] is None
    for params, words in [
        ({"x": 0.1}, "lacks parameters y"),
        ({"x": 0.1, "y": 0.2, "z": 0.0}, "unknown parameters z"),
        ({"x": 1.5, "y": 0.2}, "x=1.5, outside its bounds [0.0, 1.0]"),
    ]:
        bad = api.post("/v1/studies/s/trials", json={"params": params, "reward": 0.3})
        assert bad.status_code == 422 and words in bad.json()["detail"]
    nan = api.post(
        "/v1/studies/s/trials",
        content='{"params": {"x": NaN, "y": 0}, "reward": 0.1}',
        headers={"content-type": "application/json"},
    )
    assert nan.status_code == 422
    assert "params: x must be a finite number, not nan" in nan.json()["detail"]
    assert len(api.get("/v1/studies/s/trials").json()) == 1


def test_trials_are_listed_as_json_by_state_and_as_csv(api: httpx.Client) -> None:
    make_study(api, settings={"n_initial": 2})
    told = ask_tell(api, "s", 2)
    pending = _ask(api)
    listed = api.get("/v1/studies/s/trials").json()
    assert [t["id"] for t in listed] == [told[0]["id"], told[1]["id"], pending["trial_id"]]
    only = api.get("/v1/studies/s/trials", params={"state": "complete"}).json()
    assert [t["id"] for t in only] == [t["id"] for t in told]
    response = api.get("/v1/studies/s/trials", params={"format": "csv"})
    assert response.status_code == 200 and response.headers["content-type"].startswith("text/csv")
    rows = list(csv.DictReader(io.StringIO(response.text)))
    assert [int(r["id"]) for r in rows] == [t["id"] for t in listed]
    assert float(rows[0]["x"]) == listed[0]["params"]["x"]
    assert float(rows[1]["reward"]) == told[1]["reward"]
    assert rows[2]["state"] == "pending" and rows[2]["reward"] == ""
    assert api.get("/v1/studies/s/trials", params={"format": "xml"}).status_code == 422


def test_after_gives_what_a_copy_up_to_that_number_may_lack(api: httpx.Client) -> None:
    make_study(api, settings={"n_initial": 4, "lease_seconds": 0.5})
    stale = _ask(api)  # number 0: left to expire
    time.sleep(0.6)
    told = ask_tell(api, "s", 2)  # numbers 1 and 2
    pending = _ask(api)  # number 3, pending

    def after(n: int, **params: Any) -> list[dict[str, Any]]:
        response = api.get("/v1/studies/s/trials", params={"after": n, **params})
        assert response.status_code == 200, response.text
        answer: list[dict[str, Any]] = response.json()
        return answer

    # The new trials, and the ones numbered at or below that may still change.
    assert [t["number"] for t in after(1)] == [0, 2, 3]
    assert [t["state"] for t in after(1)] == ["expired", "complete", "pending"]
    assert [t["number"] for t in after(3)] == [0, 3]
    assert [t["number"] for t in after(-1)] == [0, 1, 2, 3]
    assert [t["number"] for t in after(1, state="complete")] == [2]
    csv_text = api.get("/v1/studies/s/trials", params={"after": 3, "format": "csv"}).text
    rows = list(csv.DictReader(io.StringIO(csv_text)))
    assert [int(r["number"]) for r in rows] == [0, 3]
    # Once told, the late trial is settled: no longer in an answer below its number.
    assert _tell(api, stale["trial_id"], 0.5).status_code == 200
    assert _tell(api, pending["trial_id"], 0.6).status_code == 200
    assert after(3) == []
    assert [t["id"] for t in after(0)] == [t["id"] for t in told] + [pending["trial_id"]]
    for bad in ("-2", "x", str(2**31)):
        response = api.get("/v1/studies/s/trials", params={"after": bad})
        assert response.status_code == 422, bad


def test_predict_gives_the_models_mean_std_and_merit(api: httpx.Client) -> None:
    from app.optimizer import Optimizer

    study = make_study(api, settings={"n_initial": 2})
    told = ask_tell(api, "s", 4)
    points = [{"x": 0.6, "y": 0.5}, {"x": 0.0, "y": -2.0}, told[0]["params"]]
    response = api.post("/v1/studies/s/predict", json={"points": points})
    assert response.status_code == 200
    predictions = response.json()["predictions"]
    assert len(predictions) == 3
    bounds = [(p["low"], p["high"]) for p in study["parameters"]]
    fresh = Optimizer(bounds, seed=0, settings={**FAST, "n_initial": 2})
    for t in told:
        fresh.tell(np.array([t["params"]["x"], t["params"]["y"]]), t["reward"])
    expected = fresh.predict(np.array([[p["x"], p["y"]] for p in points]))
    np.testing.assert_allclose([p["mean"] for p in predictions], expected.mean, rtol=1e-9)
    np.testing.assert_allclose([p["std"] for p in predictions], expected.std, rtol=1e-9)
    np.testing.assert_allclose([p["merit"] for p in predictions], expected.merit, rtol=1e-9)


def test_predict_gives_the_noise_per_point_of_a_heteroscedastic_study(api: httpx.Client) -> None:
    from app.optimizer import Optimizer

    settings = {"n_initial": 2, "noise_model": "heteroscedastic"}
    study = make_study(api, settings=settings)
    assert study["settings"]["noise_model"] == "heteroscedastic"
    rng = np.random.default_rng(0)
    points = [{"x": float(x), "y": float(y)} for x, y in rng.random((12, 2)) * [1.0, 4.0] - [0, 2]]
    for p in points:  # noisy for x > 0.5, clean below
        noise = 0.3 if p["x"] > 0.5 else 0.01
        reward = reward_of(p) + noise * float(rng.standard_normal())
        assert api.post("/v1/studies/s/trials", json={"params": p, "reward": reward}).is_success
    asked = [{"x": 0.1, "y": 0.0}, {"x": 0.9, "y": 0.0}]
    predictions = api.post("/v1/studies/s/predict", json={"points": asked}).json()["predictions"]
    fresh = Optimizer([(0.0, 1.0), (-2.0, 2.0)], seed=0, settings={**FAST, **settings})
    for p, t in zip(points, api.get("/v1/studies/s/trials").json(), strict=True):
        fresh.tell(np.array([p["x"], p["y"]]), t["reward"])
    expected = fresh.predict(np.array([[p["x"], p["y"]] for p in asked]))
    assert expected.noise is not None
    np.testing.assert_allclose([p["noise"] for p in predictions], expected.noise, rtol=1e-9)
    assert predictions[0]["noise"] != predictions[1]["noise"]


def test_predict_validates_its_points(api: httpx.Client) -> None:
    make_study(api)
    for body, words in [
        ({"points": []}, "points"),
        ({"points": [{"x": 0.5}]}, "points[0] lacks parameters y"),
        ({"points": [{"x": 0.5, "y": 0}, {"x": 3, "y": 0}]}, "points[1] has x=3.0, outside"),
    ]:
        response = api.post("/v1/studies/s/predict", json=body)
        assert response.status_code == 422 and words in response.json()["detail"]


def test_values_the_database_cannot_hold_are_rejected_not_crashed_on(api: httpx.Client) -> None:
    make_study(api)
    huge = api.post("/v1/studies/s/trials/99999999999/tell", json={"reward": 0.1})
    assert huge.status_code == 422 and "trial_id" in huge.json()["detail"]
    nul = api.post("/v1/studies/s/ask", json={"worker": "w\u0000"})
    assert nul.status_code == 422 and "worker" in nul.json()["detail"]
    seed = api.post(
        "/v1/studies",
        json={"name": "t", "parameters": [{"name": "x", "low": 0, "high": 1}], "seed": 2**40},
    )
    assert seed.status_code == 422 and "seed" in seed.json()["detail"]


def test_the_recommendation_is_a_told_trial_of_the_best_mean(api: httpx.Client) -> None:
    make_study(api, initial_points=INITIAL)
    none_yet = api.get("/v1/studies/s/recommendation")
    assert none_yet.status_code == 409 and "nothing to recommend" in none_yet.json()["detail"]
    rng = np.random.default_rng(0)
    told = {}
    for _ in range(14):
        asked = _ask(api)
        reward = reward_of(asked["params"]) + float(rng.normal(0.0, 0.05))
        assert _tell(api, asked["trial_id"], reward).status_code == 200
        told[asked["trial_id"]] = (asked["params"], reward)
    rec = api.get("/v1/studies/s/recommendation")
    assert rec.status_code == 200, rec.text
    body = rec.json()
    assert body["trial_id"] in told
    params, reward = told[body["trial_id"]]
    assert body["params"] == pytest.approx(params) and body["reward"] == pytest.approx(reward)
    means = api.post(
        "/v1/studies/s/predict", json={"points": [p for p, _ in told.values()]}
    ).json()["predictions"]
    assert body["mean"] == pytest.approx(max(m["mean"] for m in means))
    assert api.get("/v1/studies/nope/recommendation").status_code == 404


def test_trials_are_numbered_within_their_study(api: httpx.Client) -> None:
    make_study(api, "a", initial_points=INITIAL)
    make_study(api, "b", initial_points=INITIAL)
    numbers: dict[str, list[int]] = {"a": [], "b": []}
    for study in ("a", "b", "a", "a", "b"):
        asked = _ask(api, study)
        numbers[study].append(asked["number"])
        _tell(api, asked["trial_id"], reward_of(asked["params"]), study)
    added = api.post(
        "/v1/studies/b/trials", json={"params": {"x": 0.5, "y": 0.0}, "reward": 0.4}
    ).json()
    assert numbers == {"a": [0, 1, 2], "b": [0, 1]} and added["number"] == 2
    listed = api.get("/v1/studies/b/trials").json()
    assert [t["number"] for t in listed] == [0, 1, 2]
    rows = list(csv.DictReader(io.StringIO(api.get("/v1/studies/a/trials?format=csv").text)))
    assert [r["number"] for r in rows] == ["0", "1", "2"]
