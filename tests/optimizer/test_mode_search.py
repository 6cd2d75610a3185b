"""The mode search: the merit never decreases, and it stops at stationary points."""

from __future__ import annotations

import numpy as np
import pytest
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
    kernel=st.sampled_from(["gaussian", "matern52"]),
)
def test_merit_never_decreases_along_any_trajectory(
    seed: int, d: int, n: int, noise: float, kappa: float, expansions: int, kernel: str
) -> None:
    rng = np.random.default_rng(seed)
    upper = np.full(d, rng.uniform(1.0, 6.0))
    Y = rng.random((n, d)) * upper
    t = rng.standard_normal(n) * rng.choice([0.1, 1.0, 10.0])
    amplitude = rng.uniform(0.3, 3.0)
    gp = GaussianProcess.condition(Y, t, amplitude, noise, kernel_name=kernel)
    starts = np.vstack([Y[:10], rng.random((4, d)) * upper])
    check_merit_never_decreases(gp, starts, upper, kappa, expansions)


def check_merit_never_decreases(
    gp: GaussianProcess,
    starts: np.ndarray,
    upper: np.ndarray,
    kappa: float,
    expansions: int,
) -> None:
    """Checks that a mode search from `starts` in the box [0, upper] never lowers any start's
    merit, stays in the box, and reports the merit of the modes it ends at (also
    test_noise's check)."""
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
    np.testing.assert_allclose(
        modes.merit, mean + kappa * np.sqrt(var), atol=1e-8 * gp.amplitude**2
    )


@pytest.mark.parametrize("kernel", ["gaussian", "matern52"])
def test_the_paper_step_converges_to_a_stationary_point(kernel: str) -> None:
    rng = np.random.default_rng(0)
    Y = rng.random((12, 2)) * 4
    t = np.sin(Y).sum(1)
    gp = GaussianProcess.condition(Y, t, 1.0, 0.1, kernel_name=kernel)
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


def _random_gp(seed: int, d: int = 3, n: int = 25) -> tuple[GaussianProcess, np.ndarray]:
    rng = np.random.default_rng(seed)
    upper = np.full(d, 4.0)
    Y = rng.random((n, d)) * upper
    gp = GaussianProcess.condition(Y, np.sin(Y).sum(1), 1.0, 0.05)
    return gp, upper


def test_gradients_reusing_values_are_the_fresh_gradients_exactly() -> None:
    gp, upper = _random_gp(0)
    Z = np.random.default_rng(1).random((7, 3)) * upper
    fresh = gp.gradients(Z)
    reused = gp.gradients(Z, gp.values(Z))
    for name in ("mean", "var", "std", "grad_mean", "grad_var", "grad_std", "sq_dist"):
        np.testing.assert_array_equal(getattr(reused, name), getattr(fresh, name))
    mean, var = gp.mean_var(Z)
    np.testing.assert_array_equal(mean, fresh.mean)
    np.testing.assert_array_equal(var, fresh.var)


def test_doublings_in_one_batch_are_those_of_the_doubling_loop() -> None:
    # The loop _advance replaces: double the (clipped) step while the doubled step stays within
    # m and the merit rises.
    from app.optimizer._merit import merit
    from app.optimizer._mode_search import _advance, _State

    kappa, max_step, expansions = 1.0, 0.5, 6
    for seed in range(5):
        gp, upper = _random_gp(seed)
        rng = np.random.default_rng(seed + 100)
        Z = rng.random((12, 3)) * upper
        Z[:3, 0] = upper[0] - 1e-3  # next to a wall: the doublings get clipped
        st = _State(gp, Z, kappa)
        direction = rng.standard_normal((12, 3))
        step = (
            direction
            / np.linalg.norm(direction, axis=1)[:, None]
            * rng.uniform(0.0, 0.2, 12)[:, None]
        )
        step = np.clip(Z + step, 0.0, upper) - Z
        idx = np.arange(12)
        M_old = st.merit.copy()
        expected, lowered = [], []
        for i in range(12):
            mean, var = gp.mean_var(Z[i : i + 1] + step[i : i + 1])
            current = float(merit(mean, np.sqrt(var), kappa)[0])
            lowered.append(current < M_old[i])
            s = step[i].copy()
            for _ in range(expansions):
                if np.linalg.norm(s) == 0.0 or 2.0 * np.linalg.norm(s) > max_step:
                    break
                candidate = np.clip(Z[i] + 2.0 * s, 0.0, upper)
                mean, var = gp.mean_var(candidate[None])
                value = float(merit(mean, np.sqrt(var), kappa)[0])
                if value <= current:
                    break
                s, current = candidate - Z[i], value
            expected.append(Z[i] if lowered[-1] else Z[i] + s)
        worse = _advance(
            st, idx, gp, Z.copy(), step.copy(), upper, kappa, max_step, expansions, M_old
        )
        np.testing.assert_array_equal(worse, lowered)
        np.testing.assert_allclose(st.Z, np.array(expected), atol=1e-12)
        assert np.all(st.merit >= M_old)


