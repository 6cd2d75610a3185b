"""What keeps the search exploring: κ's growth, starts on the faces, no repeats of known
points, and the state that says when the search exploits one mode."""

from __future__ import annotations

import math

import numpy as np
import pytest

from app.optimizer import Optimizer
from app.optimizer._optimizer import EXPLOITING, EXPLORING


def _slope(x: np.ndarray) -> float:
    """A noise-free linear slope with its maximum at the corner (1, 1), as BBOB's f5."""
    return float(x[0] + 2.0 * x[1])


def _run(settings: dict, asks: int, seed: int = 0) -> np.ndarray:
    opt = Optimizer([(0.0, 1.0), (0.0, 1.0)], seed=seed, settings=settings)
    points = []
    for _ in range(asks):
        x = opt.ask()
        opt.tell(x, _slope(x))
        points.append(x)
    return np.array(points)


def _repeats(points: np.ndarray) -> int:
    return sum(
        bool(np.any(np.max(np.abs(points[:k] - points[k]), axis=1) <= 1e-9))
        for k in range(1, len(points))
    )


def test_kappa_grows_as_the_square_root_of_the_log_of_the_trials_per_design_point() -> None:
    # The stall-driven growth left out (the told rewards are all equal: a stall).
    settings = {"kappa": 1.5, "kappa_growth": 2.0, "kappa_stall": 0.0}
    opt = Optimizer([(0.0, 1.0)] * 2, seed=0, settings=settings)
    n0 = opt._initial.shape[0]
    values = []
    for k in range(40):
        values.append(opt.kappa)
        expected = 1.5 * math.sqrt(1.0 + 2.0 * math.log(max(1.0, k / n0)))
        assert opt.kappa == pytest.approx(expected, rel=1e-12)
        opt.tell([k / 40, 0.5], 0.0)
    assert values == sorted(values) and values[-1] > 1.5
    fixed = Optimizer(
        [(0.0, 1.0)], seed=0, settings={"kappa": 1.5, "kappa_growth": 0.0, "kappa_stall": 0.0}
    )
    for k in range(20):
        fixed.tell([k / 20], 0.0)
    assert fixed.kappa == 1.5


def test_face_points_lie_on_every_face_and_the_nearest_corner() -> None:
    u = np.array([0.2, 0.7, 0.4])
    faces = Optimizer._face_points(u)
    assert faces.shape == (7, 3)
    for k in range(3):
        assert faces[k, k] == 0.0 and faces[3 + k, k] == 1.0
        others = [j for j in range(3) if j != k]
        assert np.array_equal(faces[k, others], u[others])
    assert np.array_equal(faces[6], [0.0, 1.0, 0.0])


def test_no_repeats_keeps_a_noise_free_search_off_the_points_it_knows() -> None:
    # On the slope a search that may repeat asks the corner again and again; one that may not
    # repeats once (which shows the rewards are deterministic), then asks a new point every
    # time, and still climbs to the corner's neighbourhood.
    repeating = _run({"no_repeats": False, "face_starts": True}, 30)
    assert _repeats(repeating) >= 5
    fresh = _run({"no_repeats": True, "face_starts": True}, 30)
    assert _repeats(fresh) <= 1
    assert max(_slope(x) for x in fresh) > 3.0 - 0.02


def test_no_repeats_changes_nothing_while_no_mode_repeats_a_told_point() -> None:
    def bump(x: np.ndarray) -> float:
        return float(np.exp(-8.0 * np.sum((x - 0.6) ** 2)))

    runs = []
    for flag in (True, False):
        opt = Optimizer([(0.0, 1.0), (0.0, 1.0)], seed=3, settings={"no_repeats": flag})
        points = []
        for k in range(16):
            x = opt.ask()
            opt.tell(x, bump(x) + 0.05 * np.sin(7.0 * k))  # a deterministic "noise"
            points.append(x)
        runs.append(np.array(points))
    assert _repeats(runs[1]) == 0  # the premise: left alone, this search repeats nothing
    assert np.array_equal(runs[0], runs[1])


def test_repeats_stay_allowed_while_repeated_points_gave_different_rewards() -> None:
    opt = Optimizer([(0.0, 1.0)], seed=0, settings={"no_repeats": True})
    for x, r in [(0.2, 0.1), (0.5, 0.4), (0.8, 0.3)]:
        opt.tell([x], r)
    assert not opt._deterministic()  # nothing repeated yet: the first repeat is allowed
    opt.tell([0.5], 0.4)
    assert opt._deterministic()  # the same reward again
    opt.tell([0.2], 0.15)
    assert not opt._deterministic()  # a repeat that gave another reward: noise


def test_clipped_rewards_that_tie_across_points_are_not_taken_for_deterministic() -> None:
    # Noise clipped at 1 gives 1.0 at the top again and again: a repeat that gives 1.0 twice
    # says nothing about the noise when another point gave 1.0 too.
    opt = Optimizer([(0.0, 1.0)], seed=0, settings={"no_repeats": True})
    for x, r in [(0.2, 0.1), (0.5, 1.0), (0.55, 1.0), (0.8, 0.3), (0.5, 1.0)]:
        opt.tell([x], r)
    assert not opt._deterministic()


