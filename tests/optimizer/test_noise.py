"""The heteroscedastic noise model (setting noise_model): the second GP against scikit-learn,
the noise it recovers, the fit's gradient, and Eq. 2's bounds and monotone merit under σs(x)."""

from __future__ import annotations

import math

import numpy as np
import pytest
import scipy.optimize
from hypothesis import given, settings
from hypothesis import strategies as st

from app.optimizer import Optimizer, Settings
from app.optimizer._fit import negative_log_likelihood
from app.optimizer._gp import GaussianProcess
from app.optimizer._noise import NOISE_AMPLITUDE, fit_noise

from .test_bounds import check_bounds_over_the_ball, check_data_free_curvature
from .test_mode_search import check_merit_never_decreases


def _two_level_data(n: int, seed: int) -> tuple[np.ndarray, np.ndarray]:
    """Gives n points of [0, 1] and rewards sin(3x) with noise 0.02 left of 0.5, 0.4 right."""
    rng = np.random.default_rng(seed)
    x = rng.random((n, 1))
    sigma = np.where(x[:, 0] < 0.5, 0.02, 0.4)
    return x, np.sin(3 * x[:, 0]) + sigma * rng.standard_normal(n)


def test_the_second_gp_is_scikit_learns_gp_on_the_linearised_log_residuals() -> None:
    from sklearn.gaussian_process import GaussianProcessRegressor
    from sklearn.gaussian_process.kernels import RBF, ConstantKernel

    rng = np.random.default_rng(3)
    Y = rng.random((12, 2)) * 3
    t = np.sin(Y).sum(1) + 0.2 * rng.standard_normal(12)
    a, s = 0.8, 0.3
    model = fit_noise(Y, t, a, s, kernel="gaussian", min_noise=1e-6, iterations=1)
    # The one round by hand (the module docstring's formulas), then scikit-learn's GP on it.
    first = GaussianProcess.condition(Y, t, a, s, kernel_name="gaussian")
    A = np.linalg.inv(first.L @ first.L.T)
    share = np.clip(s**2 * np.diag(A), 0.05, 1.0)
    residual = t - first.mean_var(Y)[0]
    z = math.log(s**2) + (np.log(residual**2 / (share * s**2)) + 1.2703628454614782) / share
    reference = GaussianProcessRegressor(
        ConstantKernel(NOISE_AMPLITUDE**2, "fixed") * RBF(1.0, "fixed"),
        alpha=(math.pi**2 / 2) / share**2,
        optimizer=None,
    ).fit(Y, z - math.log(s**2))
    Z = rng.random((20, 2)) * 3
    expected = np.exp(math.log(s**2) + reference.predict(Z))
    np.testing.assert_allclose(model.variance(Z), expected, rtol=1e-9)
    np.testing.assert_allclose(model.stored, np.exp(math.log(s**2) + reference.predict(Y)))


def test_a_noise_level_per_point_is_recovered_where_the_trials_are_many() -> None:
    x, r = _two_level_data(150, 0)
    opt = Optimizer([(0.0, 1.0)], seed=0, settings={"noise_model": "heteroscedastic"})
    for xi, ri in zip(x, r, strict=True):
        opt.tell(xi, float(ri))
    noise = opt.predict(np.array([[0.2], [0.8]])).noise
    assert noise is not None
    assert 0.01 < noise[0] < 0.06  # true 0.02
    assert 0.25 < noise[1] < 0.6  # true 0.4
    homoscedastic = Optimizer([(0.0, 1.0)], seed=0)
    for xi, ri in zip(x, r, strict=True):
        homoscedastic.tell(xi, float(ri))
    one = homoscedastic.predict(np.array([[0.2], [0.8]])).noise
    assert one is not None and one[0] == one[1]  # one σs for the box
    assert one[0] == pytest.approx(homoscedastic.hyperparameters["noise"], rel=1e-12)
    # Where the noise is low, μ is trusted: it is closer to sin(3x) than the one-σs model's.
    grid = np.linspace(0.05, 0.45, 30)[:, None]
    error = np.abs(opt.predict(grid).mean - np.sin(3 * grid[:, 0])).mean()
    error_one = np.abs(homoscedastic.predict(grid).mean - np.sin(3 * grid[:, 0])).mean()
    assert error < error_one


def test_noise_of_even_spread_stays_near_the_homoscedastic_fit() -> None:
    rng = np.random.default_rng(1)
    x = rng.random((80, 2))
    r = np.cos(4 * x).sum(1) + 0.1 * rng.standard_normal(80)
    hetero = Optimizer([(0.0, 1.0)] * 2, seed=0, settings={"noise_model": "heteroscedastic"})
    for xi, ri in zip(x, r, strict=True):
        hetero.tell(xi, float(ri))
    noise = hetero.predict(rng.random((50, 2))).noise
    assert noise is not None
    assert np.all((noise > 0.1 / 2.5) & (noise < 0.1 * 2.5))


