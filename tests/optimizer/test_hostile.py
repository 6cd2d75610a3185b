"""Well-formed but hostile input: extreme magnitudes and costly settings are refused with a
sentence or served within bounded time; none breaks the optimizer."""

from __future__ import annotations

import math
import time

import numpy as np
import pytest

from app.optimizer import FitCache, FitSchedule, Optimizer, Settings
from app.optimizer._settings import LIMITS, MAX_SECONDS


def _finite(*values: float) -> bool:
    return all(math.isfinite(float(v)) for v in values)


@pytest.mark.parametrize("warping", ["none", "power"])
def test_rewards_up_to_1e300_give_finite_answers_and_beyond_are_refused(warping: str) -> None:
    opt = Optimizer([(0.0, 1.0)], seed=0, settings={"warping": warping})
    for x, r in [(0.1, -1e300), (0.5, 1e300), (0.9, 0.0), (0.3, 1.0), (0.7, -5e299)]:
        opt.tell([x], r)
    for _ in range(3):
        s = opt.suggest()
        assert _finite(s.mean, s.std, s.merit) and 0.0 <= s.x[0] <= 1.0
        opt.tell(opt.ask(), 1e299)
    post = opt.predict([[0.2], [0.8]])
    assert np.all(np.isfinite(post.mean)) and np.all(np.isfinite(post.merit))
    assert _finite(*opt.hyperparameters["widths"], opt.hyperparameters["merit_at_infinity"])
    for huge in (1.7976931348623157e308, -1.7976931348623157e308, 1e301):
        with pytest.raises(ValueError, match="rescale the rewards"):
            opt.tell([0.4], huge)
    assert opt.n_told == 8  # nothing stored by the refused tells
    opt.suggest()


@pytest.mark.parametrize(
    ("bounds", "message"),
    [
        ([(-1e308, 1e308)], "beyond"),
        ([(0.0, 1e16)], "beyond"),
        ([(0.0, 5e-324)], "too narrow"),
        ([(1e6, 1e6 + 1e-2)], "too narrow"),
        ([(1.0, 1.0 + 1e-10)], "too narrow"),
    ],
)
def test_bounds_the_arithmetic_cannot_resolve_are_refused(bounds: list, message: str) -> None:
    with pytest.raises(ValueError, match=message):
        Optimizer(bounds)
    with pytest.raises(ValueError, match=message):
        Optimizer(parameters=[{"name": "p", "low": bounds[0][0], "high": bounds[0][1]}])


@pytest.mark.parametrize("bounds", [[(-1e15, 1e15)], [(1e-12, 2e-12)], [(1e6, 1e6 + 2.0)]])
def test_bounds_at_the_edge_of_what_is_allowed_give_distinct_points(bounds: list) -> None:
    opt = Optimizer(bounds, seed=0)
    (low, high), xs = bounds[0], []
    for _ in range(8):
        x = opt.ask()
        xs.append(float(x[0]))
        opt.tell(x, float(np.sin(6.0 * (x[0] - low) / (high - low))))
    assert len(set(xs)) == 8
    assert all(bounds[0][0] <= x <= bounds[0][1] for x in xs)


@pytest.mark.parametrize("name", sorted(LIMITS))
def test_every_costly_setting_has_an_upper_bound(name: str) -> None:
    Settings.from_dict({name: LIMITS[name]})  # the limit itself is allowed
    with pytest.raises(ValueError, match=f"'{name}' must be an integer between"):
        Settings.from_dict({name: LIMITS[name] + 1})


@pytest.mark.parametrize("name", ["search_seconds", "fit_seconds"])
def test_deadlines_are_positive_and_bounded(name: str) -> None:
    for bad in (0.0, -1.0, MAX_SECONDS * 2, math.inf):
        with pytest.raises(ValueError, match=name):
            Settings.from_dict({name: bad})


def _told(settings: dict, n: int = 40, d: int = 4, fits: FitSchedule | None = None) -> Optimizer:
    rng = np.random.default_rng(1)
    opt = Optimizer([(0.0, 1.0)] * d, seed=1, settings=settings, fits=fits)
    for x in rng.random((n, d)):
        opt.tell(x, float(-np.sum((x - 0.4) ** 2) + 0.01 * rng.standard_normal()))
    return opt


def test_a_search_past_its_deadline_answers_with_the_best_mode_so_far() -> None:
    costly = {"max_starts": 256, "extra_starts": 256, "max_iterations": 1000, "expansions": 12}
    opt = _told({**costly, "search_seconds": 1e-6})
    assert opt.hyperparameters["fitted_trials"] == 40  # the fit first: the deadline is the search's
    start = time.monotonic()
    s = opt.suggest()
    assert time.monotonic() - start < 5.0
    assert not s.complete and np.all((s.x >= 0.0) & (s.x <= 1.0)) and _finite(s.merit)
    batch = opt.suggest_batch(3)
    assert all(not p.complete for p in batch)
    assert _told({}).suggest().complete  # the defaults finish well within theirs


def test_a_fit_past_its_deadline_keeps_the_best_so_far_and_is_not_cached() -> None:
    slow = {"fit_restarts": 16, "fit_seconds": 1e-4}
    cache = FitCache()
    opt = _told(slow, n=120, d=6, fits=FitSchedule(cache=cache))
    hyper = opt.hyperparameters
    assert _finite(hyper["amplitude"], hyper["noise"], *hyper["widths"])
    assert len(cache) == 0  # a cut fit is not remembered
    assert opt.suggest() is not None
