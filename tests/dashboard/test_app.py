"""The dashboard against a real `merit serve`: empty, seeded, through a server restart."""

from __future__ import annotations

from collections.abc import Iterator

import numpy as np
import pytest
import viser

from app.client import MeritClient
from dashboard.app import Dashboard
from dashboard.page import NO_STUDY
from dashboard.source import connect
from tests.dashboard._seed import STUDY, seed_grasp_study


@pytest.fixture
def viser_server() -> Iterator[viser.ViserServer]:
    """Give a viser server on a free port of 127.0.0.1, stopped afterwards."""
    server = viser.ViserServer(host="127.0.0.1", port=0, verbose=False)
    yield server
    server.stop()


def test_dashboard_shows_an_empty_server_then_a_study_and_survives_a_restart(
    merit_server, viser_server
):
    source = connect(merit_server.url)
    dashboard = Dashboard(viser_server, source)
    viewer = dashboard.add_server_viewer()
    page = viewer.page

    dashboard.refresh()
    assert "reachable" in page.status.content
    assert page.study.value == NO_STUDY
    assert "No study on the server yet" in page.summary.content

    client = MeritClient(merit_server.url, retries=0)
    count = seed_grasp_study(client, asks=1, rng=np.random.default_rng(0))
    timing = dashboard.refresh()
    assert timing.changed and timing.trials == count
    assert page.study.value == STUDY
    assert f"{count} complete · 0 pending" in page.summary.content
    # Plot A has one point per complete trial; B and C only the mode-search choices.
    x, reward, best, infinity = page.returns.data
    assert len(x) == count and np.all(np.diff(best) >= 0) and best[-1] == reward.max()
    assert np.all(np.isfinite(infinity))
    assert len(page.confidence.data[0]) == 1
    # The slice is predicted along the first parameter through the best trial.
    assert page.slice_parameter.value == "x"
    assert np.isfinite(page.merit_slice.data[1]).sum() >= 61
    # Every tried hand pose is a frame.
    assert len(viewer.scene.hand_points.points) == count
    assert viewer.scene.best_hand.visible

    # Every trial in the table, with its parameters; the viewer's filter applies at once.
    assert page.recent.content.splitlines()[0].startswith("| # | state | return | x | y | z |")
    assert f"{count} trials shown" in page.table_pages.content
    page.table_state.value = "pending"  # type: ignore[misc]
    assert dashboard.refresh().changed and page.recent.content == "No pending trials."
    assert viewer.table is not None and viewer.table.csv.count("\n") == 1  # the header only
    page.table_state.value = "all"  # type: ignore[misc]
    dashboard.refresh()

    # Nothing changed: nothing is sent again.
    assert dashboard.refresh().changed is False

    merit_server.stop()
    dashboard.refresh()
    assert "server unreachable" in page.status.content
    merit_server.start()
    dashboard.refresh()
    assert "reachable" in page.status.content and "unreachable" not in page.status.content
    assert f"{count} complete" in page.summary.content
    source.close()


def test_dashboard_reports_a_wrong_token_as_a_server_error(start_server, sqlite_url, viser_server):
    server = start_server(sqlite_url, token="right")
    dashboard = Dashboard(viser_server, connect(server.url, token="wrong"))
    viewer = dashboard.add_server_viewer()
    dashboard.refresh()
    assert "server error" in viewer.page.status.content
    assert "401" in viewer.page.status.content


@pytest.mark.parametrize("follow", [True, False])
def test_a_following_dashboard_switches_to_a_new_study(
    merit_server, viser_server, monkeypatch, follow
):
    from tests.app.helpers import FAST, PARAMETERS

    monkeypatch.setattr("dashboard.app.LIST_EVERY_S", 0.0)  # re-read the list on every poll
    client = MeritClient(merit_server.url, retries=0)
    client.create_study("first", PARAMETERS, settings=FAST)
    client.create_study("second", PARAMETERS, settings=FAST)
    source = connect(merit_server.url)
    dashboard = Dashboard(viser_server, source, study="first", follow=follow)
    viewer = dashboard.add_server_viewer()
    dashboard.refresh()
    assert viewer.page.study.value == "first"  # the preferred one, though not the newest
    client.create_study("third", PARAMETERS, settings=FAST)
    dashboard.refresh()
    assert viewer.page.study.value == ("third" if follow else "first")
    source.close()


