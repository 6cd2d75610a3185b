"""The matplotlib images of the dashboard: parallel coordinates and the contour."""

from __future__ import annotations

import numpy as np

from dashboard import plots, views
from tests.dashboard.test_views import MIXED, _predictions, _study, _trial


def _trials(rewards):
    rng = np.random.default_rng(0)
    return [
        _trial(i, reward=r, number=i,
               params={"kp": float(10 ** rng.uniform(-1, 2)), "b": float(rng.uniform(-1, 1)),
                       "mode": ["slow", "fast"][i % 2], "n": int(rng.integers(1, 5))})
        for i, r in enumerate(rewards)
    ]  # fmt: skip


def test_axis_ticks_are_in_the_users_units():
    kp, b, mode, n = (views.axis_of(p) for p in _study(MIXED).parameters)
    ticks, labels = plots.axis_ticks(kp)
    assert labels == ["0.1", "1", "10", "100"]  # powers of ten on a log axis
    np.testing.assert_allclose(ticks, [0, 1 / 3, 2 / 3, 1])
    assert plots.axis_ticks(b)[1] == ["-1", "-0.5", "0", "0.5", "1"]
    assert plots.axis_ticks(mode)[1] == ["slow", "fast"]
    assert plots.axis_ticks(n)[1] == ["1", "2", "3", "4"]  # an integer: whole numbers


def test_the_parallel_plot_colours_negative_returns_on_their_own_range():
    view = views.parallel_coordinates(_study(MIXED), _trials(np.linspace(-250.0, -3.5, 40)))
    image = plots.parallel_image(view)
    assert image.dtype == np.uint8 and image.ndim == 3 and image.shape[2] == 3
    # The lines span viridis (dark purple to yellow), not one colour for every negative reward.
    yellow = (image[..., 0] > 180) & (image[..., 1] > 180) & (image[..., 2] < 100)
    purple = (image[..., 0] < 90) & (image[..., 1] < 40) & (image[..., 2] > 60)
    assert yellow.sum() > 100 and purple.sum() > 100
    blank = plots.parallel_image(views.parallel_coordinates(_study(MIXED), []))
    assert blank.shape[2] == 3


def test_the_contour_image_draws_both_panels():
    xs, ys, points = views.contour_points(_study(MIXED), "kp", "b", size=8)
    predictions = _predictions(
        [{"mean": p["b"], "std": 0.1, "merit": p["b"] + 0.2} for p in points]
    )
    view = views.contour(_study(MIXED), xs, ys, "kp", "b", predictions, _trials([0.1, 0.2]))
    image = plots.contour_image(view)
    assert image.shape[1] == 768 and image.shape[2] == 3
    assert len(np.unique(image.reshape(-1, 3), axis=0)) > 50  # filled contours, not blank


def test_a_choice_parameter_is_a_contour_axis_of_one_cell_per_category():
    study = _study(MIXED)
    assert views.contour_names(study) == ["kp", "b", "n", "mode"]  # numeric first, then choices
    xs, ys, points = views.contour_points(study, "mode", "b", size=8)
    np.testing.assert_array_equal(xs, [0.0, 1.0])  # the categories' places
    assert [p["mode"] for p in points[:2]] == ["slow", "fast"] and len(points) == 2 * len(ys)
    predictions = _predictions(
        [
            {"mean": p["b"] + (p["mode"] == "fast"), "std": 0.1, "merit": p["b"] + 0.2}
            for p in points
        ]
    )
    trials = _trials([0.1, 0.2, 0.3])
    view = views.contour(study, xs, ys, "mode", "b", predictions, trials)
    assert view.x_axis.scale == "choice" and view.mean.shape == (len(ys), 2)
    assert set(view.tried[:, 0]) <= {0.0, 1.0}  # the trials at their category's index
    image = plots.contour_image(view)
    assert image.shape[1] == 768 and image.shape[2] == 3
    # Two columns of cells whose μ differs by 1: the left and right halves of the μ panel differ.
    assert len(np.unique(image.reshape(-1, 3), axis=0)) > 20
