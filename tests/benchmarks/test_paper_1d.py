"""The paper-1d problem generator, its expected reward, and a smoke run of the benchmark."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest

from app.cli import main as merit_main
from benchmarks import paper_1d
from benchmarks.splines import (
    NOISE_WIDTH,
    expected_reward,
    make_function,
    make_functions,
    max_expected_reward,
)

GRID = np.linspace(0.0, 1.0, 20001)


def test_same_seed_gives_the_same_functions_whatever_their_number() -> None:
    a = make_functions(5, seed=0)
    b = make_functions(3, seed=0)
    c = make_functions(3, seed=1)
    for fa, fb in zip(a, b, strict=False):
        np.testing.assert_array_equal(fa.value(GRID), fb.value(GRID))
    assert not np.allclose(a[0].value(GRID), c[0].value(GRID))
    assert len({round(f.argmax, 6) for f in a}) == 5  # five different functions


def test_functions_are_scaled_into_the_unit_interval() -> None:
    for f in make_functions(20, seed=3):
        v = f.value(GRID)
        assert v.min() >= 0.0 and v.max() <= 1.0
        assert v.min() == pytest.approx(0.0, abs=1e-6)
        assert v.max() == pytest.approx(1.0, abs=1e-6)
        assert float(f.value(f.argmax)) == pytest.approx(1.0, abs=1e-9)
        # A degree-7 spline is smooth: no jump between neighbouring grid points.
        assert np.abs(np.diff(v)).max() < 0.01


def test_expected_reward_matches_monte_carlo() -> None:
    rng = np.random.default_rng(0)
    u = rng.uniform(-NOISE_WIDTH / 2, NOISE_WIDTH / 2, size=400_000)
    for v in (0.0, 0.01, 0.04, 0.3, 0.96, 0.99, 1.0):
        mc = np.clip(v + u, 0.0, 1.0)
        se = mc.std() / np.sqrt(mc.size)
        assert abs(float(expected_reward(v)) - mc.mean()) < 4 * se + 1e-12
    # Far from the ends clipping never happens, so the expectation is the value itself.
    assert float(expected_reward(0.5)) == 0.5
    assert max_expected_reward() == pytest.approx(1.0 - NOISE_WIDTH / 8)
    values = np.linspace(0, 1, 1001)
    assert np.all(np.diff(expected_reward(values)) > 0)


def test_samples_are_clipped_and_average_to_the_expected_reward() -> None:
    f = make_function(np.random.default_rng(11))
    rng = np.random.default_rng(1)
    x = np.array([f.argmax])
    samples = np.array([f.sample(x, rng) for _ in range(20000)])
    assert samples.min() >= 0.0 and samples.max() <= 1.0
    assert samples.mean() == pytest.approx(float(f.expected(x[0])), abs=0.002)


def test_help_explains_the_benchmark(capsys: pytest.CaptureFixture[str]) -> None:
    with pytest.raises(SystemExit) as exit_info:
        merit_main(["bench", "paper-1d", "--help"])
    assert exit_info.value.code == 0
    out = capsys.readouterr().out
    assert "--functions" in out and "UCBC" in out and "paper-1d.json" in out


def test_bad_options_are_refused(capsys: pytest.CaptureFixture[str]) -> None:
    with pytest.raises(SystemExit):
        paper_1d.main(["--methods", "ucbc,nope"])
    assert "unknown method" in capsys.readouterr().err
    with pytest.raises(SystemExit):
        paper_1d.main(["--baseline-trials", "20"])
    assert "at least 50" in capsys.readouterr().err


def test_smoke_two_functions_every_method(tmp_path: Path) -> None:
    argv = ["--functions", "2", "--tuning-functions", "1", "--out", str(tmp_path)]
    argv += ["--baseline-trials", "60", "--merit-trials", "55"]
    assert paper_1d.main(argv) == 0
    data = json.loads((tmp_path / "paper-1d.json").read_text())
    assert (tmp_path / "paper-1d.png").stat().st_size > 10_000
    assert data["settings"]["functions"] == 2
    assert data["max_expected_reward"] == pytest.approx(0.9875)
    assert set(data["methods"]) == {m.key for m in paper_1d.METHODS}
    for key, entry in data["methods"].items():
        trials = 60 if entry["kind"] == "baseline" else 55
        assert entry["trials"] == trials, key
        assert 0.0 <= entry["mean_50"] <= data["max_expected_reward"]
        assert entry["se_50"] >= 0.0
        for curve in ("mean", "std", "se"):
            assert len(entry["curve"][curve]) == trials
        assert len(entry["per_function_mean_50"]) == 2
        assert entry["mean_50"] == pytest.approx(np.mean(entry["per_function_mean_50"]))
    for key in ("ucbc", "cab1", "zooming"):
        tuning = data["methods"][key]["tuning"]
        assert len(tuning["scores"]) == len(paper_1d.grid_points(tuning["grid"]))
        published = tuning["published_constants"]
        assert all(data["methods"][key]["params"][k] == v for k, v in published.items())
    assert data["paper"]["merit-paper-1d"] == 0.9122
    assert len(data["methods"]["merit-paper-1d"]["choices"]) == 2
