"""Tests of `merit bench peers`: the problems against their known optima, the adapters inside
their bounds, the measures against hand computation, and one small real run that resumes."""

from __future__ import annotations

import itertools
import json
import math
import shutil
from pathlib import Path

import numpy as np
import pytest
import scipy.stats
from scipy.optimize import minimize

from benchmarks import peer_adapters, peers, problems
from benchmarks.problems import PROBLEMS, sobol_design


def _sample(bounds: np.ndarray, n: int, seed: int = 0) -> np.ndarray:
    return sobol_design(bounds, n, np.random.default_rng(seed))


def test_branin_has_its_three_known_minima_and_its_maximum_at_the_corner() -> None:
    minima = np.array([[-math.pi, 12.275], [math.pi, 2.275], [9.42478, 2.475]])
    np.testing.assert_allclose(problems.branin(minima), problems.BRANIN_MIN, atol=1e-5)
    bounds = np.array([[-5.0, 10.0], [0.0, 15.0]])
    values = problems.branin(_sample(bounds, 4096))
    assert values.min() > problems.BRANIN_MIN - 1e-9
    assert values.max() <= problems.BRANIN_MAX
    assert problems.branin(np.array([[-5.0, 0.0]]))[0] == pytest.approx(problems.BRANIN_MAX)
    # Each minimum is a local minimum: a local search from it does not go lower.
    for x0 in minima:
        result = minimize(lambda x: problems.branin(x[None])[0], x0)
        assert result.fun == pytest.approx(problems.BRANIN_MIN, abs=1e-6)


def test_hartmann6_minimum_is_the_tabulated_one_and_nothing_sampled_beats_it() -> None:
    value = problems.hartmann6(problems.HARTMANN6_ARGMIN[None])[0]
    assert value == pytest.approx(problems.HARTMANN6_MIN, abs=1e-5)
    result = minimize(
        lambda x: problems.hartmann6(x[None])[0], problems.HARTMANN6_ARGMIN, bounds=[(0, 1)] * 6
    )
    assert result.fun == pytest.approx(problems.HARTMANN6_MIN, abs=1e-6)
    values = problems.hartmann6(_sample(np.array([[0.0, 1.0]] * 6), 8192))
    assert values.min() > problems.HARTMANN6_MIN
    assert values.max() < problems.HARTMANN6_SUP


def test_levy_is_zero_at_ones_and_largest_at_the_all_minus_ten_corner() -> None:
    assert problems.levy(np.ones((1, 10)))[0] == pytest.approx(0.0, abs=1e-12)
    corner = problems.levy(np.full((1, 10), -10.0))[0]
    assert corner == pytest.approx(problems.LEVY10_MAX, rel=1e-9)
    corners = np.array(list(itertools.product([-10.0, 10.0], repeat=10)))
    inside = _sample(np.array([[-10.0, 10.0]] * 10), 8192)
    assert problems.levy(corners).max() <= problems.LEVY10_MAX + 1e-9
    assert problems.levy(inside).max() < problems.LEVY10_MAX
    assert problems.levy(inside).min() > 0.0


def test_shifted_ackley_peaks_at_zero_below_its_supremum_and_differs_by_seed() -> None:
    assert problems.ackley(np.zeros((1, 4)))[0] == pytest.approx(0.0, abs=1e-12)
    first, second = PROBLEMS["ackley4"].make(0), PROBLEMS["ackley4"].make(1)
    assert first.expected is not None and second.expected is not None
    X = _sample(first.bounds, 4096)
    rewards = first.expected(X)
    assert rewards.max() < 0.0 and rewards.min() > -problems.ACKLEY_SUP
    assert not np.allclose(rewards, second.expected(X))
    # The shifted optimum is found by a local search started near the best sample; its
    # reward is the instance's `best`.
    # The optimum moved to the seed's shift, inside the box, with reward 0.
    assert first.argmax is not None and second.argmax is not None
    assert first.expected(first.argmax[None])[0] == pytest.approx(0.0, abs=1e-12)
    assert np.all(np.abs(first.argmax) < 32.768 / 2) and not np.allclose(
        first.argmax, second.argmax
    )


