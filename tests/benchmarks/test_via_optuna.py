"""`merit bench optuna`: Merit through its Optuna sampler gives the native optimizer's trials."""

from __future__ import annotations

import json
from pathlib import Path

import pytest

pytest.importorskip("optuna", reason="the optuna extra is not installed")

from benchmarks import via_optuna
from benchmarks.peers import DEFAULT_PEERS


def test_the_adapter_matches_the_native_optimizer_and_reports_its_overhead(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    out, cache = tmp_path / "out", tmp_path / "cache"
    argv = ["--problems", "splines1d", "branin", "--seeds", "2", "--trials", "12"]
    assert via_optuna.main([*argv, "--out", str(out), "--cache", str(cache), "--jobs", "1"]) == 0
    result = json.loads((out / "optuna.json").read_text())
    assert set(result["problems"]) == {"splines1d", "branin"}
    for row in result["problems"].values():
        for measure in ("mean_reward", "best_reward"):
            # The same shared points, seed and order of tells: the same trials.
            assert row[measure]["optuna"] == pytest.approx(row[measure]["native"], rel=1e-9)
            assert row[measure]["paired"]["verdict"] == "tied"
        seconds = row["seconds_per_trial"]
        assert seconds["native"] > 0 and seconds["optuna"] > 0
    assert "| splines1d |" in capsys.readouterr().out
    assert (cache / "peers.json").exists() and not (out / "peers.json").exists()


def test_merit_through_optuna_is_not_a_peer_of_merit() -> None:
    assert "merit-optuna" not in DEFAULT_PEERS and "merit" in DEFAULT_PEERS
