"""Algorithm 1 behind ask/tell: the contract of DESIGN.md and docs/INTERFACES.md."""

from __future__ import annotations

import math

import numpy as np
import pytest

from app.optimizer import PRESETS, FitSchedule, Optimizer, ParameterSpace, Settings


def bump(x: np.ndarray) -> float:
    """A 1-D reward with a narrow global maximum 1.0 at 0.7 and a local one 0.5 at 0.2."""
    return float(np.exp(-((x[0] - 0.7) ** 2) / 0.01) + 0.5 * np.exp(-((x[0] - 0.2) ** 2) / 0.02))


def run(opt: Optimizer, f, n: int) -> list[float]:  # type: ignore[no-untyped-def]
    rewards = []
    for _ in range(n):
        x = opt.ask()
        y = f(x)
        opt.tell(x, y)
        rewards.append(y)
    return rewards


def wavy(x: np.ndarray) -> float:
    """A 1-D reward with three local maxima, the global one 0.77314 at x = 0.36931."""
    return float(np.sin(6 * x[0]) * np.exp(-x[0]) + 0.3 * np.cos(15 * x[0]))


@pytest.mark.parametrize("seed", [0, 1, 2])
def test_search_reaches_the_global_maximum_of_known_1d_functions(seed: int) -> None:
    paper = Optimizer([(0.0, 1.0)], seed=seed, settings={"preset": "paper-1d"})
    assert max(run(paper, bump, 25)) > 0.99
    default = Optimizer([(0.0, 1.0)], seed=seed)
    assert max(run(default, wavy, 25)) > 0.7731442 - 1e-3


def test_asks_stay_inside_the_bounds_and_a_seed_reproduces_a_run() -> None:
    bounds = [(-5.0, 10.0), (0.0, 15.0), (100.0, 101.0)]

    def f(x: np.ndarray) -> float:
        return -float(np.sum(((x - [10.0, 0.0, 100.5]) / [15.0, 15.0, 1.0]) ** 2))

    xs = []
    for _ in range(2):
        opt = Optimizer(bounds, seed=3)
        points = []
        for _ in range(15):
            x = opt.ask()
            lo, hi = np.array(bounds).T
            assert np.all(x >= lo) and np.all(x <= hi)
            opt.tell(x, f(x))
            points.append(x)
        xs.append(np.array(points))
    np.testing.assert_array_equal(xs[0], xs[1])
    assert not np.array_equal(xs[0], _run_points(bounds, f, seed=4))


def _run_points(bounds, f, seed: int) -> np.ndarray:  # type: ignore[no-untyped-def]
    opt = Optimizer(bounds, seed=seed)
    return np.array([_ask_tell(opt, f) for _ in range(15)])


def _ask_tell(opt: Optimizer, f) -> np.ndarray:  # type: ignore[no-untyped-def]
    x = opt.ask()
    opt.tell(x, f(x))
    return x


@pytest.mark.parametrize(
    "bounds",
    [[], [(0.0, 0.0)], [(1.0, 0.0)], [(0.0, math.inf)], [(math.nan, 1.0)], [(0.0, 1.0, 2.0)]],
)
def test_bad_bounds_raise_a_clear_value_error(bounds: list) -> None:  # type: ignore[type-arg]
    with pytest.raises(ValueError, match=r"bounds|low >= high"):
        Optimizer(bounds)


@pytest.mark.parametrize(
    ("x", "reward", "message"),
    [
        ([0.5, 0.5], math.nan, "finite reward"),
        ([0.5, 0.5], math.inf, "finite reward"),
        ([0.5, 0.5], "high", "finite number"),
        ([0.5], 1.0, "shape"),
        ([[0.5, 0.5], [0.1, 0.1]], 1.0, "one point"),
        ([0.5, 1.5], 1.0, "outside the bounds"),
        ([0.5, math.nan], 1.0, "NaN"),
    ],
)
def test_bad_tells_raise_a_clear_value_error(x: list, reward: object, message: str) -> None:  # type: ignore[type-arg]
    opt = Optimizer([(0.0, 1.0), (0.0, 1.0)])
    with pytest.raises(ValueError, match=message):
        opt.tell(x, reward)  # type: ignore[arg-type]
    assert opt.n_told == 0


