"""The defaults: prior mean at the worst told reward, capped fitted widths, start merging."""

from __future__ import annotations

import numpy as np
import pytest

from app.optimizer import PRESETS, Optimizer, Settings


def _told(settings: dict[str, object]) -> tuple[Optimizer, np.ndarray]:
    rng = np.random.default_rng(0)
    opt = Optimizer([(0.0, 1.0)] * 2, seed=0, settings=settings)
    rewards = []
    for x in rng.random((12, 2)) * 0.3:  # data in one corner of the box
        r = float(5.0 + np.sin(6 * x[0]) + x[1])
        opt.tell(x, r)
        rewards.append(r)
    return opt, np.array(rewards)


@pytest.mark.parametrize(("prior", "expected"), [("worst", np.min), ("mean", np.mean)])
def test_far_from_the_data_the_mean_returns_to_the_prior_mean(prior, expected) -> None:  # type: ignore[no-untyped-def]
    # Unwarped: σa in reward units is one number (a warp scales it differently everywhere).
    opt, rewards = _told({"prior_mean": prior, "widths": 0.05, "warping": "none"})
    far = opt.predict([[1.0, 1.0]])
    assert far.mean[0] == pytest.approx(expected(rewards), rel=1e-9)
    h = opt.hyperparameters
    assert h["merit_at_infinity"] == pytest.approx(expected(rewards) + h["kappa"] * h["amplitude"])
    assert far.merit[0] == pytest.approx(h["merit_at_infinity"], rel=1e-9)


def test_the_default_prior_mean_is_the_worst_told_reward() -> None:
    assert Settings().prior_mean == "worst"
    opt, rewards = _told({"widths": 0.05})
    far = opt.predict([[1.0, 1.0]])
    assert far.mean[0] == pytest.approx(np.min(rewards), rel=1e-9)
    assert far.merit[0] == pytest.approx(opt.hyperparameters["merit_at_infinity"], rel=1e-9)


def test_a_warped_gp_returns_to_the_worst_told_reward_far_from_the_data() -> None:
    rng = np.random.default_rng(0)
    opt = Optimizer([(0.0, 1.0)] * 2, seed=0, settings={"widths": 0.05})
    rewards = []
    for x in rng.random((16, 2)) * 0.3:
        r = -float(np.exp(8.0 * np.sum(x)))  # a cost of long tail: the warp is chosen
        opt.tell(x, r)
        rewards.append(r)
    opt.suggest()
    assert opt._model().hyper.warped
    far = opt.predict([[1.0, 1.0]])
    assert far.mean[0] == pytest.approx(np.min(rewards), rel=1e-9)
    assert far.merit[0] == pytest.approx(opt.hyperparameters["merit_at_infinity"], rel=1e-9)
    assert far.merit[0] > far.mean[0]


def test_fitted_widths_stop_at_max_width() -> None:
    # The reward ignores x1 and x2: the likelihood wants their widths unbounded. It has no
    # noise, so the fit is made under the flat noise prior, whose own cap is taken out here
    # (noiseless_max_width null) but for the last line.
    rng = np.random.default_rng(1)
    points = rng.random((30, 3))

    def fitted(max_width: float | None, **more: object) -> np.ndarray:
        settings: dict[str, object] = {"noiseless_max_width": None, **more}
        if max_width is not None:
            settings["max_width"] = max_width
        opt = Optimizer([(0.0, 1.0)] * 3, seed=1, settings=settings)
        for x in points:
            opt.tell(x, float(np.sin(4 * x[0])))
        return np.array(opt.hyperparameters["widths"])

    default = fitted(None)
    cap = np.sqrt(3 / 6)  # min(1, √(d/6)) in 3-D: the RMS distance of two points of the box
    assert np.all(default <= cap + 1e-12)
    assert np.all(default[1:] >= cap - 0.01)  # the irrelevant dimensions sit at the cap
    assert np.all(fitted(0.5)[1:] == pytest.approx(0.5))
    assert np.all(fitted(20.0)[1:] > 1.5)  # the paper presets' bound lets them run on
    exact = fitted(None, noiseless_max_width=1.0)  # the default: one box length when exact
    assert np.all(exact <= 1.0 + 1e-12) and np.all(exact[1:] > cap + 0.05)


def test_the_paper_presets_keep_their_wide_width_bound() -> None:
    assert PRESETS["pd"].max_width == 20.0
    assert PRESETS["grasp"].max_width == 20.0
    assert PRESETS["default"].max_width is None  # min(1, √(d/6)), below


@pytest.mark.parametrize("dim", [1, 2, 4, 6, 8, 10])
def test_the_default_width_cap_is_the_rms_distance_of_two_points_up_to_one_box_length(
    dim: int,
) -> None:
    # E‖x - y‖² = d/6 for x, y uniform in the unit box: checked on samples, then the cap.
    rng = np.random.default_rng(dim)
    x, y = rng.random((2, 200_000, dim))
    rms = float(np.sqrt(np.mean(np.sum((x - y) ** 2, axis=1))))
    assert rms == pytest.approx(np.sqrt(dim / 6), rel=0.01)
    opt = Optimizer([(0.0, 10.0)] * dim, seed=0)
    assert opt.max_width == pytest.approx(min(1.0, np.sqrt(dim / 6)), rel=1e-12)
    assert Optimizer([(0.0, 1.0)] * dim, settings={"max_width": 0.3}).max_width == 0.3
    assert Optimizer([(0.0, 1.0)] * dim, settings={"preset": "pd"}).max_width == 20.0


