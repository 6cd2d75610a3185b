"""Parameter types (log, int, choices), minimisation, failures and the recommendation: the
space's transform by round trips, the optimizer by finding the optimum with each type."""

from __future__ import annotations

import math

import numpy as np
import pytest

from app.optimizer import Optimizer, ParameterSpace

MIXED = [
    {"name": "kp", "low": 1.0, "high": 1e4, "log": True},
    {"name": "n", "low": 1, "high": 8, "type": "int"},
    {"name": "finger", "choices": ["a", "b", "c"]},
    {"name": "steps", "low": 2, "high": 512, "type": "int", "log": True},
    {"name": "x", "low": -1.0, "high": 1.0},
]


def _valid_points(rng: np.random.Generator, n: int) -> np.ndarray:
    kp = np.exp(rng.uniform(0.0, math.log(1e4), n))
    return np.column_stack(
        [
            kp,
            rng.integers(1, 9, n),
            rng.integers(0, 3, n),
            np.rint(np.exp(rng.uniform(math.log(2), math.log(512), n))),
            rng.uniform(-1.0, 1.0, n),
        ]
    )


def test_points_go_to_the_unit_box_and_back_unchanged() -> None:
    space = ParameterSpace(parameters=MIXED)
    assert space.dim == 5 and space.unit_dim == 7 and not space.plain
    X = _valid_points(np.random.default_rng(0), 200)
    U = space.validate(X)
    assert U.shape == (200, 7) and np.all((U >= 0.0) & (U <= 1.0))
    np.testing.assert_allclose(space.from_unit(U), X, rtol=1e-12, atol=1e-12)
    np.testing.assert_array_equal(space.snap(U), U)  # runnable points stay where they are
    assert np.all(U[:, 2:5].sum(axis=1) == 1.0)  # a choice is one-hot


def test_snap_rounds_relaxed_points_to_runnable_ones() -> None:
    space = ParameterSpace(parameters=MIXED)
    U = np.random.default_rng(1).random((300, 7))
    X = space.from_unit(space.snap(U))
    assert np.all(X[:, 1] == np.rint(X[:, 1])) and np.all((X[:, 1] >= 1) & (X[:, 1] <= 8))
    assert np.all(X[:, 3] == np.rint(X[:, 3])) and np.all((X[:, 3] >= 2) & (X[:, 3] <= 512))
    np.testing.assert_array_equal(X[:, 2], np.argmax(U[:, 2:5], axis=1))
    np.testing.assert_array_equal(space.snap(space.snap(U)), space.snap(U))
    # A log scale: the coordinate is linear in log kp.
    u = space.validate([[100.0, 1, 0, 2, 0.0]])[0, 0]
    assert u == pytest.approx(0.5, abs=1e-12)
    assert space.decode([100.0, 3, 1, 64, 0.25]) == {
        "kp": 100.0,
        "n": 3,
        "finger": "b",
        "steps": 64,
        "x": 0.25,
    }


def test_a_plain_space_maps_linearly_and_snap_is_the_identity() -> None:
    space = ParameterSpace([(0.0, 2.0), (-1.0, 1.0)])
    assert space.plain and space.unit_dim == 2
    U = np.random.default_rng(2).random((10, 2))
    assert space.snap(U) is U
    np.testing.assert_allclose(space.validate(space.from_unit(U)), U, atol=1e-15)


@pytest.mark.parametrize(
    ("spec", "message"),
    [
        ({"name": "kp", "low": 0.0, "high": 10.0, "log": True}, "log scale"),
        ({"name": "n", "low": 1.5, "high": 8, "type": "int"}, "integers"),
        ({"name": "f", "choices": ["a"]}, "at least two"),
        ({"name": "f", "choices": ["a", "a"]}, "repeated"),
        ({"name": "f", "choices": ["a", "b"], "low": 0}, "no low"),
        ({"name": "f", "choices": "ab"}, "list of choices"),
        ({"name": "x", "low": 0, "high": 1, "type": "complex"}, "type"),
        ({"name": "x", "low": 0, "high": 1, "scale": "log"}, "unknown key"),
        ({"name": "x", "low": 1, "high": 1}, "low >= high"),
        ({"name": "x", "low": 0, "high": math.inf}, "finite"),
    ],
)
def test_bad_parameters_are_refused_with_a_sentence_naming_them(spec: dict, message: str) -> None:
    with pytest.raises(ValueError, match=message):
        ParameterSpace(parameters=[spec])


def test_points_that_a_parameter_cannot_take_are_refused() -> None:
    space = ParameterSpace(parameters=MIXED)
    with pytest.raises(ValueError, match="'n' takes an integer"):
        space.validate([100.0, 2.5, 0, 2, 0.0])
    with pytest.raises(ValueError, match="'finger' takes an index"):
        space.validate([100.0, 2, 0.5, 2, 0.0])
    with pytest.raises(ValueError, match="outside the bounds"):
        space.validate([100.0, 2, 3, 2, 0.0])
    with pytest.raises(ValueError, match="names must be unique"):
        ParameterSpace(parameters=[{"name": "a", "low": 0, "high": 1}] * 2)


def _run(opt: Optimizer, f, trials: int) -> tuple[np.ndarray, np.ndarray]:
    X, y = [], []
    for _ in range(trials):
        x = opt.ask()
        X.append(x)
        y.append(f(x))
        opt.tell(x, y[-1])
    return np.array(X), np.array(y)


