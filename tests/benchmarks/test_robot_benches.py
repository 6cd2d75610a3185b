"""Smoke tests of `merit bench pd` and `merit bench grasp`: tiny real runs in MuJoCo."""

from __future__ import annotations

import json
from pathlib import Path

import pytest

from benchmarks import grasp, pd


@pytest.mark.parametrize(
    ("bench", "count_flag", "initial"), [(pd, "--episodes", 30), (grasp, "--trials", 25)]
)
def test_a_tiny_run_writes_its_runs_summary_and_figure(
    bench: object, count_flag: str, initial: int, tmp_path: Path
) -> None:
    argv = ["--runs", "1", count_flag, "2", "--seed", "3", "--out", str(tmp_path), "--quiet"]
    assert bench.main(argv) == 0  # type: ignore[attr-defined]
    name = bench.__name__.rsplit(".", 1)[-1]
    result = json.loads((tmp_path / f"{name}.json").read_text())
    assert result["benchmark"] == name
    assert result["command"] == f"merit bench {name} " + " ".join(argv)
    assert result["settings"]["seed"] == 3 and result["settings"]["runs"] == 1
    assert result["task"] and result["paper"] and result["summary"]
    (run,) = result["runs"]
    assert len(run["rewards"]) == initial + 2
    assert all(0.0 <= r <= 1.0 for r in run["rewards"])
    assert (tmp_path / f"{name}.png").stat().st_size > 1000