def test_merged_starts_stop_beside_a_better_start_and_keep_the_best_mode() -> None:
    rng = np.random.default_rng(3)
    Y = rng.random((30, 4)) * 3.0
    gp = GaussianProcess.condition(Y, -((Y - 1.5) ** 2).sum(1), 1.0, 0.05)
    upper = np.full(4, 3.0)
    starts = np.vstack([Y, rng.random((8, 4)) * upper])
    options = dict(kappa=1.0, max_step=0.5, tolerance=1e-4, max_iterations=100, expansions=6)
    every = mode_search(gp, starts, upper, **options)
    merged = mode_search(gp, starts, upper, merge_radius=0.01, **options)
    assert not every.merged.any()
    assert merged.merged.sum() > 10  # most starts climb one hill
    kept = ~merged.merged
    # A merged start was on its way to a mode that a kept start reached: climbing on from where
    # it stopped ends there.
    on = mode_search(gp, merged.z[merged.merged], upper, **options)
    for z in on.z:
        assert np.min(np.linalg.norm(merged.z[kept] - z, axis=1)) < 1e-2
    assert merged.merit[kept].max() >= every.merit.max() - 1e-9
    assert merged.iterations.sum() < 0.8 * every.iterations.sum()


def _many_points_gp(seed: int, n: int, d: int, noise: float) -> tuple[GaussianProcess, np.ndarray]:
    rng = np.random.default_rng(seed)
    upper = np.full(d, 3.0)
    Y = rng.random((n, d)) * upper
    return GaussianProcess.condition(Y, np.sin(Y).sum(1), 1.0, noise), upper


@settings(max_examples=30, deadline=None)
@given(
    seed=st.integers(0, 100_000),
    n=st.sampled_from([5, 40, 150]),
    d=st.integers(1, 6),
    noise=st.sampled_from([1e-3, 0.05, 0.3]),
    level=st.integers(0, 12),
)
def test_the_shortcut_is_taken_only_where_the_data_free_bounds_win(
    seed: int, n: int, d: int, noise: float, level: int
) -> None:
    # Where data_free_wins holds, Eq. 2's minima pick the data-free bounds at every point.
    from app.optimizer._mode_search import BoundTerms, kernel_weights

    gp, upper = _many_points_gp(seed, n, d, noise)
    terms = BoundTerms(gp, 0.5)
    Z = np.random.default_rng(seed + 1).random((6, d)) * upper
    values = gp.values(Z)
    g = gp.gradients(Z, values)
    lv = np.full(6, level)
    if not terms.data_free_wins(values.Ks @ kernel_weights(gp), g.std, lv):
        return
    b = terms.bounds(g.sq_dist, g.var, np.linalg.norm(g.grad_var, axis=1), lv, terms.q_std_global)
    assert np.all(np.minimum(b.q_mean, terms.q_mean_global) == terms.q_mean_global)
    assert np.all(np.minimum(b.q_var / np.sqrt(b.p_var), terms.q_std_global) == terms.q_std_global)


def test_the_shortcut_changes_no_result(monkeypatch: pytest.MonkeyPatch) -> None:
    # The search with the shortcut and without it (the superposition at every step) agree bit
    # for bit, on data where the shortcut is taken and where it is not.
    from app.optimizer._mode_search import BoundTerms

    taken = []
    original = BoundTerms.data_free_wins

    def spy(self: BoundTerms, *args: np.ndarray) -> bool:
        taken.append(original(self, *args))
        return taken[-1]

    for seed, n, d, noise in ((0, 150, 6, 0.05), (1, 60, 3, 0.3), (2, 12, 2, 1e-3)):
        gp, upper = _many_points_gp(seed, n, d, noise)
        starts = np.vstack([gp.Y[:20], np.random.default_rng(seed).random((6, d)) * upper])
        options = dict(kappa=1.0, max_step=0.5, tolerance=1e-4, max_iterations=60)
        for extra in ({"expansions": 6, "merge_radius": 0.01}, {"expansions": 0}):
            with monkeypatch.context() as m:
                m.setattr(BoundTerms, "data_free_wins", spy)
                fast = mode_search(gp, starts, upper, **options, **extra)
            with monkeypatch.context() as m:
                m.setattr(BoundTerms, "data_free_wins", lambda self, *args: False)
                slow = mode_search(gp, starts, upper, **options, **extra)
            for name in ("z", "mean", "std", "merit", "iterations", "converged", "merged"):
                np.testing.assert_array_equal(getattr(fast, name), getattr(slow, name))
            assert fast.guarded_steps == slow.guarded_steps
    assert any(taken) and not all(taken)
