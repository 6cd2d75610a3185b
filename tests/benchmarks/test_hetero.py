"""`merit bench hetero`: its problems are what the page says, and a tiny run writes its JSON."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest
from scipy import optimize, stats

from benchmarks import hetero


@pytest.mark.parametrize("family", ["hetero1d", "hetero4d"])
def test_the_optimum_is_clean_and_a_noisy_region_begins_beside_it(family: str) -> None:
    for seed in range(3):
        problem = hetero.make_problem(family, seed)
        found = optimize.minimize(lambda x, p=problem: -p.mean(x)[0], problem.optimum)
        best = found.x  # the second hill pulls the 4-D optimum a little off c
        assert np.linalg.norm(best - problem.optimum) < hetero.BORDER
        assert problem.noise(best)[0] < 0.1  # the optimum is (nearly) clean
        assert problem.noise(problem.optimum)[0] < 0.03
        assert problem.noise(problem.hill)[0] > 0.4  # the second hill is in the noise
        step = problem.optimum + 2 * hetero.BORDER * problem.normal
        assert problem.noise(step)[0] > 0.3  # 0.2 box lengths from c, the noise is high


def test_every_method_gets_the_same_noise_at_the_same_trial() -> None:
    problem = hetero.make_problem("hetero1d", 4)
    x = np.array([0.5])
    assert hetero.reward(problem, x, 4, 7) == hetero.reward(problem, x, 4, 7)
    assert hetero.reward(problem, x, 4, 7) != hetero.reward(problem, x, 4, 8)


def test_the_paired_comparison_is_scipys_paired_t_test() -> None:
    a, b = [0.5, 0.7, 0.9, 0.4], [0.4, 0.7, 0.6, 0.3]
    result = hetero.paired(a, b)
    assert result["p"] == pytest.approx(stats.ttest_rel(a, b).pvalue)
    assert result["mean_difference"] == pytest.approx(0.125)
    assert (result["wins"], result["losses"]) == (3, 0)


def test_a_tiny_run_writes_its_tables(tmp_path: Path) -> None:
    argv = ["--families", "hetero1d", "--methods", "merit", "merit-hetero", "--seeds", "2"]
    argv += ["--trials", "2", "--cache", str(tmp_path / "cache"), "--out", str(tmp_path)]
    assert hetero.main(argv) == 0
    result = json.loads((tmp_path / "hetero.json").read_text())
    assert result["benchmark"] == "hetero" and result["settings"]["seeds"] == 2
    table = result["synthetic"]["hetero1d, 2 trials"]
    assert set(table["methods"]) == {"merit", "merit-hetero"}
    assert table["merit-hetero vs merit"]["seeds"] == [0, 1]
    # A second run reads the cache: the same numbers.
    assert hetero.main(argv) == 0
    again = json.loads((tmp_path / "hetero.json").read_text())
    assert again["synthetic"] == result["synthetic"]