def test_every_start_climbs_to_its_end_only_in_the_paper_presets() -> None:
    assert Settings().merge_radius == 0.01
    for name in ("paper-1d", "pd", "grasp"):
        assert PRESETS[name].merge_radius == 0.0


@pytest.mark.parametrize(
    ("settings", "message"),
    [
        ({"prior_mean": "best"}, "prior_mean"),
        ({"prior_mean": None}, "prior_mean"),
        ({"max_width": 0.01}, "max_width"),
        ({"max_width": float("nan")}, "max_width"),
        ({"merge_radius": -0.1}, "merge_radius"),
        ({"merge_radius": "near"}, "merge_radius"),
        ({"min_noise": 0.0}, "min_noise"),
        ({"min_noise": -1e-5}, "min_noise"),
        ({"min_noise": 1.5}, "min_noise"),
        ({"min_noise": float("inf")}, "min_noise"),
        ({"noise_prior": "flat"}, "'noise_prior' must be one of"),
        ({"noise_prior": None}, "'noise_prior' must be one of"),
        ({"noiseless_max_width": 0.01}, "noiseless_max_width"),
        ({"noiseless_max_width": float("inf")}, "noiseless_max_width"),
        ({"noiseless_max_width": "long"}, "noiseless_max_width"),
        ({"no_repeats": "yes"}, "'no_repeats' must be true or false"),
        ({"no_pending_repeats": 1}, "'no_pending_repeats' must be true or false"),
        ({"no_pending_repeats": None}, "'no_pending_repeats' must be true or false"),
    ],
)
def test_bad_prior_mean_or_max_width_raise_a_clear_value_error(
    settings: dict[str, object], message: str
) -> None:
    with pytest.raises(ValueError, match=message):
        Settings.from_dict(settings)


def test_pending_points_are_avoided_by_default_and_not_in_the_paper_presets() -> None:
    assert Settings().no_pending_repeats is True
    for name in ("paper-1d", "pd", "grasp", "quick"):
        assert PRESETS[name].no_pending_repeats is False


def test_the_noise_prior_is_chosen_by_default_and_fixed_in_the_paper_presets() -> None:
    assert Settings().noise_prior == "adaptive"
    for name in ("paper-1d", "pd", "grasp", "quick"):
        assert PRESETS[name].noise_prior == "lognormal"


def _bowl_best(settings: dict[str, object]) -> tuple[float, list[float], list[str]]:
    """Runs 40 trials on a noise-free bowl in 2-D and gives the best cost, and the fitted σs
    and noise prior after each of trials 11-40 (the refinement)."""
    opt = Optimizer([(-5.0, 5.0)] * 2, seed=11, settings=settings)
    centre = np.array([1.3, -2.2])
    best = np.inf
    noise: list[float] = []
    priors: list[str] = []
    for k in range(40):
        x = np.asarray(opt.ask())
        cost = float(np.sum((x - centre) ** 2))
        opt.tell(x, -cost)
        best = min(best, cost)
        if k >= 10:
            noise.append(float(opt.hyperparameters["noise"]))
            priors.append(str(opt.hyperparameters["noise_prior"]))
    return best, noise, priors


def test_a_noise_free_bowl_is_refined_far_below_what_the_lognormal_noise_prior_allows() -> None:
    """Under the log-normal prior σs stays near an eighth of the rewards' spread, so the search
    cannot tell its best trials apart below that; "adaptive" fits the bowl as noise-free while
    it refines. (On some CPUs the refit at trial 35 goes back to the log-normal fit, a knife-edge
    of the evidence the fourth rule does not catch there: hence the refinement's median, not the
    last fit.)"""
    best_adaptive, noise_adaptive, priors = _bowl_best({})
    best_lognormal, noise_lognormal, _ = _bowl_best({"noise_prior": "lognormal"})
    assert priors.count("flat") >= 0.75 * len(priors), priors
    assert np.median(noise_adaptive) < 0.1 * np.median(noise_lognormal)
    assert best_adaptive < 1e-5 < best_lognormal


def _valley_widths(settings: dict[str, object]) -> np.ndarray:
    """Runs 30 trials on a noise-free cost along a long valley in 2-D (nearly flat along x0)
    and gives the widths of the fit in use, in box lengths."""
    opt = Optimizer([(0.0, 1.0)] * 2, seed=3, settings=settings)
    for _ in range(30):
        x = np.asarray(opt.ask())
        opt.tell(x, -(0.3 * x[0] + 8.0 * (x[1] - 0.3 - 0.1 * x[0]) ** 2))
    assert opt.hyperparameters["noise_prior"] == "flat"
    return np.asarray(opt.hyperparameters["widths"])


@pytest.mark.parametrize("noise_model", ["homoscedastic", "heteroscedastic"])
def test_a_noise_free_fit_takes_the_long_width_its_rewards_show(noise_model: str) -> None:
    """2-D caps widths at 0.58 box lengths; exact rewards may show one up to a box length
    (setting noiseless_max_width), and null keeps them at the cap."""
    assert Optimizer([(0.0, 1.0)] * 2).max_width == pytest.approx(0.5774, abs=1e-4)
    longer = _valley_widths({"noise_model": noise_model})
    capped = _valley_widths({"noise_model": noise_model, "noiseless_max_width": None})
    assert 0.6 < longer[0] <= 1.0
    assert np.all(capped <= 0.5774 + 1e-9)
