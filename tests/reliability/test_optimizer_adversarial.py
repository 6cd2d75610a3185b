"""The optimizer on adversarial data never fails an ask: duplicates, constant, huge or tiny
rewards, points on the bounds, extreme boxes, many pending points and thousands of trials.

Each case tells the data, then asks a few times: every answer must be a finite point inside the
bounds, with a finite mean and standard deviation (std >= 0) wherever they fit in a float.
"""

from __future__ import annotations

import math
from collections.abc import Callable
from itertools import product

import numpy as np
import pytest

from app.optimizer import Optimizer

Bounds = list[tuple[float, float]]
Data = Callable[[np.random.Generator], tuple[Bounds, np.ndarray, np.ndarray]]
UNIT2: Bounds = [(0.0, 1.0), (0.0, 1.0)]


def _uniform(rng: np.random.Generator, bounds: Bounds, n: int) -> np.ndarray:
    low, high = np.array(bounds).T
    return low + rng.random((n, len(bounds))) * (high - low)


CASES: dict[str, Data] = {
    "one point told 50 times, same reward": lambda rng: (
        UNIT2,
        np.full((50, 2), 0.3),
        np.full(50, 0.5),
    ),
    "one point told 50 times, different rewards": lambda rng: (
        UNIT2,
        np.full((50, 2), 0.3),
        rng.random(50),
    ),
    "constant reward at 30 points": lambda rng: (UNIT2, _uniform(rng, UNIT2, 30), np.full(30, 0.7)),
    "rewards of +-1e300": lambda rng: (
        UNIT2,
        _uniform(rng, UNIT2, 20),
        rng.choice([-1e300, 1e300], 20),
    ),
    "rewards of 1e-300": lambda rng: (UNIT2, _uniform(rng, UNIT2, 20), 1e-300 * rng.random(20)),
    "one huge outlier": lambda rng: (UNIT2, _uniform(rng, UNIT2, 20), np.r_[rng.random(19), 1e12]),
    "every corner and edge midpoint of a 3-D box": lambda rng: (
        [(-1.0, 1.0)] * 3,
        np.array(list(product([-1.0, 0.0, 1.0], repeat=3))),
        rng.random(27),
    ),
    "all points on one face": lambda rng: (
        UNIT2,
        np.c_[np.zeros(20), rng.random(20)],
        rng.random(20),
    ),
    "2000 noisy trials": lambda rng: (UNIT2, _uniform(rng, UNIT2, 2000), rng.random(2000)),
}


# Where μ + σ in reward units may exceed the largest float: only the point must be sound.
BEYOND_FLOATS: set[str] = set()
# Beyond what float64 resolves, refused with a sentence that says what to rescale
# (tests/optimizer/test_hostile.py checks the limits themselves).
REFUSED = {
    "rewards near the largest float": (UNIT2, [0.5, 0.5], 1.7e308, "rescale the rewards"),
    "a box of +-1e300": ([(-1e300, 1e300)], None, None, "rescale it"),
    "a box 1e-12 wide": ([(5.0, 5.0 + 1e-12)], None, None, "too narrow"),
}


def _check(opt: Optimizer, bounds: Bounds, finite_model: bool = True) -> None:
    low, high = np.array(bounds).T
    suggestion = opt.suggest()
    x = opt.ask()
    assert x.shape == (len(bounds),) and np.all(np.isfinite(x))
    assert np.all(low <= x) and np.all(x <= high), x
    if finite_model and not suggestion.initial:
        assert math.isfinite(suggestion.mean) and math.isfinite(suggestion.std), suggestion
        assert suggestion.std >= 0.0


@pytest.mark.parametrize("name", list(CASES))
def test_asks_never_fail_on_adversarial_data(name: str) -> None:
    rng = np.random.default_rng(7)
    bounds, X, r = CASES[name](rng)
    opt = Optimizer(bounds, seed=3)
    for x, reward in zip(X, r, strict=True):
        opt.tell(x, float(reward))
    for _ in range(3):
        _check(opt, bounds, finite_model=name not in BEYOND_FLOATS)


@pytest.mark.parametrize("name", list(REFUSED))
def test_data_beyond_float64_is_refused_with_a_sentence(name: str) -> None:
    bounds, x, reward, message = REFUSED[name]
    with pytest.raises(ValueError, match=message):
        opt = Optimizer(bounds, seed=3)
        opt.tell(x, reward)


def test_asks_without_any_tell_never_fail() -> None:
    """Many workers at once on a new study: each ask is pending before anything is told."""
    opt = Optimizer(UNIT2, seed=0, settings={"n_initial": 4})
    asked = [opt.ask() for _ in range(12)]
    assert len({tuple(x) for x in asked}) == 12
    for x in asked:
        assert np.all((x >= 0.0) & (x <= 1.0))


def test_many_pending_points_on_the_same_spot_never_fail() -> None:
    opt = Optimizer(UNIT2, seed=0)
    for x in _uniform(np.random.default_rng(1), UNIT2, 10):
        opt.tell(x, 0.5)
    opt.set_pending(np.full((40, 2), 0.5))
    for _ in range(3):
        _check(opt, UNIT2)
