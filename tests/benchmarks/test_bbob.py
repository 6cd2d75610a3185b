"""`merit bench bbob` end to end on a tiny grid, its measures on hand-made runs, and the
boundary family of `merit bench peers` against its own promise (the optimum on a bound)."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest

from benchmarks import bbob
from benchmarks.problems import PROBLEMS


def _record(precision: list[float], x: list[list[float]], n_initial: int = 1) -> dict:
    return {"precision": precision, "x": x, "n_initial": n_initial, "function": 1, "instance": 1}


def test_run_measures_count_targets_precision_learning_and_repeats() -> None:
    record = _record([100.0, 0.5, 1e-4, 1e-4], [[0.0, 0.0], [1.0, 1.0], [2.0, 2.0], [2.0, 2.0]])
    m = bbob.run_measures(record, 4)
    # best 1e-4 reaches 1e2, 1e1, 1e0, 1e-1, 1e-2, 1e-3 (6 of 8); 1e-5 and 1e-8 not.
    assert m["targets_reached"] == pytest.approx(6 / 8)
    assert m["final_precision"] == 1e-4
    assert m["log_mean_precision"] == pytest.approx(np.log10(np.mean([100.0, 0.5, 1e-4, 1e-4])))
    assert m["repeats"] == pytest.approx(1 / 3)  # of the three asked points, the last repeats
    assert bbob.run_measures(record, 2)["targets_reached"] == pytest.approx(3 / 8)


def test_ecdf_rises_to_the_share_of_targets_reached() -> None:
    records = [_record([50.0, 5.0, 0.05], [[0.0]] * 3), _record([1e-9, 1e-9, 1e-9], [[0.0]] * 3)]
    curve = bbob.ecdf(records, 3)
    assert curve == sorted(curve)
    assert curve[0] == pytest.approx((1 / 8 + 1.0) / 2)
    assert curve[-1] == pytest.approx((4 / 8 + 1.0) / 2)


def test_bench_bbob_refuses_malformed_per_dimension_options(tmp_path: Path) -> None:
    pytest.importorskip("cocoex", reason="merit bench bbob needs the peers extra (cocoex)")
    out = ["--out", str(tmp_path / "out"), "--cache", str(tmp_path / "cache"), "--quiet"]
    assert bbob.main(["--dims", "2", "--dim-budgets", "2:ten", *out]) == 2
    assert bbob.main(["--dims", "2", "--dim-instances", "2", *out]) == 2
    assert bbob.main(["--dims", "2", "--dim-budgets", "2:0", *out]) == 2
    assert not (tmp_path / "cache").exists()  # nothing ran


def test_groups_cover_the_24_functions_once() -> None:
    members = sorted(f for group in bbob.GROUPS.values() for f in group)
    assert members == list(range(1, 25))
    assert bbob.group_of(10) == "ill-conditioned"


def test_bench_bbob_runs_resumes_and_writes_its_summary(tmp_path: Path) -> None:
    pytest.importorskip("cocoex", reason="merit bench bbob needs the peers extra (cocoex)")
    # --dim-budgets overrides --budgets for its dimension.
    argv = ["--dims", "2", "--functions", "1,5", "--instances", "1", "--budgets", "7",
            "--dim-budgets", "2:10,5", "--optimizers", "merit", "random", "--jobs", "1", "--quiet",
            "--out", str(tmp_path / "out"), "--cache", str(tmp_path / "cache")]  # fmt: skip
    assert bbob.main(argv) == 0
    data = json.loads((tmp_path / "out" / "bbob.json").read_text())
    assert set(data["results"]) == {"d2-5d", "d2-10d"}
    assert data["settings"]["budgets_per_dim"] == {"2": [5, 10]}
    entry = data["results"]["d2-10d"]
    assert entry["budget"] == 20
    assert set(entry["optimizers"]) == {"merit", "random"}
    merit = entry["optimizers"]["merit"]
    assert merit["runs"] == 2 and len(merit["ecdf"]) == 20
    assert set(merit["per_problem"]) == {"1-1", "5-1"}
    assert 0.0 <= merit["all"]["targets_reached"] <= 1.0
    assert (tmp_path / "out" / "bbob-ecdf.png").stat().st_size > 0
    checkpoint = tmp_path / "cache" / "merit" / "d2" / "f05-i1.json"
    record = json.loads(checkpoint.read_text())
    assert record["error"] is None and len(record["precision"]) == 20
    # f - f_opt is never below zero, and the shared design comes first for both optimizers.
    assert min(record["precision"]) >= 0.0
    other = json.loads((tmp_path / "cache" / "random" / "d2" / "f05-i1.json").read_text())
    n0 = record["n_initial"]
    assert other["x"][:n0] == record["x"][:n0]
    before = checkpoint.stat().st_mtime_ns
    assert bbob.main(argv) == 0  # resumes: nothing runs again
    assert checkpoint.stat().st_mtime_ns == before


def test_a_run_of_one_cell_keeps_the_other_cells_of_the_earlier_summary(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    pytest.importorskip("cocoex", reason="merit bench bbob needs the peers extra (cocoex)")
    out = tmp_path / "out"
    cache = str(tmp_path / "cache")
    common = ["--functions", "1", "--instances", "1", "--optimizers", "merit", "random",
              "--jobs", "1", "--quiet", "--out", str(out), "--cache", cache]  # fmt: skip
    assert bbob.main(["--dims", "2", "--budgets", "5", *common]) == 0
    first = json.loads((out / "bbob.json").read_text())
    # As if that cell had been made on another CPU by another Merit.
    first["environment"]["cpu"] = "Another CPU"
    first["settings"]["versions"]["merit"] = "source-sha256:0000"
    (out / "bbob.json").write_text(json.dumps(first))
    capsys.readouterr()
    assert bbob.main(["--dims", "3", "--budgets", "5", *common]) == 0
    data = json.loads((out / "bbob.json").read_text())
    assert list(data["results"]) == ["d2-5d", "d3-5d"]  # kept, then measured; by dimension
    kept = data["results"]["d2-5d"]
    assert kept["optimizers"] == first["results"]["d2-5d"]["optimizers"]
    assert kept["carried"]["command"] == first["command"]
    assert kept["carried"]["made_on"]["cpu"] == "Another CPU"
    assert "carried" not in data["results"]["d3-5d"]
    said = capsys.readouterr().err
    assert "d2-5d kept from the earlier bbob.json" in said
    assert "another machine (Another CPU" in said
    assert "made with Merit source-sha256:0000" in said
    # Measuring the kept cell again replaces it; a variant's file keeps nothing.
    assert bbob.main(["--dims", "2", "--budgets", "5", *common]) == 0
    again = json.loads((out / "bbob.json").read_text())
    assert "carried" not in again["results"]["d2-5d"] and "d3-5d" in again["results"]
    variant = ["--merit-settings", '{"kappa": 2.0}']
    assert bbob.main(["--dims", "3", "--budgets", "5", *variant, *common]) == 0
    assert list(json.loads((out / "bbob.json").read_text())["results"]) == ["d3-5d"]
    # A summary of an empty cache measures nothing and leaves the earlier file as it was.
    before = (out / "bbob.json").read_bytes()
    empty = [*common[: common.index("--cache")], "--cache", str(tmp_path / "empty")]
    assert bbob.main(["--dims", "3", "--budgets", "5", *empty, "--summarise-only"]) == 1
    assert (out / "bbob.json").read_bytes() == before
    assert "nothing to summarise" in capsys.readouterr().err


@pytest.mark.parametrize("name", ["boundary1d", "boundary2d"])
def test_the_boundary_family_has_its_optimum_on_a_bound(name: str) -> None:
    for seed in range(12):
        instance = PROBLEMS[name].make(seed)
        assert instance.argmax is not None and instance.best is not None
        on_bound = np.isclose(instance.argmax, 0.0) | np.isclose(instance.argmax, 1.0)
        assert on_bound.any(), (seed, instance.argmax)
        rng = np.random.default_rng(seed)
        X = rng.random((4000, instance.bounds.shape[0]))
        values = instance.expected(X)
        assert values.max() <= instance.best + 1e-12
        assert values.min() >= 0.0 and values.max() <= 1.0
        # The plateau: at least a fifth of the box sits on the floor.
        assert np.mean(values <= values.min() + 1e-12) > 0.2


def test_bench_bbob_hands_its_runs_to_coco_and_cocopp(tmp_path: Path) -> None:
    pytest.importorskip("cocoex", reason="merit bench bbob needs the peers extra (cocoex)")
    pytest.importorskip("cocopp", reason="--cocopp needs the peers extra (cocopp)")
    argv = ["--dims", "2", "--functions", "1,5", "--instances", "1", "2", "--budgets", "5",
            "--optimizers", "merit", "random", "--jobs", "2", "--quiet",
            "--out", str(tmp_path / "out"), "--cache", str(tmp_path / "cache"),
            "--cocopp", str(tmp_path / "coco")]  # fmt: skip
    assert bbob.main(argv) == 0
    for name in ("merit", "random"):
        data = tmp_path / "coco" / "exdata" / name
        infos = sorted(p.name for p in data.glob("*.info"))
        assert infos == ["bbobexp_f1.info", "bbobexp_f5.info"], infos
        # COCO's index names both instances and the 10 evaluations of each run.
        text = (data / "bbobexp_f5.info").read_text()
        assert "DIM = 2" in text and "1:10|" in text and "2:10|" in text, text
    pages = [p for p in (tmp_path / "coco" / "cocopp").iterdir() if p.is_dir()]
    assert len(pages) == 1 and (pages[0] / "index.html").exists()
    assert (pages[0] / "pprldmany_02D_noiselessall.svg").stat().st_size > 0
    assert (tmp_path / "out" / "bbob-cocopp.png").stat().st_size > 0
    # A file where the folder should be is refused before anything is written.
    (tmp_path / "afile").write_text("")
    at_file = [*argv[: argv.index("--cocopp")], "--cocopp", str(tmp_path / "afile")]
    assert bbob.main([*at_file, "--summarise-only"]) == 2
    assert (tmp_path / "afile").read_text() == ""


def test_the_coco_export_refuses_a_run_whose_values_it_cannot_reproduce(tmp_path: Path) -> None:
    pytest.importorskip("cocoex", reason="the export needs the peers extra (cocoex)")
    import cocoex

    from benchmarks import coco_export

    problem = cocoex.BareProblem("bbob", 3, 2, 1)
    x = [[0.5, -1.0], [2.0, 2.0]]
    f_opt = float(problem.best_value())
    precision = [float(problem(np.array(p))) - f_opt for p in x]
    good = {"dim": 2, "function": 3, "instance": 1, "f_opt": f_opt, "x": x,
            "precision": precision}  # fmt: skip
    written = coco_export.export_runs({"merit": [good]}, tmp_path)
    assert (written["merit"] / "bbobexp_f3.info").exists()
    # A record whose value was changed (a changed suite, a hand-edited cache) is an error, not a
    # silently wrong COCO file.
    bad = {**good, "precision": [precision[0], precision[1] + 1e-3]}
    with pytest.raises(coco_export.ExportMismatchError, match="f3 i1 d2"):
        coco_export.export_runs({"merit": [bad]}, tmp_path)