def test_face_starts_find_the_corner_of_a_slope() -> None:
    best = max(_slope(x) for x in _run({"face_starts": True, "no_repeats": True}, 20))
    assert best > 3.0 - 1e-6


def _told(points: list[float], rewards: list[float]) -> Optimizer:
    settings = {
        "amplitude": 0.3,
        "noise": 0.01,
        "widths": 0.1,
        "standardize": False,
        "n_initial": 2,
    }
    opt = Optimizer([(0.0, 1.0)], seed=0, settings=settings)
    for x, r in zip(points, rewards, strict=True):
        opt.tell([x], r)
    return opt


def test_the_search_state_says_when_it_exploits_one_mode() -> None:
    # Far from the data the merit is κσa = 0.3 below the best reward 1.0, and the last five
    # trials sit within 0.2 widths of each other: exploiting.
    cluster = [0.1, 0.9, 0.50, 0.51, 0.49, 0.505, 0.495]
    state, note = _told(cluster, [0.0, 0.0, 1.0, 1.0, 1.0, 1.0, 1.0]).search_state()
    assert state == EXPLOITING and "below the best told reward" in note
    # The same rewards spread over the box: exploring.
    spread = [0.1, 0.9, 0.2, 0.4, 0.6, 0.8, 0.3]
    assert _told(spread, [0.0, 0.0, 1.0, 1.0, 1.0, 1.0, 1.0]).search_state()[0] == EXPLORING
    # A merit far away that reaches the best reward: exploring, wherever the trials sit.
    assert _told(cluster, [0.0, 0.0, 0.2, 0.2, 0.2, 0.2, 0.2]).search_state()[0] == EXPLORING
    assert _told(cluster[:4], [0.0, 0.0, 1.0, 1.0]).search_state()[0] == EXPLORING  # too few


_FIXED = {"amplitude": 1.0, "noise": 0.1, "widths": 0.1, "kappa_growth": 0.0, "n_initial": 2}


def test_stalled_counts_the_trailing_trials_within_one_width_of_the_last() -> None:
    opt = Optimizer([(0.0, 1.0)], seed=0, settings=_FIXED)
    for x in (0.1, 0.9):  # the initial design: never counted
        opt.tell([x], 0.0)
    assert opt._stalled() == 0
    for x in (0.2, 0.8, 0.5):
        opt.tell([x], 0.0)
    assert opt._stalled() == 1  # 0.8 is six widths from 0.5
    for k in range(7):
        opt.tell([0.5 + 0.01 * (k % 3)], 0.0)
    assert opt._stalled() == 8  # the seven and 0.5 itself, all within 0.1 of 0.52
    opt.tell([0.95], 0.0)
    assert opt._stalled() == 1
    for _ in range(4):
        opt.tell([0.95], 0.0)
    assert opt._stalled() == 5
    # A reward above the best before it by more than the noise σs (0.1 of the rewards' std) is
    # progress.
    opt.tell([0.96], 0.5)
    assert opt._stalled() == 0
    opt.tell([0.96], 0.501)  # within the noise σs of the best (0.1 std): a stall again
    assert opt._stalled() == 1


def test_kappa_grows_while_the_search_stalls_and_some_region_is_unseen() -> None:
    g = 1.5
    settings = {**_FIXED, "widths": 0.5, "kappa_stall": g}
    opt = Optimizer([(0.0, 1.0)] * 2, seed=0, settings=settings)
    opt.tell([0.1, 0.1], 1.0)
    opt.tell([0.9, 0.9], 1.0)
    for k in range(20):
        m = opt._stalled()
        assert m == k
        # The box holds 1 / 0.5² = 4 cells of one width: affordable from 4 trials on, and the
        # corners (0, 1) and (1, 0) stay far from every trial.
        assert opt._unexplored() == (opt.n_told >= 4)
        excess = max(0, m - 5)
        assert opt.kappa == pytest.approx(math.sqrt(1.0 + g * excess / 5), rel=1e-12)
        opt.tell([0.5 + 0.001 * k, 0.5], 1.0)
    assert opt.kappa > 2.0


def test_kappa_does_not_grow_on_a_stall_where_the_box_is_too_big_to_cover() -> None:
    settings = {**_FIXED, "widths": 0.5, "kappa_stall": 4.0}
    opt = Optimizer([(0.0, 1.0)] * 10, seed=0, settings=settings)  # 2^10 cells of one width
    opt.tell([0.1] * 10, 1.0)
    opt.tell([0.9] * 10, 1.0)
    for k in range(40):
        opt.tell([0.5 + 0.001 * k] + [0.5] * 9, 1.0)
    assert opt._stalled() == 40 and not opt._unexplored()
    assert opt.kappa == 1.0


