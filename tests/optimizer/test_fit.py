"""The marginal-likelihood fit: its gradient, and that it finds what generated the data."""

from __future__ import annotations

import numpy as np
import pytest
from scipy.optimize import approx_fprime

from app.optimizer._fit import (
    EXACT_NOISE,
    FLAT_NOISE_PRIOR,
    NOISE_PRIOR,
    NOISELESS_DROP,
    NOISELESS_GAIN_PER_TRIAL,
    Hyperparameters,
    exact_already,
    fit_choosing_noise,
    fit_hyperparameters,
    negative_log_likelihood,
    negative_log_posterior,
)


@pytest.mark.parametrize("noise_prior", [NOISE_PRIOR, FLAT_NOISE_PRIOR, None])
@pytest.mark.parametrize("kernel", ["gaussian", "matern52"])
def test_likelihood_gradient_matches_finite_differences(
    kernel: str, noise_prior: tuple[float, float] | None
) -> None:
    rng = np.random.default_rng(0)
    U = rng.random((20, 3))
    t = np.sin(5 * U[:, 0]) + 0.1 * rng.standard_normal(20)
    fixed = np.log(np.array([0.3, 0.5, 0.8, 1.2, 0.1]))
    free = np.ones(5, dtype=bool)
    theta = fixed + 0.1 * rng.standard_normal(5)
    _, grad = negative_log_likelihood(theta, U, t, free, fixed, kernel, noise_prior)
    numeric = approx_fprime(
        theta, lambda th: negative_log_likelihood(th, U, t, free, fixed, kernel, noise_prior)[0]
    )
    np.testing.assert_allclose(grad, numeric, rtol=1e-4, atol=1e-4)


def _fit(U: np.ndarray, t: np.ndarray, **options: object) -> Hyperparameters:
    kwargs: dict = {"amplitude": None, "noise": None, "widths": None, "restarts": 2}
    kwargs.update(rng=np.random.default_rng(0), kernel="matern52", max_width=1.0)
    kwargs.update(options)
    return fit_hyperparameters(U, t, **kwargs)


def test_the_noise_prior_left_out_costs_exactly_its_term() -> None:
    rng = np.random.default_rng(4)
    U = rng.random((15, 2))
    t = np.cos(4 * U[:, 0]) + 0.02 * rng.standard_normal(15)
    h = _fit(U, t)
    rms = np.sqrt(np.mean(t**2))
    log_var = 2 * np.log(h.noise / rms)
    term = 0.5 * (log_var - NOISE_PRIOR[0]) ** 2 / NOISE_PRIOR[1]
    with_prior = negative_log_posterior(U, t, h, "matern52")
    without = negative_log_posterior(U, t, h, "matern52", None)
    assert with_prior - without == pytest.approx(term, rel=1e-9)


def test_a_noise_free_reward_is_fitted_under_the_flat_noise_prior() -> None:
    """A smooth reward without noise: the log-normal prior holds σs near an eighth of the
    signal's size; the flat one explains the rewards by far better, with σs ten times lower."""
    rng = np.random.default_rng(2)
    U = rng.random((30, 2))
    t = -np.sum((U - 0.4) ** 2, axis=1) * 10.0
    t = (t - t.min()) / t.std()
    lognormal = _fit(U, t)
    chosen = fit_choosing_noise(U, t, **_options())
    assert chosen.noise < 0.1 * lognormal.noise
    gain = negative_log_posterior(U, t, lognormal, "matern52", None) - negative_log_posterior(
        U, t, chosen, "matern52", None
    )
    assert gain > NOISELESS_GAIN_PER_TRIAL * t.size


@pytest.mark.parametrize("seed", range(4))
def test_noisy_rewards_keep_the_lognormal_noise_prior_fit_exactly(seed: int) -> None:
    rng = np.random.default_rng(seed)
    U = rng.random((25, 2))
    t = np.sin(5 * U[:, 0]) * np.cos(3 * U[:, 1]) + 0.1 * rng.standard_normal(25)
    t = (t - t.min()) / t.std()
    lognormal = _fit(U, t)
    chosen = fit_choosing_noise(U, t, **_options())
    assert _same(chosen, lognormal)  # the same fit, not a refit near it


def test_rewards_that_tie_at_different_points_keep_the_lognormal_fit() -> None:
    """A floor (clipped rewards) gives the same value at many points: a run of equal values is
    explained exactly whatever the noise elsewhere, so it never counts as noise-free."""
    rng = np.random.default_rng(5)
    U = rng.random((30, 2))
    t = np.maximum(-np.sum((U - 0.4) ** 2, axis=1) * 10.0 + 1.0, 0.0)
    assert np.sum(t == 0.0) > 2
    assert _same(fit_choosing_noise(U, t, **_options()), _fit(U, t))
    smooth = -np.sum((U - 0.4) ** 2, axis=1) * 10.0 + 1.0  # the same without the floor
    assert fit_choosing_noise(U, smooth, **_options()).flat_noise