def test_the_noise_model_is_off_by_default_and_checked() -> None:
    assert Settings().noise_model == "homoscedastic"
    with pytest.raises(ValueError, match="'noise_model' must be one of"):
        Settings.from_dict({"noise_model": "sometimes"})


def test_the_likelihood_gradient_with_a_noise_shape_matches_finite_differences() -> None:
    rng = np.random.default_rng(2)
    U = rng.random((15, 3))
    t = np.sin(3 * U).sum(1) + 0.1 * rng.standard_normal(15)
    shape = np.exp(rng.normal(size=15))
    full = np.log(np.array([0.3, 0.5, 0.8, 1.1, 0.2]))
    free = np.ones(5, dtype=bool)
    for kernel in ("gaussian", "matern52"):

        def value(theta: np.ndarray, kernel: str = kernel) -> float:
            return negative_log_likelihood(theta, U, t, free, full, kernel, noise_shape=shape)[0]

        _, grad = negative_log_likelihood(full, U, t, free, full, kernel, noise_shape=shape)
        numeric = scipy.optimize.approx_fprime(full, value, 1e-6)
        np.testing.assert_allclose(grad, numeric, rtol=1e-4, atol=1e-4)


def _hetero_gp(seed: int, n: int, d: int, kernel: str = "gaussian") -> GaussianProcess:
    """Gives a GP on n random points whose noise variances span four decades."""
    rng = np.random.default_rng(seed)
    Y = rng.random((n, d)) * 3
    t = np.sin(Y).sum(1) + 0.1 * rng.standard_normal(n)
    noise_var = 10.0 ** rng.uniform(-4.0, 0.0, n)
    return GaussianProcess.condition(Y, t - t.mean(), 0.7, 0.1, noise_var, kernel)


@settings(max_examples=25, deadline=None)
@given(
    seed=st.integers(0, 10_000),
    d=st.integers(1, 5),
    n=st.integers(1, 25),
    level=st.integers(0, 6),
)
def test_bounds_hold_over_the_ball_with_a_noise_level_per_point(
    seed: int, d: int, n: int, level: int
) -> None:
    check_bounds_over_the_ball(_hetero_gp(seed, n, d), seed, level)


@settings(max_examples=25, deadline=None)
@given(
    seed=st.integers(0, 10_000),
    d=st.integers(1, 6),
    n=st.integers(1, 30),
    kernel=st.sampled_from(["gaussian", "matern52"]),
)
def test_data_free_curvature_bounds_hold_with_a_noise_level_per_point(
    seed: int, d: int, n: int, kernel: str
) -> None:
    check_data_free_curvature(_hetero_gp(seed, n, d, kernel), np.random.default_rng(seed + 1))


@settings(max_examples=30, deadline=None)
@given(
    seed=st.integers(0, 100_000),
    d=st.integers(1, 8),
    n=st.integers(2, 40),
    kappa=st.sampled_from([0.0, 1.0, 3.0]),
    expansions=st.sampled_from([0, 6]),
    kernel=st.sampled_from(["gaussian", "matern52"]),
)
def test_merit_never_decreases_along_any_trajectory_under_the_noise_model(
    seed: int, d: int, n: int, kappa: float, expansions: int, kernel: str
) -> None:
    # The GP the optimizer builds: σs(x) of the second GP at each told point.
    rng = np.random.default_rng(seed)
    upper = np.full(d, rng.uniform(1.0, 6.0))
    Y = rng.random((n, d)) * upper
    spread = np.where(Y[:, 0] > upper[0] / 2, 1.0, 0.01)
    t = np.sin(Y).sum(1) + spread * rng.standard_normal(n)
    amplitude, noise = rng.uniform(0.3, 3.0), 0.2
    model = fit_noise(Y, t, amplitude, noise, kernel=kernel, min_noise=1e-5)
    gp = GaussianProcess.condition(Y, t, amplitude, noise, model.stored, kernel)
    starts = np.vstack([Y[:10], rng.random((4, d)) * upper])
    check_merit_never_decreases(gp, starts, upper, kappa, expansions)


def test_ask_and_tell_at_200_trials_in_8_dimensions_with_the_noise_model() -> None:
    # The GP part of the goal (< 100 ms for ask + tell at N = 200, d = 8): the noise model's
    # rounds at each new state cost a few milliseconds; measured by `merit bench latency`.
    rng = np.random.default_rng(0)
    opt = Optimizer([(0.0, 1.0)] * 8, seed=0, settings={"noise_model": "heteroscedastic"})
    for x in rng.random((200, 8)):
        opt.tell(x, float(np.sin(3 * x).sum() + 0.1 * rng.standard_normal()))
    x = opt.ask()
    assert x.shape == (8,)
    opt.tell(x, 0.0)
    assert opt.predict(x[None]).noise is not None