def test_degenerate_data_does_not_crash() -> None:
    opt = Optimizer([(0.0, 1.0), (0.0, 2.0)], seed=0)
    for _ in range(1000):
        opt.tell([0.3, 1.0], 0.5)  # 1,000 identical points, constant reward
    s = opt.suggest()
    assert np.all(np.isfinite(s.x)) and math.isfinite(s.merit)
    assert s.mean == pytest.approx(0.5)

    dup = Optimizer([(0.0, 1.0)], seed=0)
    for x, r in [(0.2, 1.0), (0.2, 0.0), (0.2, 1.0), (0.8, 0.3)]:
        dup.tell([x], r)  # duplicates with different rewards
    assert 0.0 <= dup.ask()[0] <= 1.0


def test_initial_points_are_served_first_in_order_then_the_design_is_skipped() -> None:
    pts = [[0.1, 0.2], [0.9, 0.8], [0.5, 0.5]]
    opt = Optimizer([(0.0, 1.0), (0.0, 1.0)], initial_points=pts)
    for p in pts:
        s = opt.suggest()
        assert s.initial
        np.testing.assert_allclose(opt.ask(), p)
    assert not opt.suggest().initial

    design = Optimizer([(0.0, 1.0)] * 3, settings={"n_initial": 5})
    for _ in range(5):
        design.tell(np.full(3, 0.3), 1.0)  # imported history: the design is no longer needed
    assert not design.suggest().initial


def test_paper_1d_preset_uses_four_equispaced_points_and_zero_mean() -> None:
    opt = Optimizer([(0.0, 1.0)], settings={"preset": "paper-1d"})
    firsts = [opt.ask()[0] for _ in range(4)]
    np.testing.assert_allclose(firsts, [0.125, 0.375, 0.625, 0.875])
    for x in firsts:
        opt.tell([x], 0.8)
    h = opt.hyperparameters
    assert h["widths"] == [0.1] and h["amplitude"] == 0.5 and h["noise"] == 0.05
    # Zero prior mean: far from the data the mean returns to 0, not to the rewards' mean.
    p = opt.predict([[0.0], [0.375]])
    assert p.mean[1] > 0.7 and p.mean[0] < p.mean[1]


def test_pending_points_are_believers_that_spread_successive_asks() -> None:
    opt = Optimizer([(0.0, 1.0)], seed=1, settings={"preset": "paper-1d"})
    for x in (0.125, 0.375, 0.625, 0.875):
        opt.tell([x], 0.3)
    asks = np.array([opt.ask()[0] for _ in range(4)])
    gaps = np.abs(asks[:, None] - asks[None, :])[np.triu_indices(4, 1)]
    assert gaps.min() > 0.1  # a width apart: each ask went to another unexplored place
    assert opt.predict(asks[:, None]).std.max() < 0.1 * opt.hyperparameters["amplitude"]
    opt.set_pending([])  # released (failed or expired): the next ask may go there again
    assert opt.ask()[0] == pytest.approx(asks[0])


def test_believer_keeps_the_mean_and_collapses_the_std() -> None:
    opt = Optimizer([(0.0, 1.0)], seed=0, settings={"preset": "paper-1d"})
    for x in (0.1, 0.4, 0.9):
        opt.tell([x], x)
    p0 = opt.predict([[0.65]])
    opt.set_pending([[0.65]])
    p1 = opt.predict([[0.65]])
    np.testing.assert_allclose(p1.mean, p0.mean, atol=1e-12)
    assert p1.std[0] < 0.2 * p0.std[0]


