"""The reward warp (setting ``warping``): the Yeo-Johnson transform against its definition and
scipy's, its inverse and slope against the mathematics, and the optimizer's reported values
through it."""

from __future__ import annotations

import math

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st
from scipy import stats

from app.optimizer import Optimizer, Settings
from app.optimizer._warp import (
    LAMBDA_RANGE,
    Targets,
    Warp,
    fit_warp,
    log_likelihood,
    yeo_johnson,
    yeo_johnson_inverse,
    yeo_johnson_slope,
)

LAMBDAS = [0.0, 0.3, 1.0, 1.7, 2.0, 2.6]
Z = np.array([-40.0, -3.0, -0.5, -1e-9, 0.0, 1e-9, 0.4, 2.0, 25.0])


@pytest.mark.parametrize("lam", LAMBDAS)
def test_yeo_johnson_is_scipys_transform_and_increasing(lam: float) -> None:
    w = yeo_johnson(Z, lam)
    np.testing.assert_allclose(w, stats.yeojohnson(Z, lmbda=lam), rtol=1e-12, atol=1e-15)
    assert np.all(np.diff(w) > 0.0)


@pytest.mark.parametrize("lam", LAMBDAS)
def test_inverse_and_slope_are_the_transforms(lam: float) -> None:
    np.testing.assert_allclose(yeo_johnson_inverse(yeo_johnson(Z, lam), lam), Z, rtol=1e-9)
    h = 1e-6
    for z in Z[np.abs(Z) > 1e-3]:
        numeric = (yeo_johnson(np.array([z + h]), lam) - yeo_johnson(np.array([z - h]), lam)) / (
            2 * h
        )
        np.testing.assert_allclose(yeo_johnson_slope(np.array([z]), lam), numeric, rtol=1e-6)


def test_the_inverse_of_a_value_past_the_warps_range_is_finite() -> None:
    # Above λ = 2 the warp is bounded below by -1 / (λ - 2): a lower value has no preimage.
    lam = 3.0
    z = yeo_johnson_inverse(np.array([-1.5, -1e6, -np.inf]), lam)
    assert np.all(np.isfinite(z)) and np.all(z < -1e6)


@pytest.mark.parametrize("lam", [0.0, 1.0, 2.0])
def test_in_the_fitted_range_every_value_has_a_finite_preimage(lam: float) -> None:
    w = np.array([-1e6, -50.0, -1.0, 0.0, 1.0, 50.0, 1e6])
    z = yeo_johnson_inverse(w, lam)
    assert np.all(np.isfinite(z)) and np.all(np.diff(z) > 0.0)


def test_the_fitted_lambda_is_scipys_maximum_likelihood() -> None:
    rng = np.random.default_rng(0)
    r = -np.exp(rng.normal(0.0, 0.5, 40))  # a long tail of bad rewards: λ above 1
    warp = fit_warp(r)
    assert warp is not None
    z = (r - r.mean()) / r.std()
    reference = stats.yeojohnson_normmax(z)
    assert LAMBDA_RANGE[0] < reference < LAMBDA_RANGE[1]
    assert warp.lam == pytest.approx(reference, abs=5e-3)
    assert log_likelihood(z, warp.lam) >= log_likelihood(z, reference) - 1e-6
    np.testing.assert_allclose(
        stats.yeojohnson_llf(reference, z), stats.yeojohnson_llf(warp.lam, z), rtol=1e-5
    )


def test_normal_rewards_are_warped_about_the_identity() -> None:
    r = np.random.default_rng(1).normal(3.0, 2.0, 200)
    warp = fit_warp(r)
    assert warp is not None and abs(warp.lam - 1.0) < 0.2


def test_too_few_or_equal_rewards_are_not_warped() -> None:
    assert fit_warp(np.array([1.0, 2.0, 3.0])) is None
    assert fit_warp(np.full(10, 0.5)) is None


