"""The marginal-likelihood fit: its gradient, and that it finds what generated the data."""

from __future__ import annotations

import numpy as np
import pytest
from scipy.optimize import approx_fprime

from app.optimizer._fit import fit_hyperparameters, negative_log_likelihood


@pytest.mark.parametrize("kernel", ["gaussian", "matern52"])
def test_likelihood_gradient_matches_finite_differences(kernel: str) -> None:
    rng = np.random.default_rng(0)
    U = rng.random((20, 3))
    t = np.sin(5 * U[:, 0]) + 0.1 * rng.standard_normal(20)
    fixed = np.log(np.array([0.3, 0.5, 0.8, 1.2, 0.1]))
    free = np.ones(5, dtype=bool)
    theta = fixed + 0.1 * rng.standard_normal(5)
    _, grad = negative_log_likelihood(theta, U, t, free, fixed, kernel)
    numeric = approx_fprime(
        theta, lambda th: negative_log_likelihood(th, U, t, free, fixed, kernel)[0]
    )
    np.testing.assert_allclose(grad, numeric, rtol=1e-4, atol=1e-4)


def test_fit_recovers_an_irrelevant_dimension_and_the_noise() -> None:
    rng = np.random.default_rng(1)
    U = rng.random((60, 2))
    t = np.sin(6 * U[:, 0]) + 0.05 * rng.standard_normal(60)
    t = (t - t.mean()) / t.std()
    h = fit_hyperparameters(
        U, t, amplitude=None, noise=None, widths=None, rng=np.random.default_rng(0), restarts=2
    )
    assert h.widths[1] > 3 * h.widths[0]  # the second parameter does not matter
    assert 0.1 < h.widths[0] < 0.5
    assert h.noise < 0.3


def test_on_a_deterministic_reward_the_noise_falls_below_the_old_floor_and_stops_at_min_noise() -> (
    None
):
    # A smooth reward without noise, which the Gaussian kernel fits exactly: the likelihood wants
    # σs → 0, so the fitted noise ends at the floor (the old 1e-3 of the targets' rms blurred
    # differences far above the data's own precision; the default 1e-5 is for the arithmetic).
    U = np.random.default_rng(3).random((80, 2))
    t = np.sin(4 * U[:, 0]) * np.cos(3 * U[:, 1])
    t = (t - t.min()) / t.std()  # as the optimizer standardises (prior mean: the worst reward)
    rms = float(np.sqrt(np.mean(t**2)))

    def fitted_noise(**floor: float) -> float:
        rng = np.random.default_rng(0)
        return fit_hyperparameters(
            U, t, amplitude=None, noise=None, widths=None, rng=rng, restarts=2, **floor
        ).noise

    assert fitted_noise(min_noise=1e-3) == pytest.approx(1e-3 * rms, rel=1e-6)  # it binds
    new = fitted_noise()
    assert 1e-5 * rms * (1 - 1e-9) <= new < 1e-4 * rms  # far below it, never below the floor


def test_fixed_values_stay_fixed() -> None:
    rng = np.random.default_rng(2)
    U = rng.random((15, 2))
    t = U[:, 0] - 0.5
    h = fit_hyperparameters(
        U, t, amplitude=0.7, noise=0.05, widths=None, rng=np.random.default_rng(0), restarts=1
    )
    assert h.amplitude == 0.7 and h.noise == 0.05
    assert h.widths.shape == (2,)


@pytest.mark.parametrize("kernel", ["gaussian", "matern52"])
def test_a_partial_fit_keeps_its_width_and_ends_where_the_rest_are_stationary(kernel: str) -> None:
    # NaN widths are fitted, the others kept: the profile of `merit bench replay`.
    rng = np.random.default_rng(3)
    U = rng.random((40, 3))
    t = np.sin(5 * U[:, 0]) + U[:, 1] ** 2 + 0.05 * rng.standard_normal(40)
    t = (t - t.mean()) / t.std()
    partial = np.array([np.nan, 0.25, np.nan])
    h = fit_hyperparameters(
        U, t, amplitude=None, noise=None, widths=partial, rng=np.random.default_rng(0),
        restarts=2, max_width=1.0, kernel=kernel,
    )  # fmt: skip
    assert h.widths[1] == 0.25  # exactly the given value
    full = np.log(np.concatenate([h.widths, [h.amplitude, h.noise]]))
    free = np.array([True, False, True, True, True])
    value, grad = negative_log_likelihood(full[free], U, t, free, full, kernel)
    inside = full[free] < np.log(1.0) - 1e-6  # the widths' upper bound; the others are inside
    inside[2:] = True
    assert np.all(np.abs(grad[inside]) < 2e-3 * max(1.0, abs(value))), grad
    # ... and it is no worse than the start of the fit with that width.
    start = np.log(np.array([0.3 * np.sqrt(3), 0.25, 0.3 * np.sqrt(3), 1.0, 0.1]))
    assert value <= negative_log_likelihood(start[free], U, t, free, start, kernel)[0]
    # Every width given is a full fit of the rest: bit-identical to the fixed-widths call.
    fixed = fit_hyperparameters(
        U, t, amplitude=None, noise=None, widths=np.array([0.2, 0.25, 0.5]),
        rng=np.random.default_rng(0), restarts=1, kernel=kernel,
    )  # fmt: skip
    np.testing.assert_array_equal(fixed.widths, [0.2, 0.25, 0.5])


def test_targets_that_underflow_when_squared_give_a_finite_likelihood_without_warnings() -> None:
    import warnings

    rng = np.random.default_rng(0)
    U = rng.random((6, 2))
    t = np.full(6, 1e-300) * rng.random(6)  # t² is 0 in float64
    theta = np.log(np.array([0.3, 0.3, 1.0, 0.1]))
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        value, grad = negative_log_likelihood(theta, U, t, np.ones(4, bool), theta.copy())
    assert np.isfinite(value) and np.all(np.isfinite(grad))
