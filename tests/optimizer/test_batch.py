"""suggest_batch: k GP-BUCB picks from one mode search, each with the earlier ones pending."""

from __future__ import annotations

import numpy as np
import pytest

from app.optimizer import Optimizer
from app.optimizer._optimizer import SAME_MODE


def _told(d: int = 3, n: int = 40, seed: int = 0, settings: dict | None = None) -> Optimizer:
    rng = np.random.default_rng(seed)
    opt = Optimizer([(0.0, 1.0)] * d, seed=seed, settings=settings)
    centre = rng.random(d)
    for x in rng.random((n, d)):
        opt.tell(x, float(np.exp(-np.sum((x - centre) ** 2) / 0.1) + np.sin(9 * x[0]) / 4))
    return opt


def test_the_first_pick_is_the_suggestion_and_the_state_is_unchanged() -> None:
    opt = _told()
    opt.set_pending([[0.5, 0.5, 0.5]])
    alone = opt.suggest()
    batch = opt.suggest_batch(5)
    assert len(batch) == 5
    np.testing.assert_array_equal(batch[0].x, alone.x)
    assert batch[0].merit == alone.merit
    # Nothing was left pending: the next suggestion is the same as before the batch.
    np.testing.assert_array_equal(opt.suggest().x, alone.x)
    np.testing.assert_array_equal(opt.suggest_batch(1)[0].x, alone.x)


@pytest.mark.parametrize(
    ("settings", "gap"),
    [
        # κ fixed at 1: one search's modes leave at most 5 % of the merit's range.
        ({"kappa_growth": 0.0}, 0.05),
        # The default κ has grown to about 2.3 here: σ weighs more, the merit has more modes
        # far from the data than one search finds, and the gap measured is 8.6 %.
        ({}, 0.10),
    ],
)
def test_each_pick_is_explained_with_the_earlier_picks_as_believers(
    settings: dict, gap: float
) -> None:
    opt = _told(settings=settings)
    batch = opt.suggest_batch(6)
    for j in range(1, len(batch)):
        opt.set_pending([s.x for s in batch[:j]])
        posterior = opt.predict(batch[j].x[None, :])
        assert posterior.merit[0] == pytest.approx(batch[j].merit, rel=1e-9, abs=1e-12)
        assert posterior.std[0] == pytest.approx(batch[j].std, rel=1e-9, abs=1e-12)
        # No candidate the batch could have taken beats the pick under that model by much:
        # the pick is at least as good as the best of a fresh search's modes minus the gap
        # that one search's modes leave (measured here, not assumed, on random points).
        probe = opt.predict(np.random.default_rng(j).random((2000, 3)))
        assert batch[j].merit >= np.max(probe.merit) - gap * np.ptp(probe.merit)


def _wavy_optimizer() -> Optimizer:
    # Few data and a large κ: σ matters, so each believer pushes the next pick elsewhere.
    opt = Optimizer([(0.0, 1.0)] * 2, seed=3, settings={"kappa": 3.0})
    for x in [[0.2, 0.2], [0.8, 0.3], [0.5, 0.9], [0.4, 0.5], [0.7, 0.7], [0.1, 0.8]]:
        opt.tell(x, float(np.sin(5 * x[0]) * np.cos(4 * x[1])))
    return opt


def test_believers_spread_a_batch_as_they_spread_successive_asks() -> None:
    batch = np.array([s.x for s in _wavy_optimizer().suggest_batch(6)])
    gaps = np.linalg.norm(batch[:, None, :] - batch[None, :, :], axis=2)
    assert np.min(gaps[np.triu_indices(6, 1)]) > 0.05
    # Successive asks (a full search each, the earlier ones pending) begin the same way.
    opt = _wavy_optimizer()
    asked = np.array([opt.ask() for _ in range(3)])
    np.testing.assert_allclose(batch[:3], asked, atol=0.02)


def test_a_batch_serves_the_initial_design_first() -> None:
    opt = Optimizer([(0.0, 1.0)] * 2, seed=1, initial_points=[[0.1, 0.1], [0.9, 0.9]])
    batch = opt.suggest_batch(3)
    assert [s.initial for s in batch] == [True, True, False]
    np.testing.assert_allclose([s.x for s in batch[:2]], [[0.1, 0.1], [0.9, 0.9]])
    assert opt.suggest().initial  # still the first design point: the batch left no pending


def test_a_batch_larger_than_the_candidates_runs_another_search() -> None:
    opt = Optimizer(
        [(0.0, 1.0)],
        seed=0,
        settings={"max_starts": 2, "extra_starts": 1, "kappa": 2.0},
        initial_points=[[0.3], [0.6]],
    )
    opt.tell([0.3], 0.2)
    opt.tell([0.6], 0.5)
    batch = opt.suggest_batch(7)  # 3 starts, so at least two searches
    assert len(batch) == 7
    assert all(0.0 <= s.x[0] <= 1.0 and np.isfinite(s.merit) for s in batch)


@pytest.mark.parametrize("k", [0, -1, 1.5, True, "2"])
def test_a_bad_batch_size_raises_a_clear_value_error(k: object) -> None:
    with pytest.raises(ValueError, match="k must be an integer >= 1"):
        _told().suggest_batch(k)  # type: ignore[arg-type]


def _converged_bowl(**settings: object) -> Optimizer:
    """A noise-free bowl after 30 sequential asks: the merit's top is one flat, narrow hill,
    where believers alone leave the later picks of a batch a hair from the first."""
    opt = Optimizer([(0.0, 1.0)] * 2, seed=2, settings=settings)
    for _ in range(30):
        x = opt.ask()
        opt.tell(x, -float(np.sum((x - 0.5) ** 2)))
    return opt


def _gaps_in_widths(opt: Optimizer, points: np.ndarray) -> np.ndarray:
    """Gives the distances between every two of the points, in the model's widths."""
    widths = np.asarray(opt.model_hyperparameters().widths)
    z = np.asarray(points) / widths
    gaps = np.linalg.norm(z[:, None, :] - z[None, :, :], axis=2)
    return gaps[np.triu_indices(len(points), 1)]


def test_no_pick_of_a_batch_repeats_an_earlier_pick_or_a_pending_point() -> None:
    opt = _converged_bowl()
    running = opt.ask()
    opt.set_pending([running])
    batch = np.array([s.x for s in opt.suggest_batch(6)])
    assert np.min(_gaps_in_widths(opt, np.vstack([running, batch]))) > SAME_MODE
    # Successive asks with the earlier ones pending (an Optuna study's running trials) too.
    asked = [opt.ask() for _ in range(4)]
    assert np.min(_gaps_in_widths(opt, np.vstack([running, *asked]))) > SAME_MODE
    # Still near the optimum: moved off a pending point by rings of 0.01 widths and up.
    assert np.max(np.abs(batch - 0.5)) < 0.1


def test_with_nothing_pending_no_pending_repeats_changes_nothing() -> None:
    on, off = _converged_bowl(), _converged_bowl(no_pending_repeats=False)
    np.testing.assert_array_equal(on.suggest().x, off.suggest().x)
    np.testing.assert_array_equal(on.suggest_batch(1)[0].x, off.suggest_batch(1)[0].x)
    np.testing.assert_array_equal(on.suggest_batch(3)[0].x, off.suggest_batch(3)[0].x)