@given(
    st.lists(st.floats(-1e6, 1e6), min_size=4, max_size=30, unique=True),
    st.floats(-3.0, 3.0),
)
@settings(max_examples=60, deadline=None)
def test_targets_map_rewards_and_back_with_their_slope(rewards: list[float], t: float) -> None:
    r = np.array(rewards)
    warp = fit_warp(r)
    targets = Targets(offset=-0.7, scale=1.3, warp=warp)
    np.testing.assert_allclose(targets.to_reward(targets.to_model(r)), r, rtol=1e-7, atol=1e-6)
    h = 1e-6
    tt = np.array([t - h, t, t + h])
    back = targets.to_reward(tt)
    assert back[0] <= back[1] <= back[2]
    numeric = (back[2] - back[0]) / (2 * h)
    assert float(targets.reward_slope(tt[1:2])[0]) == pytest.approx(numeric, rel=1e-3, abs=1e-6)


def _ellipsoid(x: np.ndarray) -> float:
    """A cost of huge range: 1 to 10⁶ along the axes (BBOB's f2 in shape)."""
    return float(np.sum(10.0 ** (6.0 * np.arange(x.size) / max(1, x.size - 1)) * (x - 0.3) ** 2))


def test_warped_optimizer_reports_in_reward_units() -> None:
    opt = Optimizer([(-1.0, 1.0)] * 2, seed=0, settings={"warping": "power"})
    for _ in range(20):
        x = opt.ask()
        opt.tell(x, -_ellipsoid(np.asarray(x)))
    model = opt._model()
    assert model.targets.warp is not None and model.targets.warp.lam > 1.0
    told = opt._r
    post = opt.predict(opt.space.from_unit(opt._U))
    # Noise-free rewards: μ at the told points is their reward, and the merit a quantile above it.
    np.testing.assert_allclose(post.mean, told, rtol=0.05, atol=0.05 * np.std(told))
    assert np.all(post.merit >= post.mean) and np.all(post.std >= 0.0)
    s = opt.suggest()
    assert s.merit >= s.mean and 0.0 <= s.confidence_share <= 1.0
    hyper = opt.hyperparameters
    far = float(model.targets.to_reward(np.array([opt.kappa * model.hyper.amplitude]))[0])
    assert hyper["merit_at_infinity"] == pytest.approx(far)
    assert math.isfinite(hyper["amplitude"]) and hyper["noise"] > 0.0
    rec = opt.recommend()
    assert rec.mean == pytest.approx(float(np.max(told)), rel=0.05, abs=0.05 * np.std(told))


def test_a_warped_minimisation_reports_the_users_values() -> None:
    opt = Optimizer([(-1.0, 1.0)] * 2, seed=3, settings={"warping": "power"}, direction="minimize")
    for _ in range(15):
        x = opt.ask()
        opt.tell(x, _ellipsoid(np.asarray(x)))
    post = opt.predict([[0.3, 0.3], [-1.0, 1.0]])
    assert np.all(post.merit <= post.mean)  # the lower bound of a cost
    assert post.mean[0] < post.mean[1]


def _steep(x: np.ndarray) -> float:
    """A cost of huge range: e^(3 ‖x − 0.3‖₁), 1 at its optimum and e^21 at a corner of [−2, 2]²."""
    return float(np.exp(3.0 * np.sum(np.abs(np.asarray(x) - 0.3))))


def test_warping_lowers_the_noise_a_cost_of_huge_range_is_fitted_with() -> None:
    """The cause the warp is for: the unwarped GP fits the large costs with a noise level that
    buries the differences between the best trials."""
    from scipy.stats import qmc

    X = qmc.Sobol(2, seed=0).random(32) * 4.0 - 2.0
    noise = {}
    for warping in ("none", "power"):
        opt = Optimizer([(-2.0, 2.0)] * 2, seed=0, settings={"warping": warping})
        for x in X:
            opt.tell(x, -_steep(x))
        assert opt.hyperparameters["warped"] is (warping == "power")
        noise[warping] = opt.hyperparameters["noise"]  # σs in reward units at the best trial
    gap = np.diff(np.sort(-np.array([_steep(x) for x in X]))[-2:])[0]
    assert noise["none"] > gap  # the two best trials are within the unwarped noise
    assert noise["power"] < 0.5 * noise["none"], noise


OPTIONS = {
    "prior_mean": "worst",
    "kernel": "matern52",
    "amplitude": None,
    "noise": None,
    "widths": None,
    "restarts": 2,
    "max_width": 1.0,
}