def test_tell_removes_the_matching_pending_point() -> None:
    opt = Optimizer([(0.0, 1.0)], seed=0)
    x = opt.ask()
    y = opt.ask()
    opt.tell(x, 1.0)
    assert opt._P.shape[0] == 1
    np.testing.assert_allclose(opt._P[0], ParameterSpace([(0.0, 1.0)]).to_unit(y))


def test_suggestion_explains_itself() -> None:
    opt = Optimizer([(0.0, 10.0), (0.0, 1.0)], seed=0)
    first = opt.suggest()
    assert first.initial and math.isnan(first.confidence_share) and math.isnan(first.shift)
    rng = np.random.default_rng(0)
    for x in rng.random((10, 2)) * [10.0, 1.0]:
        opt.tell(x, float(np.sin(x[0]) + x[1]))
    s = opt.suggest()
    assert not s.initial
    kappa = opt.kappa  # grown from 1 with the told trials (kappa_growth)
    assert kappa > 1.0
    assert s.merit == pytest.approx(s.mean + kappa * s.std)
    # Measured from the prior mean, the lowest told reward by default (paper presets: zero).
    lowest = float(np.min(opt._r))
    assert s.confidence_share == pytest.approx(kappa * s.std / (s.merit - lowest))
    assert 0.0 <= s.confidence_share <= 1.0
    paper = Optimizer([(0.0, 10.0), (0.0, 1.0)], seed=0, settings={"preset": "pd"})
    for u, r in zip(opt._U, opt._r, strict=True):
        paper.tell(u * [10.0, 1.0], float(r))
    t = paper.suggest()  # a zero prior mean: the paper's σ / M
    assert t.confidence_share == pytest.approx(t.std / t.merit)
    widths = np.array(opt.hyperparameters["widths"])
    expected = np.linalg.norm((s.x - x) / [10.0, 1.0] / widths)
    assert s.shift == pytest.approx(expected)
    p = opt.predict([s.x])
    assert p.merit[0] == pytest.approx(s.merit)


def test_a_rebuilt_optimizer_gives_the_same_answer() -> None:
    bounds = [(0.0, 1.0)] * 3
    live = Optimizer(bounds, seed=5)
    told = []
    for _ in range(14):
        x = live.ask()
        y = float(-np.sum((x - 0.3) ** 2))
        live.tell(x, y)
        told.append((x, y))
    pending = live.ask()
    rebuilt = Optimizer(bounds, seed=5)
    for x, y in told:
        rebuilt.tell(x, y)
    rebuilt.set_pending([pending])
    np.testing.assert_array_equal(rebuilt.suggest().x, live.suggest().x)


def test_settings_round_trip_and_clear_errors() -> None:
    for name, preset in PRESETS.items():
        assert Settings.from_dict(preset.to_dict()) == preset, name
    s = Settings.from_dict({"preset": "pd", "kappa": 2.0, "widths": [0.1, 0.2]})
    assert s.amplitude == pytest.approx(math.sqrt(0.5)) and s.kappa == 2.0
    assert s.widths == (0.1, 0.2)
    with pytest.raises(ValueError, match="unknown setting"):
        Settings.from_dict({"kapa": 1.0})
    with pytest.raises(ValueError, match="unknown preset"):
        Settings.from_dict({"preset": "nope"})
    with pytest.raises(ValueError, match="'noise' must be > 0"):
        Settings.from_dict({"noise": -1.0})
    with pytest.raises(ValueError, match="one width per parameter"):
        Optimizer([(0.0, 1.0)] * 3, settings={"widths": [0.1, 0.2]})


