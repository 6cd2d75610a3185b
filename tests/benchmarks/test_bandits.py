"""The baselines against their definitions: UCB1, UCBC, CAB1 (doubling trick) and Zooming."""

from __future__ import annotations

import math

import numpy as np
import pytest

from benchmarks.bandits import (
    CAB1,
    UCB1,
    UCBC,
    Zooming,
    cab1_arms,
    make_baseline,
    uncovered_intervals,
)


def _rng(seed: int = 0) -> np.random.Generator:
    return np.random.default_rng(seed)


def test_ucb1_plays_every_arm_once_before_using_the_index() -> None:
    ucb = UCB1(7, _rng())
    first = []
    for _ in range(7):
        arm = ucb.choose()
        first.append(arm)
        ucb.update(arm, 1.0 if arm == 3 else 0.0)
    assert sorted(first) == list(range(7))
    assert ucb.choose() == 3  # the only arm that paid, and all counts are equal


def test_ucb1_index_matches_the_formula() -> None:
    ucb = UCB1(3, _rng(), exploration=0.7)
    plays = {0: [0.9] * 20, 1: [0.5, 0.6], 2: [0.8] * 5}
    for arm, rewards in plays.items():
        for r in rewards:
            ucb.update(arm, r)
    n = 27
    index = [np.mean(r) + 0.7 * math.sqrt(2 * math.log(n) / len(r)) for r in plays.values()]
    assert ucb.choose() == int(np.argmax(index))


def test_ucb1_with_no_exploration_is_greedy() -> None:
    ucb = UCB1(3, _rng(), exploration=0.0)
    for arm, r in [(0, 0.2), (1, 0.6), (2, 0.4), (1, 0.55)]:
        ucb.update(arm, r)
    assert ucb.choose() == 1


def test_ucb1_concentrates_on_the_better_arm() -> None:
    rng = _rng(3)
    ucb = UCB1(2, rng)
    good = 0
    for _ in range(2000):
        arm = ucb.choose()
        ucb.update(arm, float(rng.uniform() < (0.8 if arm == 0 else 0.3)))
        good += arm == 0
    assert good > 0.9 * 2000


def test_ucbc_draws_inside_each_interval_once_first() -> None:
    policy = UCBC(_rng(), intervals=10)
    cells = []
    for _ in range(10):
        x = policy.ask()
        assert x.shape == (1,)
        cells.append(int(x[0] * 10))
        assert policy._asked is not None
        assert policy._asked.arm == cells[-1]
        policy.tell(x, 0.5)
    assert sorted(cells) == list(range(10))


def test_ucbc_point_is_uniform_inside_the_chosen_interval() -> None:
    policy = UCBC(_rng(1), intervals=4, exploration=0.0)
    xs = []
    for _ in range(400):
        x = policy.ask()
        # Only interval 2 ever pays, so after the first sweep it is always chosen.
        policy.tell(x, 1.0 if 0.5 <= x[0] < 0.75 else 0.0)
        xs.append(x[0])
    later = np.array(xs[4:])
    assert np.all((later >= 0.5) & (later < 0.75))
    # Uniform on [0.5, 0.75): mean 0.625, s.d. 0.072; 396 draws give a s.e. of 0.0036.
    assert abs(later.mean() - 0.625) < 0.015
    assert later.std() == pytest.approx(0.25 / math.sqrt(12), rel=0.1)


def test_cab1_grid_size_follows_kleinberg() -> None:
    for t in (8, 64, 1000):
        assert cab1_arms(t, 1.0) == math.ceil((t / math.log(t)) ** (1 / 3))
    assert cab1_arms(1000, 2.0) == math.ceil(2 * (1000 / math.log(1000)) ** (1 / 3))


def test_cab1_restarts_with_a_denser_grid_when_its_phase_doubles() -> None:
    policy = CAB1(_rng(), first_phase=8, scale=2.0)
    phase_starts = {0: 0}
    grids = {0: policy.grid.copy()}
    for t in range(8 + 16 + 32 + 1):
        x = policy.ask()
        if policy.phase not in phase_starts:
            phase_starts[policy.phase] = t
            grids[policy.phase] = policy.grid.copy()
            assert policy.ucb.counts.sum() == 0  # a restart forgets the old statistics
        k = policy.ucb.n_arms
        assert np.any(np.isclose(x[0], np.arange(1, k + 1) / k))
        policy.tell(x, 0.5)
    assert phase_starts == {0: 0, 1: 8, 2: 24, 3: 56}
    sizes = [grids[p].size for p in range(4)]
    assert sizes == [cab1_arms(8 * 2**p, 2.0) for p in range(4)]
    assert sizes == sorted(sizes) and sizes[-1] > sizes[0]