@pytest.mark.parametrize("name", ["branin", "hartmann6", "ackley4", "levy10", "splines1d"])
def test_an_instance_is_the_same_for_a_seed_and_normalises_into_the_unit_interval(
    name: str,
) -> None:
    a, b = PROBLEMS[name].make(3), PROBLEMS[name].make(3)
    np.testing.assert_array_equal(a.initial_points, b.initial_points)
    assert a.expected is not None and b.expected is not None
    X = _sample(a.bounds, 512, seed=5)
    np.testing.assert_array_equal(a.expected(X), b.expected(X))
    assert a.initial_points.shape[1] == PROBLEMS[name].dim
    assert np.all(a.initial_points >= a.bounds[:, 0]) and np.all(a.initial_points <= a.bounds[:, 1])
    normalised = a.normalise(a.expected(X))
    assert normalised.min() >= 0.0 and normalised.max() <= 1.0
    assert a.best is not None and a.argmax is not None
    assert a.expected(X).max() <= a.best + 1e-12
    assert a.expected(a.argmax[None])[0] == pytest.approx(a.best, abs=1e-5)
    # 1 at the optimum, but for the splines, whose rewards are in [0, 1] already (best 0.9875).
    top = 1.0 if name != "splines1d" else a.best
    assert a.normalise(a.expected(a.argmax[None]))[0] == pytest.approx(top, abs=1e-5)
    # A noise-free observation is the expected reward; the spline's is within its noise.
    x = X[0]
    assert abs(a.observe(x, np.random.default_rng(0)) - a.expected(x[None])[0]) <= 0.05 + 1e-12


def test_the_splines_are_the_paper_1d_functions_with_the_papers_design() -> None:
    from benchmarks.splines import make_function

    instance = PROBLEMS["splines1d"].make(7)
    spline = make_function(np.random.default_rng([0, 7]))
    x = np.linspace(0.0, 1.0, 101)
    assert instance.expected is not None
    np.testing.assert_allclose(instance.expected(x[:, None]), spline.expected(x))
    np.testing.assert_allclose(instance.initial_points[:, 0], [0.0, 1 / 3, 2 / 3, 1.0])
    assert instance.best == pytest.approx(1.0 - 0.1 / 8)


@pytest.mark.parametrize("dim", [1, 2, 4, 6, 8, 10])
def test_the_shared_design_has_the_size_of_merits_own_default_design(dim: int) -> None:
    optimizer = pytest.importorskip("app.optimizer")
    opt = optimizer.Optimizer([(0.0, 1.0)] * dim, seed=0)
    served = 0
    # Merit serves its design first; count its points by telling each one.
    while served <= 12 and opt.suggest().initial:
        opt.tell(opt.ask(), float(served))
        served += 1
    assert problems.n_initial_for(dim) == served


def _available_peers() -> list[str]:
    names = []
    for name in peer_adapters.PEERS:
        try:
            peer_adapters.make_peer(name, np.array([[0.0, 1.0]]), 0, np.array([[0.5]]))
        except ImportError:
            continue
        names.append(name)
    return names


@pytest.mark.parametrize("name", list(peer_adapters.PEERS))
def test_every_adapter_asks_inside_odd_bounds_after_the_shared_design(name: str) -> None:
    if name not in _available_peers():
        pytest.skip(f"{name} cannot be imported here")
    bounds = np.array([[-3.0, -1.0], [10.0, 1000.0], [0.0, 1e-3]])
    instance_rng = np.random.default_rng(1)
    initial = sobol_design(bounds, 5, instance_rng)
    peer = peer_adapters.make_peer(name, bounds, 0, initial)

    def reward(x: np.ndarray) -> float:
        unit = (x - bounds[:, 0]) / (bounds[:, 1] - bounds[:, 0])
        return float(-np.sum((unit - 0.3) ** 2))

    for x in initial:
        peer.tell(x, reward(x))
    for _ in range(3):
        x = peer.ask()
        assert x.shape == (3,)
        assert np.all(x >= bounds[:, 0]) and np.all(x <= bounds[:, 1]), x
        peer.tell(x, reward(x))


def test_an_unknown_peer_is_refused_with_the_names_to_choose_from() -> None:
    with pytest.raises(ValueError, match="choose from merit"):
        peer_adapters.make_peer("hyperopt", np.array([[0.0, 1.0]]), 0, np.array([[0.5]]))


def _record(seed: int, scored: list[float], seconds: list[float]) -> dict:
    return {
        "seed": seed,
        "scored": scored,
        "normalised": [s / 10.0 for s in scored],
        "best": 10.0,
        "suggestion_seconds": seconds,
    }