def test_hyperparameters_report_the_model() -> None:
    opt = Optimizer([(0.0, 1.0), (-2.0, 2.0)], seed=0)
    rng = np.random.default_rng(0)
    for x in rng.random((8, 2)) * [1.0, 4.0] - [0.0, 2.0]:
        opt.tell(x, float(100 + 10 * x[0]))
    h = opt.hyperparameters
    assert set(h) == {
        "amplitude",
        "noise",
        "widths",
        "max_step",
        "kappa",
        "merit_at_infinity",
        "noise_prior",
        "fitted_trials",
        "warped",
    }
    assert h["warped"] is False  # a linear reward: no warp explains it better
    # κ in use: 1 grown by the default kappa_growth of 2 over 8 trials on a design of 6.
    assert len(h["widths"]) == 2
    assert h["kappa"] == pytest.approx(math.sqrt(1.0 + 2.0 * math.log(8 / 6)), rel=1e-12)
    assert h["fitted_trials"] == 8  # up to 32 told trials, a fit after every tell
    assert h["merit_at_infinity"] > 100  # standardised: the prior mean is the worst reward, 100+


def test_no_design_and_no_extra_starts_still_gives_a_point() -> None:
    opt = Optimizer([(0.0, 1.0)] * 2, seed=0, settings={"n_initial": 0, "extra_starts": 0})
    x = opt.ask()
    assert x.shape == (2,) and np.all((x >= 0.0) & (x <= 1.0))
    assert not opt.suggest().initial


def _told_optimizer(n: int, defer: bool) -> tuple[Optimizer, np.random.Generator]:
    opt = Optimizer([(0.0, 1.0)] * 3, seed=4, fits=FitSchedule(deferred=defer))
    rng = np.random.default_rng(4)
    for x in rng.random((n, 3)):
        opt.tell(x, float(np.sin(4 * x).sum()))
    return opt, rng


def test_deferred_fits_keep_the_last_fit_until_the_wanted_one_is_installed() -> None:
    opt, rng = _told_optimizer(40, defer=True)
    first = opt.suggest()  # no fit installed yet: the first one is computed inside suggest
    assert opt.hyperparameters["fitted_trials"] == 40  # 32, 36, 40: +10 % on the schedule
    assert opt.fits.job() is None
    for x in rng.random((4, 3)):  # 44 told: the schedule now wants the fit of 44
        opt.tell(x, float(np.sin(4 * x).sum()))
    before = opt.hyperparameters
    assert before["fitted_trials"] == 40  # the old fit serves while the new one is computed
    job = opt.fits.job()
    assert job is not None and job[0] == 44
    opt.suggest()
    opt.fits.install(job[0], job[1]())
    assert opt.fits.job() is None
    # Installed, the model is the one an optimizer fitting inside suggest has.
    eager, _ = _told_optimizer(40, defer=False)
    for x in np.random.default_rng(4).random((44, 3))[40:]:
        eager.tell(x, float(np.sin(4 * x).sum()))
    assert opt.hyperparameters == eager.hyperparameters
    np.testing.assert_array_equal(opt.suggest().x, eager.suggest().x)
    fitted = ("amplitude", "noise", "widths")  # (here the widths sit at their cap in both)
    assert [before[k] for k in fitted] != [opt.hyperparameters[k] for k in fitted]
    assert first.x.shape == (3,)


def test_fixed_hyperparameters_have_no_fit_to_defer() -> None:
    opt = Optimizer(
        [(0.0, 1.0)],
        seed=0,
        settings={"amplitude": 1.0, "noise": 0.1, "widths": 0.3},
        fits=FitSchedule(deferred=True),
    )
    for x in (0.1, 0.5, 0.9, 0.3):
        opt.tell([x], x)
    assert opt.fits.job() is None and opt.hyperparameters["fitted_trials"] is None


def test_current_fit_names_the_fit_in_use_and_recomputes_it() -> None:
    opt, rng = _told_optimizer(40, defer=True)
    assert opt.fits.current() is None  # deferred: no fit is computed yet
    opt.suggest()  # the first one is, inside suggest
    for x in rng.random((4, 3)):  # the schedule wants 44, the model still uses 40
        opt.tell(x, float(np.sin(4 * x).sum()))
    current = opt.fits.current()
    assert current is not None
    size, work = current
    assert size == opt.hyperparameters["fitted_trials"] == 40
    U, t = work.args
    assert U.shape == (40, 3) and t.shape == (40,)
    hyper = work()
    h = opt.hyperparameters
    assert hyper.widths.tolist() == h["widths"]
    # Reward units are model units times the told rewards' spread (the first 44 now).
    assert np.isclose(hyper.noise / hyper.amplitude, h["noise"] / h["amplitude"])