def test_the_optimizer_finds_an_optimum_given_on_a_log_scale() -> None:
    opt = Optimizer(parameters=[{"name": "kp", "low": 1.0, "high": 1e4, "log": True}], seed=0)
    X, y = _run(opt, lambda x: -((math.log10(x[0]) - 2.5) ** 2), 20)
    assert abs(math.log10(X[np.argmax(y), 0]) - 2.5) < 0.05


def test_integers_are_suggested_as_integers_and_the_best_is_found() -> None:
    params = [
        {"name": "n", "low": 1, "high": 20, "type": "int"},
        {"name": "x", "low": 0, "high": 1},
    ]
    opt = Optimizer(parameters=params, seed=1)
    X, y = _run(opt, lambda x: -((x[0] - 13) ** 2) / 50 - (x[1] - 0.4) ** 2, 30)
    assert np.all(X[:, 0] == np.rint(X[:, 0]))
    assert X[np.argmax(y), 0] == 13 and abs(X[np.argmax(y), 1] - 0.4) < 0.05


def test_a_choice_is_learnt_with_its_own_kernel_and_the_best_one_found() -> None:
    value = {0: 0.0, 1: 1.0, 2: 0.3}
    params = [{"name": "finger", "choices": ["a", "b", "c"]}, {"name": "x", "low": 0, "high": 1}]
    opt = Optimizer(parameters=params, seed=2)
    X, y = _run(opt, lambda x: value[int(x[0])] - (x[1] - 0.3) ** 2, 25)
    assert set(np.unique(X[:, 0])) <= {0.0, 1.0, 2.0}
    best = X[np.argmax(y)]
    assert best[0] == 1.0 and abs(best[1] - 0.3) < 0.05
    assert opt.space.decode(best)["finger"] == "b"


def test_an_integer_point_is_never_handed_out_twice_while_it_is_pending() -> None:
    opt = Optimizer(parameters=[{"name": "n", "low": 0, "high": 9, "type": "int"}], seed=3)
    for x in opt._initial:
        opt.tell(opt.space.from_unit(x[None, :])[0], 0.0)
    asked = [float(opt.ask()[0]) for _ in range(6)]
    assert len(set(asked)) == 6
    batch = [float(s.x[0]) for s in opt.suggest_batch(4)]
    assert len(set(batch) | set(asked)) == 10


@pytest.mark.parametrize(
    "parameters",
    [
        [{"name": "a", "low": 0, "high": 1}, {"name": "b", "low": 0, "high": 1}],
        [{"name": "n", "low": 0, "high": 30, "type": "int"}, {"name": "f", "choices": [1, 2]}],
    ],
)
def test_a_study_whose_every_episode_fails_gets_new_points(parameters: list) -> None:
    opt = Optimizer(parameters=parameters, seed=4)
    seen = []
    for _ in range(20):
        x = opt.ask()
        assert not any(np.array_equal(x, s) for s in seen), f"{x} asked again after failing"
        seen.append(x)
        opt.fail(x)
    assert opt.n_failed == 20 and opt.n_told == 20


def test_a_failure_counts_as_the_worst_reward_told() -> None:
    opt = Optimizer([(0.0, 1.0)], seed=0, settings={"n_initial": 0})
    opt.tell([0.2], 0.5)
    opt.fail([0.6])
    opt.tell([0.9], 0.1)
    np.testing.assert_array_equal(opt._r, [0.5, 0.1, 0.1])  # the worst follows later tells
    with pytest.raises(ValueError, match="nothing to recommend"):
        Optimizer([(0.0, 1.0)]).recommend()


def test_minimisation_finds_the_minimum_and_shows_values_in_the_users_units() -> None:
    def cost(x: np.ndarray) -> float:
        return 3.0 + (x[0] - 0.3) ** 2 + (x[1] + 0.5) ** 2

    opt = Optimizer([(0.0, 1.0), (-1.0, 1.0)], seed=5, direction="minimize")
    X, y = _run(opt, cost, 30)
    best = X[np.argmin(y)]
    assert abs(best[0] - 0.3) < 0.05 and abs(best[1] + 0.5) < 0.05
    s = opt.suggest()
    assert 2.9 < s.mean < 4.0 and s.merit <= s.mean  # the lower bound μ - κσ
    post = opt.predict([[0.3, -0.5], [1.0, 1.0]])
    assert post.mean[0] == pytest.approx(3.0, abs=0.05) and post.mean[1] > 4.0
    np.testing.assert_allclose(post.merit, post.mean - opt.kappa * post.std)
    rec = opt.recommend()
    assert rec.told == pytest.approx(cost(rec.x)) and rec.mean == pytest.approx(3.0, abs=0.05)
    with pytest.raises(ValueError, match="direction"):
        Optimizer([(0.0, 1.0)], direction="down")


def test_the_recommendation_is_the_told_point_of_the_best_mean_not_the_luckiest_trial() -> None:
    rng = np.random.default_rng(6)
    opt = Optimizer([(0.0, 1.0)], seed=6, settings={"n_initial": 0})
    for x in np.linspace(0.0, 1.0, 21):
        for _ in range(3):
            opt.tell([x], float(np.exp(-((x - 0.5) ** 2) / 0.02) + rng.normal(0.0, 0.2)))
    opt.tell([0.05], 5.0)  # one lucky draw far from the optimum
    rec = opt.recommend()
    assert abs(rec.x[0] - 0.5) <= 0.05
    mean = opt.predict(opt._U).mean
    assert rec.mean == pytest.approx(float(np.max(mean)))