def test_uncovered_intervals_by_hand() -> None:
    c = np.array([0.5, 0.1])
    r = np.array([0.1, 0.05])
    gaps = uncovered_intervals(c, r)
    np.testing.assert_allclose(np.array(gaps), [(0.0, 0.05), (0.15, 0.4), (0.6, 1.0)])
    assert uncovered_intervals(np.array([0.5]), np.array([0.6])) == []
    assert uncovered_intervals(np.array([]), np.array([])) == [(0.0, 1.0)]


def test_zooming_activates_only_where_no_ball_covers() -> None:
    policy = Zooming(_rng(2), lipschitz=10.0, radius=math.sqrt(8.0), first_phase=3)
    policy.arms.x = [0.2]
    policy.arms.counts = [30]
    policy.arms.sums = [15.0]
    before = policy.radii()[0]
    gaps = uncovered_intervals(np.array([0.2]), np.array([before]))
    policy._activate_until_covered()
    new = policy.arms.x[1:]
    assert new, "a point was uncovered, so an arm must be activated"
    assert any(a <= new[0] <= b for a, b in gaps)
    # Afterwards every point of [0, 1] is inside some ball.
    grid = np.linspace(0.0, 1.0, 2001)
    dist = np.abs(grid[:, None] - np.asarray(policy.arms.x)[None, :])
    assert np.all((dist <= policy.radii()[None, :] + 1e-12).any(axis=1))


def test_zooming_plays_the_largest_index_and_restarts_each_phase() -> None:
    policy = Zooming(_rng(4), lipschitz=1.0, radius=math.sqrt(8.0), first_phase=2)
    ends = []
    for t in range(4 + 8 + 1):
        phase = policy.phase
        x = policy.ask()
        if policy.phase != phase:
            ends.append(t)
            assert sum(policy.arms.counts) == 0
        n = np.asarray(policy.arms.counts, dtype=float)
        means = np.divide(np.asarray(policy.arms.sums), n, out=np.zeros_like(n), where=n > 0)
        index = means + 2 * math.sqrt(8.0) * np.sqrt(policy.phase / (2 + n))
        assert index[policy.arms.x.index(x[0])] == pytest.approx(index.max())
        policy.tell(x, float(x[0]))
    assert ends == [4, 12]  # phases of 2^2 and 2^3 trials


def test_zooming_radius_formula() -> None:
    policy = Zooming(_rng(), lipschitz=4.0, radius=2.0, first_phase=3)
    policy.arms.x = [0.1, 0.9]
    policy.arms.counts = [0, 6]
    policy.arms.sums = [0.0, 3.0]
    assert policy.radii() == pytest.approx([2.0 * math.sqrt(3 / 2) / 4, 2.0 * math.sqrt(3 / 8) / 4])


@pytest.mark.parametrize("name", ["UCBC", "CAB1", "Zooming"])
def test_same_seed_same_choices_and_ask_is_idempotent(name: str) -> None:
    def run(seed: int) -> list[float]:
        policy = make_baseline(name, _rng(seed), {})
        xs = []
        for _ in range(60):
            x = policy.ask()
            assert np.array_equal(policy.ask(), x)  # asking again before telling: same point
            policy.tell(x, float(np.sin(6 * x[0]) ** 2))
            xs.append(float(x[0]))
            assert 0.0 <= x[0] <= 1.0
        return xs

    assert run(5) == run(5)
    assert run(5) != run(6)


def test_tell_errors_say_what_is_wrong() -> None:
    policy = UCBC(_rng())
    with pytest.raises(RuntimeError, match="without ask"):
        policy.tell(np.array([0.5]), 1.0)
    x = policy.ask()
    with pytest.raises(ValueError, match="asked"):
        policy.tell(x + 0.1, 1.0)
    with pytest.raises(ValueError, match="finite"):
        policy.tell(x, float("nan"))
    with pytest.raises(ValueError, match="unknown baseline"):
        make_baseline("UCB-V", _rng(), {})
