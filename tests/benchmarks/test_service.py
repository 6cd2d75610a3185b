"""`merit bench service` on a tiny setting: it runs a real server and writes what it measured."""

from __future__ import annotations

import json
from pathlib import Path

import pytest

from benchmarks import service


def test_the_service_benchmark_writes_its_measurements(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    settings = '{"amplitude": 0.5, "noise": 0.1, "widths": 0.5, "max_starts": 2}'
    argv = ["--clients", "2", "--rounds", "1", "--prefill", "3", "--dim", "2"]
    assert service.main([*argv, "--settings", settings, "--out", str(tmp_path)]) == 0
    result = json.loads((tmp_path / "service.json").read_text())
    assert (tmp_path / "service.png").stat().st_size > 0
    assert result["asks"] == result["tells"] == 2 and result["errors"] == 0
    # 3 prefilled, the first ask (timed apart) and the clients' 2.
    assert result["final_counts"] == {"pending": 0, "complete": 6, "failed": 0, "expired": 0}
    assert result["first_ask_ms"] > 0
    assert result["settings"]["clients"] == 2 and result["settings"]["seed"] == 0
    assert 0 < result["ask"]["p50_ms"] <= result["ask"]["max_ms"]
    assert len(result["tell_latencies_ms"]) == 2
    assert "p50 ms" in capsys.readouterr().out