def test_kappa_stops_growing_once_the_model_has_seen_the_whole_box() -> None:
    opt = Optimizer([(0.0, 1.0)], seed=0, settings={**_FIXED, "kappa_stall": 4.0})
    opt.tell([0.0], 0.0)
    opt.tell([1.0], 0.0)
    for x in np.linspace(0.0, 1.0, 41):  # every 0.025: σ ≤ 0.5 σa everywhere
        opt.tell([x], 0.0)
    for _ in range(20):
        opt.tell([0.5], 1.0)
    assert opt._stalled() >= 19 and not opt._unexplored()  # the first 1.0 was progress
    assert opt.kappa == 1.0


def test_kappa_stall_must_be_a_non_negative_number() -> None:
    for bad in (-1.0, math.inf, "1", True):
        with pytest.raises(ValueError, match="kappa_stall"):
            Optimizer([(0.0, 1.0)], settings={"kappa_stall": bad})


# The clock alone: fixed hyperparameters and no stall-driven growth of κ.
_CLOCK = {
    "amplitude": 1.0,
    "noise": 0.05,
    "widths": 0.1,
    "standardize": False,
    "n_initial": 2,
    "kappa_stall": 0.0,
}


def test_the_stagnation_clock_resets_on_progress_and_runs_on_a_plateau() -> None:
    g = 2.0
    opt = Optimizer([(0.0, 1.0)], seed=0, settings={**_CLOCK, "kappa_clock": "stagnation"})
    for x in (0.1, 0.9):  # the initial design: never progress, and the clock starts after it
        opt.tell([x], 0.0)
    assert opt._stagnation() == 0 and opt.kappa == 1.0
    # Each trial a step up a slope, far above the noise σs: progress every time, κ stays 1.
    for k in range(6):
        opt.tell([0.2 + 0.1 * k], 0.2 * (k + 1))
        assert opt._stagnation() == 0 and opt.kappa == 1.0
    # A plateau: the rewards stay at the best (within σs), the clock counts every trial and κ
    # grows as the trials clock restarted at the last progress, κ √(1 + g log(max(1, S / n0))).
    for k in range(1, 11):
        opt.tell([0.7 + 0.001 * k], 1.2 + 0.01 * (-1) ** k)
        assert opt._stagnation() == k
        expected = math.sqrt(1.0 + g * math.log(max(1.0, k / 2)))
        assert opt.kappa == pytest.approx(expected, rel=1e-12)
    assert opt.kappa > 2.0
    # A trial well above the best mean: progress again, the clock back at 0 and κ at 1.
    opt.tell([1.0], 2.0)
    assert opt._stagnation() == 0 and opt.kappa == 1.0
    opt.tell([0.99], 1.9)  # not above the new best: one trial of stagnation
    assert opt._stagnation() == 1


def test_the_stagnation_clock_takes_no_lucky_draw_for_progress() -> None:
    # A second trial at the best point drawing 1.5σs above the first moves the posterior mean
    # there by less than σs: no progress.
    opt = Optimizer([(0.0, 1.0)], seed=0, settings={**_CLOCK, "kappa_clock": "stagnation"})
    for x, r in [(0.1, 0.0), (0.9, 0.0), (0.5, 1.0), (0.5, 1.0 + 1.5 * 0.05)]:
        opt.tell([x], r)
    assert opt._stagnation() == 1
    # The same draws told as rewards alone would have been progress: the raw best rose by more
    # than σs.
    assert opt._r[3] > opt._r[2] + 0.05


def test_without_progress_the_stagnation_clock_counts_from_the_design() -> None:
    # The best reward is in the design and never beaten: S = N - n0, and κ is the trials clock's
    # with the design's trials taken off, κ √(1 + g log(max(1, (N - n0) / n0))).
    opt = Optimizer([(0.0, 1.0)] * 2, seed=0, settings={**_CLOCK, "kappa_clock": "stagnation"})
    for k in range(30):
        n = opt.n_told
        assert opt._stagnation() == max(0, n - 2)
        expected = math.sqrt(1.0 + 2.0 * math.log(max(1.0, (n - 2) / 2)))
        assert opt.kappa == pytest.approx(expected, rel=1e-12)
        opt.tell([k / 30, 0.5], 1.0 if k == 0 else 0.0)


def test_the_default_clock_is_the_trials_clock_bit_for_bit() -> None:
    # Setting kappa_clock to its default changes nothing: the same points, bit for bit, on a
    # noisy run of the defaults.
    def run(settings: dict | None) -> np.ndarray:
        opt = Optimizer([(0.0, 1.0), (0.0, 1.0)], seed=5, settings=settings)
        noise = np.random.default_rng(1)
        points = []
        for _ in range(18):
            x = opt.ask()
            opt.tell(x, _slope(x) - 3.0 * float(np.sum((x - 0.3) ** 2)) + 0.05 * noise.normal())
            points.append(x)
        return np.array(points)

    assert Optimizer([(0.0, 1.0)]).settings.kappa_clock == "trials"
    default = run(None)
    assert np.array_equal(default, run({"kappa_clock": "trials"}))
    assert not np.array_equal(default, run({"kappa_clock": "stagnation"}))


def test_kappa_clock_must_be_a_known_clock() -> None:
    for bad in ("stall", "", 1, None):
        with pytest.raises(ValueError, match="kappa_clock"):
            Optimizer([(0.0, 1.0)], settings={"kappa_clock": bad})