def test_a_pd_study_says_nothing_yet_then_replays_its_best_episode(merit_server, viser_server):
    import time

    from dashboard.page import NOTHING_YET
    from sim_worker.tasks import get_task
    from sim_worker.worker import ensure_study, run_loop

    client = MeritClient(merit_server.url, retries=0)
    task = get_task("pd")
    ensure_study(client, task, "arm", np.random.default_rng(0))
    source = connect(merit_server.url)
    dashboard = Dashboard(viser_server, source)
    viewer = dashboard.add_server_viewer()
    page, scene = viewer.page, viewer.scene
    dashboard.refresh()
    assert "Nothing to replay yet" in page.replay_note.content
    assert NOTHING_YET in page.returns_note.content and NOTHING_YET in page.confidence_note.content
    assert "Nothing yet" in page.importance.content and "nothing yet" in page.legend.content
    assert scene.arm.visible and scene.replay is None  # the static arm, until a replay

    run_loop(client, task, "arm", episodes=2, seed=9, progress=False)
    deadline = time.monotonic() + 120
    while scene.replay is None and time.monotonic() < deadline:
        dashboard.refresh()  # the first refresh asks for the simulation, a later one shows it
        time.sleep(0.2)
    replay = scene.replay
    assert replay is not None, page.replay_note.content
    best = client.get_study("arm")["best"]
    assert replay.trial_id == best["id"] and replay.reward == best["reward"]
    assert "re-simulated in MuJoCo" in page.replay_note.content
    assert not scene.arm.visible and scene.replay_root.visible  # the replayed arm instead
    assert NOTHING_YET not in page.returns_note.content
    assert "| kp_elbow | 0.2 | 12.5 % |" in page.importance.content  # 8 equal set widths
    assert page.replay_time.max == pytest.approx(1.5) and scene.frame == 0
    start = page.replay_readout.content
    page.replay_time.value = 0.5  # type: ignore[misc]  # the slider moves the arm
    assert scene.frame == 25 and page.replay_readout.content != start
    source.close()


def test_the_parallel_plot_the_contour_and_the_labelled_cloud_of_an_outside_study(
    merit_server, viser_server
):
    """A study of no known task: its parallel-coordinates image, a contour predicted on a
    30×30 grid in one request (again for another pair of parameters), and the 3-D cloud over
    its three most important parameters with labelled axes."""
    import time

    from tests.app.helpers import FAST

    client = MeritClient(merit_server.url, retries=0)
    parameters = [
        {"name": "kp", "low": 0.1, "high": 100.0, "log": True},
        {"name": "kd", "low": 0.0, "high": 1.0},
        {"name": "gain", "low": -1.0, "high": 1.0},
    ]
    client.create_study("gym", parameters, settings={**FAST, "widths": [0.2, 0.5, 0.1]})
    rng = np.random.default_rng(1)
    for _ in range(8):
        params = {"kp": float(10 ** rng.uniform(-1, 2)), "kd": float(rng.uniform()),
                  "gain": float(rng.uniform(-1, 1))}  # fmt: skip
        client.add_trial("gym", params, float(-100 * rng.uniform()))
    source = connect(merit_server.url)
    asked: list[int] = []
    predict = source.predict

    def counting(study, points):
        asked.append(len(points))
        return predict(study, points)

    source.predict = counting  # type: ignore[method-assign]
    dashboard = Dashboard(viser_server, source)
    viewer = dashboard.add_server_viewer()
    page = viewer.page
    dashboard.start()
    try:

        def wait(condition, what):
            deadline = time.monotonic() + 90
            while not condition() and time.monotonic() < deadline:
                time.sleep(0.2)
            assert condition(), what

        wait(lambda: viewer.shown.get("parallel") and viewer.shown.get("contour"), "no images")
        assert page.parallel.visible and page.contour.visible
        assert page.parallel.image.shape[2] == 3 and page.contour.image.shape[1] == 768
        assert 900 in asked  # the whole contour grid, in one request
        assert (page.contour_x.value, page.contour_y.value) == ("kp", "kd")
        assert tuple(page.contour_x.options) == ("kp", "kd", "gain")  # its parameters
        shown = viewer.shown["contour"]
        asked.clear()
        page.contour_y.value = "gain"  # type: ignore[misc]
        wait(lambda: viewer.shown.get("contour") != shown, "no contour for kp and gain")
        assert asked.count(900) == 1
        # The 3-D view: x, y, z are gain, kp, kd (widths 0.1, 0.2, 0.5), labelled.
        labels = [label.text for label in viewer.scene.cloud_labels]
        assert labels == ["gain: -1 … 1", "kp: 0.1 … 100, log", "kd: 0 … 1"]
        assert viewer.scene.cloud.visible and len(viewer.scene.cloud.points) == 8
    finally:
        dashboard.stop()
        source.close()


def test_a_read_that_fails_once_stopped_ends_its_thread_quietly(
    merit_server, viser_server, monkeypatch
):
    """The caller may close the client while a model read is under way (the bench did, at
    10,000 trials): that read's "client has been closed" is no error to report."""
    import threading

    dashboard = Dashboard(viser_server, connect(merit_server.url))
    raised: list[BaseException | None] = []
    monkeypatch.setattr(threading, "excepthook", lambda args: raised.append(args.exc_value))

    def model_loop() -> None:
        dashboard._stop.wait(30)
        raise RuntimeError("Cannot send a request, as the client has been closed.")

    monkeypatch.setattr(dashboard, "_model_loop", model_loop)
    dashboard.start()
    dashboard.stop()
    assert raised == []
    # Before stop() an error is a bug, and it is reported.
    thread = threading.Thread(target=dashboard._run, args=(lambda: 1 / 0,))
    dashboard._stop.clear()
    thread.start()
    thread.join()
    assert len(raised) == 1 and isinstance(raised[0], ZeroDivisionError)
