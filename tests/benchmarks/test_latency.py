"""Smoke test of `merit bench latency`: a tiny real run writes what it measured."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest

from benchmarks import latency


def test_a_tiny_run_writes_json_and_png(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    status = latency.main(
        ["--sizes", "6,12", "--dims", "1,2", "--repeats", "2", "--out", str(tmp_path)]
    )
    assert status == 0
    result = json.loads((tmp_path / "latency.json").read_text())
    assert result["settings"]["seed"] == 0 and result["settings"]["repeats"] == 2
    cases = {(c["n"], c["d"]) for c in result["merit"]}
    assert cases == {(6, 1), (12, 1), (6, 2), (12, 2)}
    for c in result["merit"]:
        assert len(c["times_s"]) == 2 and c["median_ask_tell_s"] > 0
        assert c["peak_traced_mib"] > 0 and c["max_rss_mib"] > 0
    assert (tmp_path / "latency.png").stat().st_size > 1000
    assert "median s" in capsys.readouterr().out


def test_stored_trials_are_seeded_and_inside_the_box() -> None:
    X, y = latency.stored_trials(20, 3, seed=4)
    X2, y2 = latency.stored_trials(20, 3, seed=4)
    np.testing.assert_array_equal(X, X2)
    np.testing.assert_array_equal(y, y2)
    assert X.min() >= 0 and X.max() <= 1 and np.all(np.isfinite(y))
    assert not np.array_equal(latency.stored_trials(20, 3, seed=5)[0], X)


def test_a_peer_step_runs_when_optuna_is_installed() -> None:
    pytest.importorskip("optuna")
    step = latency._peer_step("optuna-tpe", 5, 2, seed=0)
    step()  # one ask + tell on a study holding 5 stored trials


def test_bad_sizes_are_refused_with_a_message() -> None:
    with pytest.raises(SystemExit, match="comma-separated integers"):
        latency.main(["--sizes", "many"])


def test_a_tiny_large_run_measures_the_subset_against_the_exact_gp(tmp_path: Path) -> None:
    argv = ["--large", "--large-n", "300", "--quality-n", "200", "--max-exact", "100"]
    status = latency.main([*argv, "--repeats", "2", "--out", str(tmp_path)])
    assert status == 0
    result = json.loads((tmp_path / "latency-large.json").read_text())
    large, quality = result["large"], result["quality"]
    assert large["n"] == 300 and large["max_exact"] == 100 and len(large["times_s"]) == 2
    assert large["median_ask_tell_s"] > 0 and result["process_peak_rss_mib"] > 0
    assert np.isfinite(quality["merit_loss"]) and quality["probes"] > 0
    assert quality["mean_diff_max"] >= quality["mean_diff_rms"] >= 0
    assert set(result["goals"]) == {
        "ask_tell_under_2_s_wall",
        "ask_tell_under_2_s_cpu",
        "process_under_1_gib",
    }


def test_a_settings_variant_is_timed_and_recorded_and_bad_settings_are_refused(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    variant = {"noise_model": "heteroscedastic"}
    argv = ["--sizes", "12", "--dims", "2", "--repeats", "1", "--out", str(tmp_path)]
    assert latency.main([*argv, "--merit-settings", json.dumps(variant)]) == 0
    result = json.loads((tmp_path / "latency.json").read_text())
    assert result["settings"]["optimizer_settings"] == variant
    assert result["merit"][0]["median_ask_tell_s"] > 0
    for bad in ('{"noise_model": "wobbly"}', "[1]", "{"):
        with pytest.raises(SystemExit):
            latency.main([*argv, "--merit-settings", bad])
        assert "--merit-settings" in capsys.readouterr().err
