"""The local bounds of Sec. II-C against numeric second derivatives and sampled minima."""

from __future__ import annotations

import numpy as np
from hypothesis import given, settings
from hypothesis import strategies as st

from app.optimizer._gp import GaussianProcess
from app.optimizer._mode_search import (
    ENVELOPE_BETAS,
    RADIUS_LEVELS,
    BoundTerms,
    envelope_constants,
    log_h1,
    log_h2,
)

from .conftest import random_gp

FAST = settings(max_examples=25, deadline=None)


def hessian_norm_of_gaussian(rho: float, scale: float) -> float:
    """Gives ‖∂² exp(-scale ρ²)‖ at distance ρ, from its eigenvalues (radial and tangential)."""
    g = np.exp(-scale * rho**2)
    return float(max(abs(4 * scale**2 * rho**2 - 2 * scale), 2 * scale) * g)


@FAST
@given(delta=st.floats(0.0, 8.0), extra=st.floats(0.0, 5.0))
def test_h1_and_h2_bound_the_gaussians_hessians_beyond_their_distance(
    delta: float, extra: float
) -> None:
    rho = delta + extra
    assert hessian_norm_of_gaussian(rho, 0.5) <= np.exp(log_h1(np.array(delta))) * (1 + 1e-12)
    assert hessian_norm_of_gaussian(rho, 1.0) <= np.exp(log_h2(np.array(delta))) * (1 + 1e-12)


@FAST
@given(delta=st.floats(0.0, 10.0))
def test_h1_is_tighter_than_the_papers_bound(delta: float) -> None:
    # The paper: ‖∂²k‖ < σa² exp(-r²/6). H1 is the exact monotone envelope, so it is below.
    assert np.exp(log_h1(np.array(delta))) <= np.exp(-(delta**2) / 6) + 1e-15


def test_hessian_of_the_kernel_matches_finite_differences() -> None:
    rng = np.random.default_rng(0)
    for _ in range(20):
        z = rng.normal(size=3) * 1.5
        h = 1e-4
        f = lambda x: np.exp(-0.5 * x @ x)  # noqa: E731
        H = np.empty((3, 3))
        for i in range(3):
            for j in range(3):
                ei, ej = np.eye(3)[i] * h, np.eye(3)[j] * h
                H[i, j] = (f(z + ei + ej) - f(z + ei - ej) - f(z - ei + ej) + f(z - ei - ej)) / (
                    4 * h * h
                )
        assert abs(np.linalg.norm(H, 2) - hessian_norm_of_gaussian(np.linalg.norm(z), 0.5)) < 1e-5


@FAST
@given(rho=st.floats(0.0, 12.0), level=st.integers(0, RADIUS_LEVELS - 1))
def test_gaussian_envelopes_bound_the_per_midpoint_terms(rho: float, level: int) -> None:
    m = 0.5
    c_h2, c_g2 = envelope_constants(m)
    r = m * 2.0**-level
    delta = max(rho - r, 0.0)
    for b, beta in enumerate(ENVELOPE_BETAS):
        envelope = np.exp(-beta * rho**2)
        assert np.exp(log_h2(np.array(delta))) <= c_h2[level, b] * envelope * (1 + 1e-9)
        assert np.exp(-(delta**2)) <= c_g2[level, b] * envelope * (1 + 1e-9)


def test_sum_of_gaussians_form_of_the_variance_equals_the_matrix_form() -> None:
    gp = random_gp(3, 9, 2, amplitude=0.8, noise=0.2)
    a2 = gp.amplitude**2
    Y, A = gp.Y, gp.inverse
    delta_sq = ((Y[:, None] - Y[None]) ** 2).sum(-1)
    gamma = a2 * A * np.exp(-0.25 * delta_sq)  # γ_ij with the a² the paper's constants need
    mid = 0.5 * (Y[:, None] + Y[None])  # (n, n, d)
    for z in np.random.default_rng(0).random((5, 2)) * 3:
        k_prime = a2 * np.exp(-((z - mid) ** 2).sum(-1))
        v_sum = a2 - np.sum(gamma * k_prime)
        _, v = gp.mean_var(z[None])
        assert abs(v_sum - v[0]) < 1e-10


def numeric_hessians(gp: GaussianProcess, z: np.ndarray, h: float = 1e-5) -> tuple:  # type: ignore[type-arg]
    """Gives the Hessians of μ and v at z by central differences of the analytic gradients."""
    d = z.size
    Hm, Hv = np.empty((d, d)), np.empty((d, d))
    for k in range(d):
        e = np.eye(d)[k] * h
        plus, minus = gp.gradients((z + e)[None]), gp.gradients((z - e)[None])
        Hm[:, k] = (plus.grad_mean[0] - minus.grad_mean[0]) / (2 * h)
        Hv[:, k] = (plus.grad_var[0] - minus.grad_var[0]) / (2 * h)
    return Hm, Hv


