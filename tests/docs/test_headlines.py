"""The benchmarks' headlines say what results/ holds: the README's table and the benchmarks'
index page are one table, and the numbers a newcomer reads first are the stored results'.

A rerun benchmark rewrites its JSON; these tests fail until the headlines are rewritten too
(the index page once quoted a service run and a gym verdict two runs old)."""

from __future__ import annotations

import json
import re
from pathlib import Path

from tests.docs._blocks import REPO

README = REPO / "README.md"
INDEX = REPO / "docs" / "benchmarks" / "index.md"
RESULTS = REPO / "results"


def _table(path: Path, relative_to_docs: bool) -> dict[str, str]:
    """Gives the rows of the page's benchmark table by benchmark name, links made relative to
    the repository's root so that the README's and the index page's rows compare."""
    lines = path.read_text(encoding="utf-8").splitlines()
    start = next(i for i, line in enumerate(lines) if line.startswith("| benchmark | what it"))
    rows = {}
    for line in lines[start + 2 :]:
        if not line.startswith("|"):
            break
        if relative_to_docs:
            line = line.replace("](../", "](docs/")
            line = re.sub(r"\]\((?!docs/|http)", "](docs/benchmarks/", line)
        name = re.match(r"\| \[(\w[\w-]*)\]", line)
        assert name, f"a row of {path.name}'s table names no benchmark: {line}"
        rows[name.group(1)] = line
    return rows


def test_the_readme_and_the_benchmarks_index_have_the_same_table():
    readme, index = _table(README, False), _table(INDEX, True)
    assert list(readme) == list(index)
    for name, row in readme.items():
        assert index[name] == row, f"the {name} row differs between README.md and {INDEX.name}"


def _row(name: str) -> str:
    return _table(README, False)[name]


def test_the_service_headline_is_the_stored_run():
    result = json.loads((RESULTS / "service.json").read_text())
    row = _row("service")
    assert f"{round(result['asks_per_s'])} asks/s" in row
    assert f"ask p50 {round(result['ask']['p50_ms'])} ms" in row
    assert f"tell p99 {round(result['tell']['p99_ms'])} ms" in row
    met = all(result["goals"].values())
    assert ("missed" in row) != met, "the row must say whether the stored run met the goals"


def test_the_bbob_headline_is_the_stored_run():
    results = json.loads((RESULTS / "bbob" / "bbob.json").read_text())["results"]
    row = _row("bbob")
    for key in ("d2-20d", "d2-50d", "d10-20d"):  # the cells the headline quotes
        optimizers = results[key]["optimizers"]
        merit = optimizers["merit"]["all"]["targets_reached"]
        best_other = max(
            o["all"]["targets_reached"] for name, o in optimizers.items() if name != "merit"
        )
        assert f"{merit:.3f} against {best_other:.3f}" in row, key


def test_the_gym_headline_is_the_stored_run():
    tasks = json.loads((RESULTS / "gym" / "gym.json").read_text())["tasks"]
    row = _row("gym")
    ahead = 0
    for task in tasks.values():
        best = {
            name: o["at"]["60"]["best_reward"]["mean"] for name, o in task["optimizers"].items()
        }
        ahead += best["merit"] >= max(v for k, v in best.items() if k != "merit")
    words = {5: "all five", 4: "four of five", 3: "three of five", 2: "two of five"}
    assert f"at least the peers' on {words.get(ahead, str(ahead))} tasks" in row
    swimmer = {
        n: o["at"]["60"]["best_reward"]["mean"]
        for n, o in tasks["Swimmer-v5"]["optimizers"].items()
    }
    assert f"{swimmer['merit']:.3f} against {swimmer['optuna-gp']:.3f}" in row
