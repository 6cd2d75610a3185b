"""The subset of data past ``max_exact`` told trials: what it keeps and what it costs."""

from __future__ import annotations

import numpy as np
import pytest

from app.optimizer import Optimizer, Settings
from app.optimizer._subset import select_subset


def _smooth(X: np.ndarray) -> np.ndarray:
    """Gives a smooth reward with one broad peak at 0.6 and gentle ripples."""
    return np.exp(-((X - 0.6) ** 2).sum(1) / (2 * 0.25**2)) + 0.3 * np.sin(3 * X).mean(1)


def _data(seed: int, n: int, d: int) -> tuple[np.ndarray, np.ndarray]:
    rng = np.random.default_rng(seed)
    X = rng.random((n, d))
    return X, _smooth(X) + 0.01 * rng.standard_normal(n)


def _told(X: np.ndarray, y: np.ndarray, seed: int, **settings: object) -> Optimizer:
    opt = Optimizer([(0.0, 1.0)] * X.shape[1], seed=seed, settings=settings)
    for x, r in zip(X, y, strict=True):
        opt.tell(x, float(r))
    return opt


def test_the_subset_is_deterministic_sorted_and_of_the_asked_size() -> None:
    U, r = _data(0, 500, 3)
    widths = np.array([0.2, 0.3, 0.4])
    a = select_subset(U, r, widths, 120, np.random.default_rng([7, 3, 500]))
    b = select_subset(U, r, widths, 120, np.random.default_rng([7, 3, 500]))
    np.testing.assert_array_equal(a, b)
    assert a.shape == (120,) and np.all(np.diff(a) > 0) and a[-1] < 500
    c = select_subset(U, r, widths, 120, np.random.default_rng([8, 3, 500]))
    assert not np.array_equal(a, c)  # the seed picks the space-filling part


def test_the_subset_keeps_the_best_points_and_the_incumbents_neighbours() -> None:
    U, r = _data(1, 400, 2)
    widths = np.array([0.3, 0.3])
    keep = set(select_subset(U, r, widths, 80, np.random.default_rng(0)).tolist())
    best = np.argsort(-r, kind="stable")
    assert set(best[:20].tolist()) <= keep
    dist = (((U - U[best[0]]) / widths) ** 2).sum(1)
    assert set(np.argsort(dist)[:20].tolist()) <= keep  # the nearest are top or neighbours


def test_all_points_are_kept_up_to_the_size() -> None:
    U, r = _data(2, 50, 2)
    keep = select_subset(U, r, np.ones(2), 50, np.random.default_rng(0))
    np.testing.assert_array_equal(keep, np.arange(50))


def test_below_the_threshold_predictions_and_suggestions_are_bit_identical() -> None:
    X, y = _data(3, 60, 2)
    exact = _told(X, y, 3, max_exact=5000)
    default = _told(X, y, 3)
    at_limit = _told(X, y, 3, max_exact=60)
    Q = np.random.default_rng(0).random((30, 2))
    for other in (default, at_limit):
        np.testing.assert_array_equal(exact.predict(Q).mean, other.predict(Q).mean)
        np.testing.assert_array_equal(exact.predict(Q).std, other.predict(Q).std)
        np.testing.assert_array_equal(exact.suggest().x, other.suggest().x)


def test_above_the_threshold_the_model_uses_the_subset_and_replays_the_same() -> None:
    X, y = _data(4, 100, 2)
    a = _told(X, y, 4, max_exact=40)
    b = _told(X, y, 4, max_exact=40)
    assert a._model().gp.n == 40
    np.testing.assert_array_equal(a._model().stored, b._model().stored)
    np.testing.assert_array_equal(a.ask(), b.ask())


@pytest.mark.parametrize(("kernel", "tolerance"), [("gaussian", 0.1), ("matern52", 0.25)])
def test_near_the_incumbent_the_subset_gp_agrees_with_the_exact_one(
    kernel: str, tolerance: float
) -> None:
    # Measured on seeds 0-2 (N = 200, d = 2, K = 60): within a quarter width of the incumbent
    # |Δμ| ≤ 0.063 and |Δσ| ≤ 0.038 reward standard deviations with the Gaussian kernel, and
    # ≤ 0.17 and ≤ 0.20 with the Matérn 5/2 one, whose correlations reach farther, so the
    # dropped trials matter more; the subset's suggestion has an exact-model merit within 6e-5
    # of the exact suggestion's (relative) with either.
    X, y = _data(0, 200, 2)
    exact = _told(X, y, 0, max_exact=5000, kernel=kernel)
    subset = _told(X, y, 0, max_exact=60, kernel=kernel)
    widths = exact._model().hyper.widths
    rng = np.random.default_rng(1)
    Q = np.clip(X[np.argmax(y)] + 0.25 * widths * rng.standard_normal((200, 2)), 0.0, 1.0)
    pe, ps = exact.predict(Q), subset.predict(Q)
    assert np.max(np.abs(pe.mean - ps.mean)) <= tolerance * y.std()
    assert np.max(np.abs(pe.std - ps.std)) <= tolerance * y.std()
    best = exact.suggest().merit
    merit_of_subset_choice = float(exact.predict(subset.suggest().x[None]).merit[0])
    assert merit_of_subset_choice == pytest.approx(best, rel=1e-3)


def test_a_bad_max_exact_is_refused() -> None:
    with pytest.raises(ValueError, match="max_exact"):
        Settings.from_dict({"max_exact": 1})