def test_the_measures_match_a_hand_computation() -> None:
    records = [_record(0, [1.0, 3.0, 2.0], [0.1, 0.3]), _record(1, [2.0, 2.0, 5.0], [0.2, 0.2])]
    summary = peers.summarise(records, trials=3)
    at = summary["at"]["3"]
    # Mean reward over the 3 trials: 2 and 3; best found: 3 and 5.
    assert at["mean_reward"]["mean"] == pytest.approx(2.5)
    assert at["mean_reward"]["se"] == pytest.approx(np.std([2.0, 3.0], ddof=1) / math.sqrt(2))
    assert at["best_reward"]["mean"] == pytest.approx(4.0)
    assert at["simple_regret"]["mean"] == pytest.approx(6.0)
    assert at["best_normalised"]["mean"] == pytest.approx(0.4)
    assert summary["suggestion_seconds"]["mean"] == pytest.approx(0.2)
    assert summary["curves"]["best_reward"]["mean"] == pytest.approx([1.5, 2.5, 4.0])
    assert summary["curves"]["mean_reward"]["mean"] == pytest.approx([1.5, 2.0, 2.5])
    # Per seed, in seed order whatever the records' order: the paired comparison's input.
    swapped = peers.summarise(records[::-1], trials=3)
    assert swapped["per_seed"]["3"] == {"mean_reward": [2.0, 3.0], "best_reward": [3.0, 5.0]}


def test_the_paired_difference_is_scipys_paired_t_test() -> None:
    rng = np.random.default_rng(3)
    ours, theirs = rng.normal(1.0, 1.0, 12), rng.normal(0.2, 1.0, 12)
    paired = peers.paired_difference(ours, theirs)
    reference = scipy.stats.ttest_rel(ours, theirs)
    assert paired["difference"] == pytest.approx(np.mean(ours - theirs))
    assert paired["p_value"] == pytest.approx(reference.pvalue)
    assert paired["se"] == pytest.approx(np.std(ours - theirs, ddof=1) / math.sqrt(12))
    assert paired["verdict"] == ("ahead" if reference.pvalue < 0.05 else "tied")
    assert peers.paired_difference(theirs - 5.0, theirs)["verdict"] == "behind"
    # A constant shift is exact: no spread, so any nonzero difference is told apart...
    assert peers.paired_difference(theirs + 1e-9, theirs)["verdict"] == "ahead"
    # ...while equal values (every seed at the optimum) and a single seed are ties.
    assert peers.paired_difference(theirs, theirs)["verdict"] == "tied"
    assert peers.paired_difference([1.0], [0.0])["verdict"] == "tied"
    # A difference smaller than the seeds' spread is not a loss.
    noisy = theirs + rng.normal(-0.01, 1.0, 12)
    assert peers.paired_difference(noisy, theirs)["verdict"] == "tied"


def test_merit_standing_names_the_best_other_peer() -> None:
    def entry(mean: float, best: float) -> dict:
        return {"at": {"3": {"mean_reward": {"mean": mean}, "best_reward": {"mean": best}}}}

    standing = peers.merit_standing(
        {"merit": entry(2.0, 4.0), "a": entry(1.0, 5.0), "b": entry(1.5, 3.0)}
    )
    assert standing["mean_reward@3"]["best_peer"] == "b"
    assert standing["mean_reward@3"]["merit_at_least_as_good"] is True
    assert standing["best_reward@3"]["best_peer"] == "a"
    assert standing["best_reward@3"]["merit_at_least_as_good"] is False
    assert standing["best_reward@3"]["paired"] is None  # no per-seed values: means only


def test_merit_standing_pairs_the_seeds_where_both_summaries_have_them() -> None:
    def entry(means: list[float], bests: list[float]) -> dict:
        return {
            "seeds": list(range(len(means))),
            "at": {
                "3": {
                    "mean_reward": {"mean": np.mean(means)},
                    "best_reward": {"mean": np.mean(bests)},
                }
            },
            "per_seed": {"3": {"mean_reward": means, "best_reward": bests}},
        }

    standing = peers.merit_standing(
        {
            "merit": entry([2.0, 3.0, 4.0], [5.0, 5.0, 5.0]),
            "a": entry([1.0, 1.1, 0.9], [5.0, 6.0, 4.0]),
        }
    )
    mean = standing["mean_reward@3"]["paired"]
    assert mean["difference"] == pytest.approx(2.0) and mean["seeds"] == 3
    assert standing["best_reward@3"]["paired"]["verdict"] == "tied"
    assert standing["best_reward@3"]["merit_at_least_as_good"] is True