def test_current_fit_is_none_without_fitted_hyperparameters() -> None:
    fixed = Optimizer(
        [(0.0, 1.0)], seed=0, settings={"amplitude": 1.0, "noise": 0.1, "widths": 0.3}
    )
    fitted = Optimizer([(0.0, 1.0)], seed=0)
    for x in (0.1, 0.5):  # fewer than fit_start (3) trials
        fixed.tell([x], x)
        fitted.tell([x], x)
    assert fixed.fits.current() is None and fitted.fits.current() is None
    fixed.tell([0.9], 0.9)
    fitted.tell([0.9], 0.9)
    assert fixed.fits.current() is None
    current = fitted.fits.current()
    assert current is not None and current[0] == 3


def test_a_shared_fit_cache_spares_a_rebuilt_optimizer_its_fit() -> None:
    import pickle

    from app.optimizer._fit import FitCache

    cache = FitCache()
    rng = np.random.default_rng(2)
    X = rng.random((12, 2))
    answers, sizes = [], []
    for _ in range(2):
        opt = Optimizer([(0.0, 1.0)] * 2, seed=3, fits=FitSchedule(cache=cache))
        for x in X:
            opt.tell(x, float(np.sin(3 * x).sum()))
        answers.append(opt.hyperparameters)
        sizes.append(len(cache))
    assert answers[0] == answers[1] and sizes[0] == sizes[1] > 0  # the second fitted nothing
    assert len(pickle.loads(pickle.dumps(cache))) == 0  # a copy in another process starts empty


def test_blas_threads_is_the_optimizers_argument_and_the_old_setting_still_works() -> None:
    import pickle
    import warnings

    from app.optimizer import BlasThreads, Settings

    assert "blas_threads" not in Settings().to_dict()  # not a setting of the method
    assert Optimizer([(0.0, 1.0)], blas_threads=None)._blas.threads is None
    shared = BlasThreads(2)
    assert Optimizer([(0.0, 1.0)], blas_threads=shared)._blas is shared
    assert pickle.loads(pickle.dumps(shared)).threads == 2  # a fit job's copy
    for bad in (0, 65, 1.5, True):
        with pytest.raises(ValueError, match="blas_threads"):
            Optimizer([(0.0, 1.0)], blas_threads=bad)  # type: ignore[arg-type]
    with pytest.warns(DeprecationWarning, match="blas_threads"):
        old = Optimizer([(0.0, 1.0)], settings={"blas_threads": 3, "kappa": 2.0})
    assert old._blas.threads == 3 and old.settings == Settings(kappa=2.0)
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", DeprecationWarning)
        given = Optimizer([(0.0, 1.0)], settings={"blas_threads": 3}, blas_threads=None)
        assert given._blas.threads is None  # the argument, when given, wins
        with pytest.raises(ValueError, match="blas_threads"):
            Settings.from_dict({"blas_threads": 0})


def test_the_hyperparameters_dict_is_a_view_of_a_frozen_dataclass() -> None:
    import dataclasses

    opt, _ = _told_optimizer(10, defer=False)
    hyper = opt.model_hyperparameters()
    assert opt.hyperparameters == hyper.to_dict()
    assert isinstance(hyper.widths, tuple) and isinstance(opt.hyperparameters["widths"], list)
    assert hyper.fitted_trials == opt.fits.in_use() == 10
    with pytest.raises(dataclasses.FrozenInstanceError):
        hyper.kappa = 2.0  # type: ignore[misc]


def test_a_fit_schedule_serves_one_optimizer() -> None:
    schedule = FitSchedule()
    Optimizer([(0.0, 1.0)], fits=schedule)
    with pytest.raises(ValueError, match="another optimizer"):
        Optimizer([(0.0, 1.0)], fits=schedule)
