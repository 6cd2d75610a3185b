"""The Python client against a real server: answers, error messages and retries."""

from __future__ import annotations

import socket
import threading
import time
from pathlib import Path

import httpx
import pytest

from app.client import MeritAPIError, MeritClient
from tests.app.helpers import FAST, PARAMETERS
from tests.conftest import ServerProcess, free_port


def test_the_client_covers_the_whole_api(merit_server: ServerProcess) -> None:
    with MeritClient(merit_server.url, retries=0) as client:
        assert client.health() == {"status": "ok"}
        study = client.create_study(
            "c", PARAMETERS, settings={**FAST, "n_initial": 2}, metadata={"task": "test"}, seed=3
        )
        assert study["name"] == "c" and study["seed"] == 3
        assert client.studies()[0]["metadata"] is None
        assert client.studies(full=True)[0]["metadata"] == {"task": "test"}
        asked = client.ask("c", worker="me")
        assert client.heartbeat("c", asked["trial_id"])["state"] == "pending"
        told = client.tell("c", asked["trial_id"], 0.5, info={"k": 1})
        assert told["state"] == "complete" and told["info"] == {"k": 1}
        assert client.tell("c", asked["trial_id"], 0.5, info={"k": 1}) == told
        failed = client.fail("c", client.ask("c")["trial_id"], reason="broke")
        assert failed["state"] == "failed"
        added = client.add_trial("c", {"x": 0.5, "y": 0.0}, 0.7)
        assert added["state"] == "complete"
        assert [t["id"] for t in client.trials("c", state="complete")] == [told["id"], added["id"]]
        assert client.trials_csv("c").startswith("id,number,state,x,y,reward")
        predictions = client.predict("c", [{"x": 0.5, "y": 0.0}, {"x": 0.1, "y": 1.0}])
        assert len(predictions) == 2 and set(predictions[0]) == {"mean", "std", "merit", "noise"}
        assert client.get_study("c")["counts"]["complete"] == 2
        assert client.recommendation("c")["trial_id"] in (told["id"], added["id"])
        assert {k["name"] for k in client.settings()["keys"]} >= {"kappa", "lease_seconds"}
        client.delete_study("c")
        assert client.studies() == []


def test_error_answers_become_exceptions_with_the_servers_message(
    merit_server: ServerProcess,
) -> None:
    with MeritClient(merit_server.url, retries=0) as client:
        with pytest.raises(MeritAPIError) as missing:
            client.get_study("nope")
        assert missing.value.status_code == 404
        assert "no study named 'nope'" in missing.value.message
        client.create_study("c", PARAMETERS, settings=FAST)
        trial_id = client.ask("c")["trial_id"]
        client.tell("c", trial_id, 0.1)
        with pytest.raises(MeritAPIError) as conflict:
            client.tell("c", trial_id, 0.2)
        assert conflict.value.status_code == 409 and "already told" in str(conflict.value)
        with pytest.raises(MeritAPIError) as invalid:
            client.add_trial("c", {"x": 5.0, "y": 0.0}, 0.5)
        assert invalid.value.status_code == 422 and "outside its bounds" in invalid.value.message
        with pytest.raises(ValueError, match="finite"):
            client.tell("c", client.ask("c")["trial_id"], float("nan"))


def test_connection_errors_are_retried_until_the_server_is_up(
    sqlite_url: str, tmp_path: Path
) -> None:
    server = ServerProcess(sqlite_url, cwd=tmp_path)
    starter = threading.Timer(1.0, server.start)
    started = time.monotonic()
    starter.start()
    try:
        with MeritClient(server.url, retries=8) as client:
            assert client.health() == {"status": "ok"}
        assert time.monotonic() - started >= 1.0
    finally:
        starter.join()
        server.stop()


def test_an_unreachable_server_raises_after_the_retries() -> None:
    client = MeritClient(f"http://127.0.0.1:{free_port()}", retries=1)
    with client, pytest.raises(httpx.TransportError) as error:
        client.health()
    assert any("unreachable after 1 retries" in note for note in error.value.__notes__)


def test_a_client_that_does_not_retry_timeouts_gives_a_504_at_once() -> None:
    with socket.socket() as listener:  # accepts, never answers
        listener.bind(("127.0.0.1", 0))
        listener.listen()
        url = f"http://127.0.0.1:{listener.getsockname()[1]}"
        client = MeritClient(url, timeout=0.3, retries=3, retry_timeouts=False)
        started = time.monotonic()
        with client, pytest.raises(MeritAPIError) as error:
            client.health()
    assert error.value.status_code == 504 and "in time" in error.value.message
    assert time.monotonic() - started < 2.0  # one timeout, no retries


def test_the_grasp_orientation_travels_as_a_matrix() -> None:
    from app.client.tasks import GRASP_R0, grasp_orientation, hand_r0

    assert hand_r0({"orientation": grasp_orientation()}) == GRASP_R0
    turned = [[1, 0, 0], [0, 0, -1], [0, 1, 0]]
    assert hand_r0({"orientation": {"R0": turned}}) == (
        (1.0, 0.0, 0.0),
        (0.0, 0.0, -1.0),
        (0.0, 1.0, 0.0),
    )
    # Studies made before stored a sentence: the task's own R0.
    assert hand_r0({"orientation": "R = Rz(azimuth) Ry(-elevation) R0 Rz(roll)"}) == GRASP_R0
