"""Tests of `merit bench replay`: it replays exactly the trials of `merit bench peers`, its
profile holds each width where it says, and its command line rejects bad input."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest

from benchmarks import peer_adapters, peers, replay
from benchmarks.problems import PROBLEMS


def test_a_replay_makes_the_trials_of_the_peers_run() -> None:
    spec = peers.RunSpec("branin", "merit", 1, 14, Path("unused.json"))
    run = peers._trials(spec, PROBLEMS["branin"].make(1))
    report = replay.replay("branin", 1, 14, None, (0.1, 1.0))
    np.testing.assert_array_equal([r["x"] for r in report["runs"]], run["x"])
    np.testing.assert_array_equal([r["expected"] for r in report["runs"]], run["scored"])
    assert report["best_trial"]["reward"] == pytest.approx(float(np.max(run["scored"])))
    # By default it predicts at the known optimum, then at the best trial, beside the truth.
    first, second = report["predictions"]
    np.testing.assert_array_equal(first["x"], PROBLEMS["branin"].make(1).argmax)
    assert first["expected"] == pytest.approx(-0.397887, abs=1e-5)
    np.testing.assert_array_equal(second["x"], run["x"][report["best_trial"]["index"]])
    assert second["std"] >= 0 and second["merit"] >= second["mean"]


def test_without_an_expected_reward_the_truth_is_measured_in_fresh_episodes() -> None:
    # pd's expected return is unknown: the truth at a point is the mean of fresh episodes.
    report = replay.replay("pd", 0, 31, None, (1.0,), episodes=3)
    (best,) = report["predictions"]
    assert best["expected"] is None and report["next"]["expected"] is None
    for point in (best, report["next"]):
        measured = point["measured"]
        assert measured["episodes"] == 3 and measured["std"] >= 0.0
        assert 0.0 <= measured["mean"] <= 1.0
    # At the best trial the episodes return what that trial returned, up to the encoder noise.
    assert best["measured"]["mean"] == pytest.approx(report["best_trial"]["reward"], abs=0.01)
    # The truth's episodes draw from their own stream: the replayed trials stay the run's.
    quiet = replay.replay("pd", 0, 31, None, (1.0,), episodes=0)
    assert quiet["predictions"][0]["measured"] is None and quiet["next"]["measured"] is None
    assert [r["observed"] for r in quiet["runs"]] == [r["observed"] for r in report["runs"]]
    assert "measured" in replay._format(report) and "measured" not in replay._format(quiet)


def test_the_profile_fixes_each_width_at_its_grid_value_and_includes_the_fitted_one() -> None:
    report = replay.replay("branin", 1, 14, None, (0.1, 0.5, 2.0))
    profile = report["profile"]
    assert profile is not None and len(profile["dims"]) == 2
    fitted = profile["fitted"]["widths"]
    for k, rows in enumerate(profile["dims"]):
        assert [r["width"] for r in rows] == sorted({0.1, 0.5, 2.0, float(fitted[k])})
        for row in rows:
            assert row["widths"][k] == row["width"]
            assert np.isfinite(row["objective"])
        marked = [r for r in rows if r["fitted"]]
        assert len(marked) == 1
        # Refitting the rest at the fitted width reaches the fit's objective again: the same
        # objective from the same start (the defaults, or the fit itself where it was made
        # under the flat noise prior: branin has no noise), one parameter fewer.
        assert marked[0]["objective"] <= profile["objective_at_fit"] + 1e-3


def test_fixed_hyperparameters_have_no_profile(monkeypatch: pytest.MonkeyPatch) -> None:
    settings = json.dumps({"widths": 0.3, "amplitude": 1.0, "noise": 0.1})
    monkeypatch.setenv(peer_adapters.MERIT_SETTINGS_ENV, settings)
    report = replay.replay("branin", 0, 10, np.array([[0.0, 5.0]]), (0.5,))
    assert report["profile"] is None
    assert report["merit_settings"] == json.loads(settings)
    assert len(report["predictions"]) == 1


def test_the_command_writes_its_report_and_rejects_bad_points(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    assert replay.main(["--problem", "splines1d", "--seed", "2", "--trials", "8",
                        "--at", "0.5", "--out", str(tmp_path)]) == 0  # fmt: skip
    written = json.loads((tmp_path / "replay-splines1d-seed2-8.json").read_text())
    assert written["trials"] == 8 and len(written["runs"]) == 8
    assert "profile of the fit's objective" in capsys.readouterr().out
    # --at repeats, and takes a point that starts with a minus sign in its --at=X form.
    assert replay.main(["--problem", "branin", "--seed", "0", "--trials", "7", "--at", "1,2",
                        "--at=-3,12", "--grid", "0.5", "--out", str(tmp_path)]) == 0  # fmt: skip
    written = json.loads((tmp_path / "replay-branin-seed0-7.json").read_text())
    assert [p["x"] for p in written["predictions"]] == [[1.0, 2.0], [-3.0, 12.0]]
    capsys.readouterr()
    assert replay.main(["--problem", "branin", "--seed", "0", "--at", "1,2,3",
                        "--out", str(tmp_path)]) == 2  # fmt: skip
    assert "has 3 coordinates" in capsys.readouterr().err
    assert replay.main(["--problem", "branin", "--seed", "0", "--at", "100,2",
                        "--out", str(tmp_path)]) == 2  # fmt: skip
    assert replay.main(["--problem", "branin", "--seed", "0", "--merit-settings", "{\"kapa\": 1}",
                        "--out", str(tmp_path)]) == 2  # fmt: skip
    assert "unknown setting" in capsys.readouterr().err
    assert replay.main(["--problem", "branin", "--seed", "-1", "--out", str(tmp_path)]) == 2
    assert replay.main(["--problem", "branin", "--seed", "0", "--trials", "0"]) == 2
    assert "--seed and --episodes must be at least 0" in capsys.readouterr().err
    assert replay.main(["--problem", "pd", "--seed", "0", "--episodes", "-1"]) == 2