def test_a_peer_that_asks_outside_the_bounds_fails_its_run_not_the_benchmark(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    class Outside(peer_adapters.RandomSearch):
        def ask(self) -> np.ndarray:
            return self._bounds[:, 1] + 1.0

    monkeypatch.setitem(peer_adapters.PEERS, "outside", lambda b, s, i: Outside(b, s, len(i)))
    spec = peers.RunSpec("branin", "outside", 0, 10, tmp_path / "run.json")
    record = peers.run_one(spec)
    assert "outside the bounds" in record["error"]
    assert json.loads(spec.checkpoint.read_text())["error"] == record["error"]


def test_a_small_run_writes_json_and_figure_and_resumes_from_its_checkpoints(
    tmp_path: Path,
) -> None:
    argv = ["--problems", "branin", "--peers", "random", "optuna-tpe", "--seeds", "2"]
    argv += ["--trials", "12", "--out", str(tmp_path), "--jobs", "1"]
    assert peers.main(argv) == 0
    summary = json.loads((tmp_path / "peers.json").read_text())
    assert (tmp_path / "peers-branin.png").stat().st_size > 10_000
    checkpoint = peers.checkpoint_path(tmp_path, "branin", "random", 1)
    run = json.loads(checkpoint.read_text())
    # The first 6 trials are the shared design, the same for every peer of a seed.
    other = json.loads(peers.checkpoint_path(tmp_path, "branin", "optuna-tpe", 1).read_text())
    assert run["n_initial"] == 6
    assert run["x"][:6] == other["x"][:6] and run["x"][6:] != other["x"][6:]
    assert len(run["scored"]) == 12 and len(run["suggestion_seconds"]) == 6
    branin = problems.branin(np.array(run["x"]))
    np.testing.assert_allclose(run["scored"], -branin)
    random_at = summary["problems"]["branin"]["peers"]["random"]["at"]["12"]
    seeds = [
        json.loads(peers.checkpoint_path(tmp_path, "branin", "random", s).read_text())
        for s in (0, 1)
    ]
    assert random_at["mean_reward"]["mean"] == pytest.approx(np.mean([s["scored"] for s in seeds]))
    stamp = checkpoint.stat().st_mtime_ns
    assert peers.main(argv) == 0
    assert checkpoint.stat().st_mtime_ns == stamp
    # A checkpoint whose initial points are not the problem's any more is run again.
    run["x"][0] = [0.0, 0.0]
    checkpoint.write_text(json.dumps(run))
    assert peers.main(argv) == 0
    assert json.loads(checkpoint.read_text())["x"][0] != [0.0, 0.0]


def test_a_peer_without_checkpoints_keeps_its_summary_only_while_it_still_stands(
    tmp_path: Path,
) -> None:
    argv = ["--problems", "branin", "--peers", "random", "optuna-tpe", "--seeds", "2"]
    argv += ["--trials", "12", "--out", str(tmp_path), "--jobs", "1"]
    assert peers.main(argv) == 0
    first = json.loads((tmp_path / "peers.json").read_text())
    shutil.rmtree(tmp_path / "peers-runs" / "branin")  # a new checkout: the runs are gone
    (tmp_path / "peers-runs" / "branin").mkdir(parents=True)
    for seed in (0, 1):  # random search's runs are still there
        peers.run_one(
            peers.RunSpec(
                "branin",
                "random",
                seed,
                12,
                peers.checkpoint_path(tmp_path, "branin", "random", seed),
            )
        )
    stamp = peers.checkpoint_path(tmp_path, "branin", "random", 0).stat().st_mtime_ns
    assert peers.main(argv) == 0  # runs nothing: TPE's summary stands, random's runs are there
    assert peers.checkpoint_path(tmp_path, "branin", "random", 0).stat().st_mtime_ns == stamp
    assert not peers.checkpoint_path(tmp_path, "branin", "optuna-tpe", 0).exists()
    second = json.loads((tmp_path / "peers.json").read_text())["problems"]["branin"]
    assert second["carried_over"] == ["optuna-tpe"]
    tpe = second["peers"]["optuna-tpe"]
    assert tpe["at"] == first["problems"]["branin"]["peers"]["optuna-tpe"]["at"]
    assert tpe["carried_from"] == first["environment"]["commit"]
    assert "carried_from" not in second["peers"]["random"]
    # Made by another version of the peer, or with another budget: not the same measurement.
    for change in ({"peer_versions": {"optuna-tpe": "optuna 0.1"}}, {"trials": 11}):
        stale = json.loads((tmp_path / "peers.json").read_text())
        if "trials" in change:
            stale["settings"]["trials"] = 11
        else:
            stale["peer_versions"].update(change["peer_versions"])
        (tmp_path / "peers.json").write_text(json.dumps(stale))
        assert peers.main([*argv, "--summarise-only"]) == 0
        again = json.loads((tmp_path / "peers.json").read_text())["problems"]["branin"]
        assert "optuna-tpe" not in again["peers"] and "carried_over" not in again
        (tmp_path / "peers.json").write_text(json.dumps({**first, "problems": first["problems"]}))
    # --rerun runs a peer whose summary stands, and gives the same measures (seeded runs).
    assert peers.main([*argv, "--rerun", "optuna-tpe"]) == 0
    assert peers.checkpoint_path(tmp_path, "branin", "optuna-tpe", 1).exists()
    third = json.loads((tmp_path / "peers.json").read_text())["problems"]["branin"]
    assert "carried_over" not in third
    assert third["peers"]["optuna-tpe"]["at"] == tpe["at"]
    assert third["merit_standing"] == {}  # Merit did not run here


def test_a_merit_variant_runs_with_its_settings_and_is_kept_apart_by_version(
    tmp_path: Path,
) -> None:
    argv = ["--problems", "branin", "--peers", "merit", "--seeds", "1", "--trials", "8"]
    argv += ["--out", str(tmp_path), "--jobs", "1"]
    assert peers.main([*argv, "--merit-settings", '{"kappa": 3.0}']) == 0
    summary = json.loads((tmp_path / "peers.json").read_text())
    assert summary["settings"]["merit_settings"] == {"kappa": 3.0}
    assert summary["peer_versions"]["merit"].endswith('settings {"kappa": 3.0}')
    variant = json.loads(peers.checkpoint_path(tmp_path, "branin", "merit", 0).read_text())
    assert peers.main(argv) == 0  # the defaults: another version, so run again
    default = json.loads(peers.checkpoint_path(tmp_path, "branin", "merit", 0).read_text())
    assert "settings" not in default["version"] and variant["x"][6:] != default["x"][6:]
    assert peers.main([*argv, "--merit-settings", '{"kappa": -1}']) == 2
    assert peers.main([*argv, "--merit-settings", "not json"]) == 2


def test_a_summary_carried_from_another_machine_says_so(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    argv = ["--problems", "branin", "--peers", "optuna-tpe", "--seeds", "2"]
    argv += ["--trials", "12", "--out", str(tmp_path), "--jobs", "1"]
    assert peers.main(argv) == 0
    first = json.loads((tmp_path / "peers.json").read_text())
    shutil.rmtree(tmp_path / "peers-runs")  # a new checkout: the summary is carried over
    assert peers.main([*argv, "--summarise-only"]) == 0
    same = json.loads((tmp_path / "peers.json").read_text())["problems"]["branin"]
    made_on = same["peers"]["optuna-tpe"]["made_on"]
    assert made_on == {"cpu": first["environment"]["cpu"], "blas": first["environment"]["blas"]}
    assert "another machine" not in capsys.readouterr().err
    # The same file as if made on another CPU: still carried, and the run says it mixes machines.
    other = json.loads((tmp_path / "peers.json").read_text())
    other["environment"]["cpu"] = "Some Other CPU"
    del other["problems"]["branin"]["peers"]["optuna-tpe"]["made_on"]
    (tmp_path / "peers.json").write_text(json.dumps(other))
    assert peers.main([*argv, "--summarise-only"]) == 0
    carried = json.loads((tmp_path / "peers.json").read_text())["problems"]["branin"]
    assert carried["carried_over"] == ["optuna-tpe"]
    assert carried["peers"]["optuna-tpe"]["made_on"]["cpu"] == "Some Other CPU"
    out = capsys.readouterr().err  # the benchmark speaks on stderr (stdout is its tables)
    assert "made on another machine" in out and "branin/optuna-tpe (Some Other CPU" in out
    # Carried again, the summary keeps the machine it was made on, not the file's last one.
    assert peers.main([*argv, "--summarise-only"]) == 0
    again = json.loads((tmp_path / "peers.json").read_text())["problems"]["branin"]
    assert again["peers"]["optuna-tpe"]["made_on"]["cpu"] == "Some Other CPU"
