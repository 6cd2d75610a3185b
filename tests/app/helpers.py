"""Small builders shared by the service tests."""

from __future__ import annotations

from typing import Any

import httpx

PARAMETERS = [{"name": "x", "low": 0.0, "high": 1.0}, {"name": "y", "low": -2.0, "high": 2.0}]
INITIAL = [{"x": 0.25, "y": -1.0}, {"x": 0.75, "y": 1.0}]
# Fixed hyperparameters and few mode-search starts: asks in tens of milliseconds, so the suite
# stays fast; the marginal-likelihood fit is the optimizer's tests' business.
FAST = {"amplitude": 1.0, "noise": 0.1, "widths": 0.3, "max_starts": 4, "extra_starts": 1}


def make_study(
    api: httpx.Client,
    name: str = "s",
    parameters: list[dict[str, Any]] | None = None,
    settings: dict[str, Any] | None = None,
    **extra: Any,
) -> dict[str, Any]:
    """Creates a study through the API (2-D, FAST settings by default) and gives its JSON."""
    body = {
        "name": name,
        "parameters": parameters or PARAMETERS,
        "settings": {**FAST, **(settings or {})},
        **extra,
    }
    response = api.post("/v1/studies", json=body)
    assert response.status_code == 201, response.text
    study: dict[str, Any] = response.json()
    return study


def reward_of(params: dict[str, float]) -> float:
    """Gives a cheap, smooth reward in [0, 1] with its peak at x=0.6, y=0.5."""
    return float(1.0 / (1.0 + 4 * (params["x"] - 0.6) ** 2 + 0.25 * (params["y"] - 0.5) ** 2))


def ask_tell(api: httpx.Client, study: str, n: int) -> list[dict[str, Any]]:
    """Runs n ask → tell rounds with `reward_of` and gives the told trials."""
    told = []
    for _ in range(n):
        asked = api.post(f"/v1/studies/{study}/ask", json={"worker": "t"})
        assert asked.status_code == 200, asked.text
        answer = asked.json()
        tell = api.post(
            f"/v1/studies/{study}/trials/{answer['trial_id']}/tell",
            json={"reward": reward_of(answer["params"])},
        )
        assert tell.status_code == 200, tell.text
        told.append(tell.json())
    return told
