"""The mode search: the merit never decreases, and it stops at stationary points."""

from __future__ import annotations

import numpy as np
from hypothesis import given, settings
from hypothesis import strategies as st

from app.optimizer._gp import GaussianProcess
from app.optimizer._merit import merit_gradient
from app.optimizer._mode_search import mode_search


@settings(max_examples=30, deadline=None)
@given(
    seed=st.integers(0, 100_000),
    d=st.integers(1, 8),
    n=st.integers(1, 40),
    noise=st.sampled_from([1e-3, 0.05, 0.3]),
    kappa=st.sampled_from([0.0, 1.0, 3.0]),
    expansions=st.sampled_from([0, 6]),
)
def test_merit_never_decreases_along_any_trajectory(
    seed: int, d: int, n: int, noise: float, kappa: float, expansions: int
) -> None:
    rng = np.random.default_rng(seed)
    upper = np.full(d, rng.uniform(1.0, 6.0))
    Y = rng.random((n, d)) * upper
    t = rng.standard_normal(n) * rng.choice([0.1, 1.0, 10.0])
    amplitude = rng.uniform(0.3, 3.0)
    gp = GaussianProcess.condition(Y, t, amplitude, noise)
    starts = np.vstack([Y[:10], rng.random((4, d)) * upper])
    history: list[np.ndarray] = []
    modes = mode_search(
        gp,
        starts,
        upper,
        kappa=kappa,
        max_step=0.5,
        tolerance=1e-4,
        max_iterations=40,
        expansions=expansions,
        record=history,
    )
    trajectory = np.array(history)  # (iterations + 1, S)
    assert np.all(np.diff(trajectory, axis=0) >= 0.0)
    assert np.all((modes.z >= 0.0) & (modes.z <= upper))
    mean, var = gp.mean_var(modes.z)
    # Two ways to the variance (cho_solve, triangular solve) agree to round-off of a².
    np.testing.assert_allclose(modes.merit, mean + kappa * np.sqrt(var), atol=1e-8 * amplitude**2)


def test_the_paper_step_converges_to_a_stationary_point() -> None:
    rng = np.random.default_rng(0)
    Y = rng.random((12, 2)) * 4
    t = np.sin(Y).sum(1)
    gp = GaussianProcess.condition(Y, t, 1.0, 0.1)
    upper = np.full(2, 50.0)  # far walls: the modes are interior
    modes = mode_search(gp, Y, upper, kappa=1.0, max_step=0.5, tolerance=1e-6, max_iterations=2000)
    assert modes.converged.all()
    g = gp.gradients(modes.z)
    grad = merit_gradient(g.grad_mean, g.grad_std, 1.0)
    assert np.abs(grad).max() < 1e-3
    assert modes.guarded_steps == 0  # the bounds, not the guard, keep M rising


def test_single_point_mode_is_found_exactly() -> None:
    # One observation t at 0 with κ = 0: μ(z) = c exp(-½ z²) peaks exactly at the data point.
    gp = GaussianProcess.condition(np.zeros((1, 1)), np.array([1.0]), 1.0, 0.1)
    modes = mode_search(
        gp,
        np.array([[1.5]]),
        np.array([5.0]),
        kappa=0.0,
        max_step=0.5,
        tolerance=1e-8,
        max_iterations=500,
    )
    assert abs(modes.z[0, 0]) < 1e-4
