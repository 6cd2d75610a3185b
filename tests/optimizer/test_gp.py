"""The GP posterior against scikit-learn and against finite differences."""

from __future__ import annotations

import numpy as np
import pytest
import scipy.linalg
from scipy.optimize import approx_fprime
from sklearn.gaussian_process import GaussianProcessRegressor
from sklearn.gaussian_process.kernels import RBF, ConstantKernel, Matern, WhiteKernel

from app.optimizer._gp import GaussianProcess, cholesky_with_jitter, solve_lower
from app.optimizer._merit import merit, merit_gradient

from .conftest import random_gp


@pytest.mark.parametrize("kernel_name", ["gaussian", "matern52"])
@pytest.mark.parametrize("d", [1, 3])
def test_posterior_equals_scikit_learn_with_the_same_fixed_kernel(d: int, kernel_name: str) -> None:
    rng = np.random.default_rng(d)
    widths = rng.uniform(0.2, 0.6, d)
    amplitude, noise = 0.8, 0.15
    U = rng.random((12, d))
    t = np.cos(4 * U).sum(1)
    gp = GaussianProcess.condition(U / widths, t, amplitude, noise, kernel_name=kernel_name)
    shape = RBF(widths, "fixed") if kernel_name == "gaussian" else Matern(widths, "fixed", nu=2.5)
    kernel = ConstantKernel(amplitude**2, "fixed") * shape + WhiteKernel(noise**2, "fixed")
    sk = GaussianProcessRegressor(kernel, optimizer=None, normalize_y=False).fit(U, t)
    Q = rng.random((30, d))
    mean, var = gp.mean_var(Q / widths)
    # scikit-learn's predictive std includes the white noise; the latent variance does not.
    sk_mean, sk_std = sk.predict(Q, return_std=True)
    np.testing.assert_allclose(mean, sk_mean, rtol=1e-8, atol=1e-10)
    np.testing.assert_allclose(var + noise**2, sk_std**2, rtol=1e-7, atol=1e-10)


def test_posterior_interpolates_when_noise_vanishes() -> None:
    rng = np.random.default_rng(0)
    Y = rng.random((8, 2)) * 4
    t = rng.standard_normal(8)
    gp = GaussianProcess.condition(Y, t, 1.0, 1e-5)
    mean, var = gp.mean_var(Y)
    np.testing.assert_allclose(mean, t, atol=1e-6)
    assert np.all(var < 1e-8)


def test_far_from_data_the_prior_returns() -> None:
    gp = random_gp(1, 10, 2)
    mean, var = gp.mean_var(np.array([[100.0, 100.0]]))
    assert abs(mean[0]) < 1e-12
    assert var[0] == pytest.approx(1.0)


@pytest.mark.parametrize("kernel", ["gaussian", "matern52"])
@pytest.mark.parametrize(("d", "seed"), [(1, 0), (2, 1), (5, 2), (8, 3)])
def test_gradients_of_mean_std_and_merit_match_finite_differences(
    d: int, seed: int, kernel: str
) -> None:
    gp = random_gp(seed, 15, d, kernel=kernel)
    rng = np.random.default_rng(seed + 100)
    for z in rng.random((4, d)) * 3:
        g = gp.gradients(z[None, :])

        def mu(x: np.ndarray) -> float:
            return float(gp.mean_var(x[None, :])[0][0])

        def sd(x: np.ndarray) -> float:
            return float(np.sqrt(gp.mean_var(x[None, :])[1][0]))

        def m(x: np.ndarray) -> float:
            mean, var = gp.mean_var(x[None, :])
            return float(merit(mean, np.sqrt(var), 1.5)[0])

        eps = 1e-6
        np.testing.assert_allclose(g.grad_mean[0], approx_fprime(z, mu, eps), atol=1e-5)
        np.testing.assert_allclose(g.grad_std[0], approx_fprime(z, sd, eps), atol=1e-5)
        np.testing.assert_allclose(
            merit_gradient(g.grad_mean, g.grad_std, 1.5)[0], approx_fprime(z, m, eps), atol=1e-5
        )


def test_cholesky_adds_jitter_only_when_it_must() -> None:
    K = np.ones((3, 3))  # rank one: plain Cholesky fails
    L = cholesky_with_jitter(K)
    assert np.allclose(L @ L.T, K, atol=1e-6)
    good = np.array([[2.0, 0.5], [0.5, 1.0]])
    np.testing.assert_allclose(cholesky_with_jitter(good), np.linalg.cholesky(good))


def test_no_data_gives_the_prior() -> None:
    gp = GaussianProcess.condition(np.empty((0, 2)), np.empty(0), 0.7, 0.1)
    g = gp.gradients(np.zeros((3, 2)))
    np.testing.assert_allclose(g.std, 0.7)
    assert np.all(g.grad_mean == 0.0)


@pytest.mark.parametrize("kernel", ["gaussian", "matern52"])
@pytest.mark.parametrize("n, m", [(0, 3), (12, 1), (40, 7)])
def test_extending_a_posterior_equals_conditioning_on_all_the_data(
    n: int, m: int, kernel: str
) -> None:
    rng = np.random.default_rng(n + m)
    Y = rng.uniform(0, 3, (n + m, 2))
    t = np.sin(Y).sum(1)
    noise_var = np.concatenate([np.full(n, 0.1**2), np.full(m, 0.005**2)])  # believers
    base = GaussianProcess.condition(Y[:n], t[:n], 1.3, 0.1, kernel_name=kernel)
    grown = base.extend(Y[n:], t[n:], noise_var[n:])
    whole = GaussianProcess.condition(Y, t, 1.3, 0.1, noise_var, kernel)
    assert grown.kernel == kernel
    np.testing.assert_allclose(grown.L, whole.L, rtol=1e-9, atol=1e-12)
    np.testing.assert_allclose(grown.alpha, whole.alpha, rtol=1e-8, atol=1e-10)
    np.testing.assert_array_equal(grown.noise_var, whole.noise_var)
    Z = rng.uniform(-1, 4, (25, 2))
    for got, expected in zip(grown.mean_var(Z), whole.mean_var(Z), strict=True):
        np.testing.assert_allclose(got, expected, rtol=1e-9, atol=1e-12)
    assert base.extend(Y[:0], t[:0], noise_var[:0]) is base


@pytest.mark.parametrize("order", ["C", "F"])
@pytest.mark.parametrize("transpose", [False, True])
def test_solve_lower_is_scipys_triangular_solve_to_the_bit(order: str, transpose: bool) -> None:
    rng = np.random.default_rng(7)
    A = rng.standard_normal((30, 30))
    L = np.asarray(np.linalg.cholesky(A @ A.T + 30 * np.eye(30)), order=order)
    B = rng.standard_normal((7, 30)).T  # (30, 7) F-ordered, as the GP's Ks.T
    got = solve_lower(L, B, transpose=transpose)
    want = scipy.linalg.solve_triangular(
        L, B, lower=True, trans="T" if transpose else "N", check_finite=False
    )
    assert np.array_equal(got, want)
    np.testing.assert_allclose((L.T if transpose else L) @ got, B, atol=1e-10)
    assert solve_lower(L, np.zeros((30, 0))).shape == (30, 0)
    with pytest.raises(np.linalg.LinAlgError):
        solve_lower(np.zeros((3, 3)), np.ones((3, 1)))