def exact_superposition_q_var(gp: GaussianProcess, z: np.ndarray, r: float) -> float:
    """Gives the paper's q(v) summed over all n² midpoints (the reference the fast form bounds)."""
    a2 = gp.amplitude**2
    Y = gp.Y
    gamma = a2 * gp.inverse * np.exp(-0.25 * ((Y[:, None] - Y[None]) ** 2).sum(-1))
    rho = np.linalg.norm(z - 0.5 * (Y[:, None] + Y[None]), axis=-1)
    return float(a2 * np.sum(np.abs(gamma) * np.exp(log_h2(np.maximum(rho - r, 0.0)))))


@FAST
@given(
    seed=st.integers(0, 10_000),
    d=st.integers(1, 5),
    n=st.integers(1, 25),
    noise=st.sampled_from([0.01, 0.1, 0.5]),
    level=st.integers(0, 6),
)
def test_bounds_hold_over_the_ball(seed: int, d: int, n: int, noise: float, level: int) -> None:
    check_bounds_over_the_ball(random_gp(seed, n, d, amplitude=0.7, noise=noise), seed, level)


def check_bounds_over_the_ball(gp: GaussianProcess, seed: int, level: int) -> None:
    """Checks the Eq. 2 bounds of ball `level` around a random point against the exact
    superposition and numeric Hessians at points inside it (also test_noise's check)."""
    d = gp.Y.shape[1]
    terms = BoundTerms(gp, 0.5)
    rng = np.random.default_rng(seed)
    z = rng.random(d) * 3
    g = gp.gradients(z[None])
    lv = np.array([level])
    b = terms.bounds(g.sq_dist, g.var, np.linalg.norm(g.grad_var, axis=1), lv)
    r = float(terms.radius(lv)[0])
    # The fast Gaussian-envelope form is an upper bound of the exact n² superposition.
    assert b.q_var[0] >= exact_superposition_q_var(gp, z, r) * (1 - 1e-9)
    assert b.p_var[0] > 0.0
    directions = rng.normal(size=(12, d))
    inside = z + directions / np.linalg.norm(directions, axis=1)[:, None] * rng.random((12, 1)) * r
    for x in np.vstack([z, inside]):
        Hm, Hv = numeric_hessians(gp, x)
        assert np.linalg.norm(Hm, 2) <= b.q_mean[0] * (1 + 1e-6) + 1e-6
        assert np.linalg.norm(Hv, 2) <= b.q_var[0] * (1 + 1e-6) + 1e-6
        assert gp.mean_var(x[None])[1][0] >= b.p_var[0] * (1 - 1e-9)


@FAST
@given(
    seed=st.integers(0, 10_000),
    d=st.integers(1, 6),
    n=st.integers(1, 30),
    kernel=st.sampled_from(["gaussian", "matern52"]),
)
def test_data_free_curvature_bounds_hold(seed: int, d: int, n: int, kernel: str) -> None:
    # -σ'' ≤ √λ4 a and |μ''| ≤ √λ4 a ‖μ‖_H along any direction, however clustered the data
    # (λ4 = 3 for the Gaussian kernel, 25 for the Matérn 5/2).
    rng = np.random.default_rng(seed)
    Y = rng.random((n, d)) * rng.choice([0.2, 3.0])  # sometimes nearly duplicate points
    t = rng.standard_normal(n)
    check_data_free_curvature(GaussianProcess.condition(Y, t, 0.9, 0.02, kernel_name=kernel), rng)


def check_data_free_curvature(gp: GaussianProcess, rng: np.random.Generator) -> None:
    """Checks -σ'' ≤ q_std_global and |μ''| ≤ q_mean_global by central differences along ten
    random directions at random points (also test_noise's check)."""
    d = gp.Y.shape[1]
    terms = BoundTerms(gp, 0.5)
    for _ in range(10):
        z = rng.random(d) * 3
        e = rng.normal(size=d)
        e /= np.linalg.norm(e)
        h = 1e-3
        mean, var = gp.mean_var(np.vstack([z - h * e, z, z + h * e]))
        std = np.sqrt(var)
        sigma2 = (std[0] - 2 * std[1] + std[2]) / h**2
        mu2 = (mean[0] - 2 * mean[1] + mean[2]) / h**2
        assert sigma2 >= -terms.q_std_global * (1 + 1e-3) - 1e-3
        assert abs(mu2) <= terms.q_mean_global * (1 + 1e-3) + 1e-3