def test_a_point_told_twice_with_the_same_reward_is_no_tie() -> None:
    rng = np.random.default_rng(6)
    U = rng.random((30, 2))
    U[-1] = U[0]
    t = -np.sum((U - 0.4) ** 2, axis=1) * 10.0 + 1.0
    assert fit_choosing_noise(U, t, **_options()).flat_noise


def test_a_given_noise_is_not_chosen_again() -> None:
    rng = np.random.default_rng(3)
    U = rng.random((20, 1))
    t = U[:, 0] ** 2
    given = fit_choosing_noise(U, t, **{**_options(), "noise": 0.1})
    assert given.noise == 0.1


def _valley(n: int, seed: int) -> tuple[np.ndarray, np.ndarray]:
    """A noise-free cost along a long, gentle valley: nearly flat along x0, steep across."""
    rng = np.random.default_rng(seed)
    U = rng.random((n, 2))
    t = -(0.3 * U[:, 0] + 8.0 * (U[:, 1] - 0.3 - 0.1 * U[:, 0]) ** 2)
    return U, (t - t.min()) / t.std()


def test_a_noise_free_fit_may_take_a_width_beyond_the_cap_up_to_its_own() -> None:
    """Exact rewards that change little along x0 ask for a width there beyond the noisy cap
    (0.58 box lengths in 2-D); a fit under the flat noise prior may take it, up to its own cap,
    and without a cap of its own it is the same fit as before, exactly."""
    U, t = _valley(30, 7)
    capped = fit_choosing_noise(U, t, **_capped())
    assert capped.flat_noise and capped.widths[0] == pytest.approx(0.58)
    assert _same(fit_choosing_noise(U, t, noiseless_max_width=None, **_capped()), capped)
    assert _same(fit_choosing_noise(U, t, noiseless_max_width=0.3, **_capped()), capped)
    longer = fit_choosing_noise(U, t, noiseless_max_width=2.0, **_capped())
    assert longer.flat_noise and 0.58 * 1.05 < longer.widths[0] <= 2.0
    assert np.all(longer.widths <= 2.0)


@pytest.mark.parametrize("seed", range(3))
def test_noisy_rewards_are_fitted_the_same_whatever_the_noiseless_cap(seed: int) -> None:
    U, t = _valley(30, seed)
    noisy = t + 0.3 * np.random.default_rng(seed + 10).standard_normal(t.size)
    kept = fit_choosing_noise(U, noisy, **_capped())
    assert not kept.flat_noise
    assert _same(fit_choosing_noise(U, noisy, noiseless_max_width=5.0, **_capped()), kept)


def _capped() -> dict:
    """Gives _options with the noisy widths' cap of 2-D (a fresh rng each time)."""
    return {**_options(), "max_width": 0.58}


def test_a_long_exact_run_stays_on_the_flat_noise_prior() -> None:
    """120 exact rewards, half of them near the optimum as a long search leaves them: the
    log-normal fit's σs has fallen five prior deviations on its own, so the flat fit no longer
    drops it tenfold, and is kept because the log-normal fit found the rewards exact itself."""
    rng = np.random.default_rng(7)
    U = rng.random((120, 2))
    U[60:] = np.clip(0.3 + 0.05 * rng.standard_normal((60, 2)), 0.0, 1.0)
    t = -((U[:, 0] - 0.3) ** 2 + 3.0 * (U[:, 1] - 0.3) ** 2)
    t = (t - t.min()) / t.std()
    lognormal = _fit(U, t, max_width=0.58)
    flat = _fit(U, t, max_width=0.58, noise_prior=FLAT_NOISE_PRIOR, start=lognormal, restarts=0)
    assert flat.noise > NOISELESS_DROP * lognormal.noise  # the tenfold drop does not hold
    assert lognormal.noise <= EXACT_NOISE * np.sqrt(np.mean(t**2))
    assert exact_already(lognormal, t)
    assert fit_choosing_noise(U, t, **_capped()).flat_noise
    noisy = t + 0.2 * np.random.default_rng(8).standard_normal(t.size)
    assert not exact_already(_fit(U, noisy, max_width=0.58), noisy)
    assert not fit_choosing_noise(U, noisy, **_capped()).flat_noise


def _same(a: Hyperparameters, b: Hyperparameters) -> bool:
    return (a.amplitude, a.noise, a.warped, a.flat_noise) == (
        b.amplitude,
        b.noise,
        b.warped,
        b.flat_noise,
    ) and np.array_equal(a.widths, b.widths)


def _options() -> dict:
    return {
        "amplitude": None,
        "noise": None,
        "widths": None,
        "restarts": 2,
        "rng": np.random.default_rng(0),
        "kernel": "matern52",
        "max_width": 1.0,
    }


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