def test_the_warp_is_used_where_it_explains_the_rewards_clearly_better() -> None:
    from scipy.stats import qmc

    from app.optimizer._warp import fit_choosing_warp

    X = qmc.Sobol(2, seed=0).random(32)
    steep = -np.array([_steep(x * 4.0 - 2.0) for x in X])
    assert fit_choosing_warp(X, steep, rng=np.random.default_rng(0), **OPTIONS).warped
    rng = np.random.default_rng(1)
    even = np.sin(6.0 * X[:, 0]) + X[:, 1] + rng.uniform(-0.05, 0.05, 32)  # noisy, even spread
    for tail in (False, True):
        chosen = fit_choosing_warp(X, even, rng=np.random.default_rng(0), tail=tail, **OPTIONS)
        assert not chosen.warped
    assert not fit_choosing_warp(X[:3], steep[:3], rng=np.random.default_rng(0), **OPTIONS).warped


def test_a_default_study_on_a_steep_cost_ends_warped_and_one_on_noisy_splines_does_not() -> None:
    from benchmarks.splines import make_functions

    opt = Optimizer([(-2.0, 2.0)] * 2, seed=0)
    for _ in range(30):
        x = opt.ask()
        opt.tell(x, -_steep(x))
    assert opt.hyperparameters["warped"]
    f = make_functions(1, 0)[0]
    rng = np.random.default_rng(0)
    opt = Optimizer([(0.0, 1.0)], seed=0)
    for _ in range(40):
        x = opt.ask()
        opt.tell(x, f.sample(x, rng))
    assert not opt.hyperparameters["warped"]


def test_the_setting_is_checked() -> None:
    assert Settings.from_dict({"warping": "power"}).warping == "power"
    with pytest.raises(ValueError, match="'warping' must be one of"):
        Settings.from_dict({"warping": "log"})
    assert Settings().warping == "tail"
    for preset in ("paper-1d", "pd", "grasp"):
        assert Settings.from_dict({"preset": preset}).warping == "none"


def test_warp_of_rewards_up_to_1e300_is_finite() -> None:
    warp = fit_warp(np.array([-1e300, 1e300, 0.0, 1.0, -5e299]))
    assert warp is not None and math.isfinite(warp.center) and math.isfinite(warp.spread)
    assert np.all(np.isfinite(warp(np.array([-1e300, 1e300]))))
    assert isinstance(warp, Warp)


@pytest.mark.parametrize("tail", [False, True])
@pytest.mark.parametrize("lam", [0.4, 1.0, 1.6, 2.0])
def test_the_likelihood_is_the_normal_one_of_the_warp_with_its_jacobian(
    tail: bool, lam: float
) -> None:
    z = np.random.default_rng(2).standard_normal(25) * 1.5
    warp = Warp(center=0.0, spread=1.0, lam=lam, tail=tail)
    w = warp(z)
    log_slopes = np.log(warp.slope(z))
    h = 1e-6
    numeric = np.log((warp(z + h) - warp(z - h)) / (2 * h))
    np.testing.assert_allclose(log_slopes, numeric, atol=1e-6)
    expected = -0.5 * z.size * math.log(float(np.var(w))) + float(np.sum(log_slopes))
    assert log_likelihood(z, lam, tail=tail) == pytest.approx(expected, rel=1e-10)


def test_the_tail_warp_is_the_identity_above_the_mean_and_compresses_below() -> None:
    r = -np.exp(np.random.default_rng(3).normal(0.0, 1.5, 40))
    warp = fit_warp(r, tail=True)
    assert warp is not None and warp.tail and 1.0 <= warp.lam <= 2.0 and warp.lam > 1.5
    above = r[r >= warp.center]
    np.testing.assert_allclose(warp(above), (above - warp.center) / warp.spread, rtol=1e-12)
    below = np.sort(r[r < warp.center])
    assert np.all(np.diff(warp(below)) > 0.0)
    assert np.all(np.abs(warp(below)) <= np.abs((below - warp.center) / warp.spread))
    w = np.linspace(-300.0, 10.0, 50)  # past about -700 the log tail overflows a float
    np.testing.assert_allclose(warp(warp.inverse(w)), w, rtol=1e-9, atol=1e-9)
