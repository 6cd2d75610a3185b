"""The data → view transforms of the dashboard, from the client's models built from JSON-shaped
dicts."""

from __future__ import annotations

import csv
import io
import math

import numpy as np
import pytest

from app.client.models import Counts, Prediction, Recommendation, Study, Trial
from dashboard import views


def _trial(id_, state="complete", reward=None, **extra):
    """A trial numbered as its id unless told otherwise."""
    number = extra.pop("number", id_)
    params = extra.pop("params", {})
    return Trial.model_validate(
        {"id": id_, "number": number, "state": state, "reward": reward, "params": params, **extra}
    )


def _study(data, **changes):
    """The study of these JSON fields (a name if they give none), with `changes` over them."""
    return Study.model_validate({"name": "s", **data, **changes})


def _predictions(rows):
    return [Prediction.model_validate(row) for row in rows]


STUDY = {
    "name": "s",
    "parameters": [{"name": "a", "low": 0.0, "high": 2.0}, {"name": "b", "low": -1.0, "high": 1.0}],
    "metadata": {"task": "pd"},
    "best": {"id": 13, "number": 3, "state": "complete", "reward": 0.9,
             "params": {"a": 1.5, "b": -0.25}},
    "model": {"amplitude": 0.7, "noise": 0.1, "kappa": 1.0, "max_step": 0.5,
              "widths": {"a": 0.2, "b": 0.3}, "merit_at_infinity": 0.7},
}  # fmt: skip


def test_return_series_is_complete_trials_in_id_order_with_running_best():
    trials = [
        _trial(10, reward=0.5, number=0),
        _trial(12, state="pending", number=1),
        _trial(11, reward=0.2, number=2),
        _trial(13, reward=0.9, number=3),
        _trial(14, state="failed", number=4),
        _trial(15, reward=0.1, number=5),
    ]
    series = views.return_series(_study(STUDY), trials)
    # At each complete trial's number in the study (not its id).
    np.testing.assert_array_equal(series.trial, [0, 2, 3, 5])
    cost = views.return_series(_study(STUDY, direction="minimize"), trials)
    np.testing.assert_array_equal(cost.best_so_far, [0.5, 0.2, 0.2, 0.1])
    np.testing.assert_array_equal(series.reward, [0.5, 0.2, 0.9, 0.1])
    np.testing.assert_array_equal(series.best_so_far, [0.5, 0.5, 0.9, 0.9])
    np.testing.assert_array_equal(series.merit_at_infinity, [0.7] * 4)
    assert [len(a) for a in series.as_data()] == [4, 4, 4, 4]


def test_merit_at_infinity_falls_back_to_kappa_times_amplitude():
    assert views.merit_at_infinity(_study({"model": {"amplitude": 0.5, "kappa": 2.0}})) == 1.0
    assert views.merit_at_infinity(_study({"model": {"amplitude": 0.5}})) == 0.5
    assert math.isnan(views.merit_at_infinity(_study({"model": None})))


def test_empty_study_gives_empty_series():
    study = _study(STUDY, best=None, model=None)
    for data in (
        views.return_series(study, []).as_data(),
        views.shift_series([]).as_data(),
        views.confidence_series([]).as_data(),
    ):
        assert all(len(a) == 0 for a in data)
    assert "none told yet" in views.summary_markdown(study, [])
    assert views.trial_table(study, []).markdown == "No trials yet."


def test_shift_series_skips_trials_without_a_shift():
    trials = [_trial(1, shift=None), _trial(2, shift=1.5), _trial(3, shift=float("nan")),
              _trial(4, state="pending", shift=0.25)]  # fmt: skip
    series = views.shift_series(trials)
    np.testing.assert_array_equal(series.trial, [2, 4])
    np.testing.assert_array_equal(series.value, [1.5, 0.25])
    assert len(series.as_data()) == 2


def test_confidence_series_is_percent_of_chosen_trials_with_the_50_line():
    trials = [
        _trial(1, initial=True, confidence_share=0.9),
        _trial(2, initial=False, confidence_share=0.75),
        _trial(3, initial=False, confidence_share=0.2),
        _trial(4, initial=False, confidence_share=None),
    ]
    series = views.confidence_series(trials)
    np.testing.assert_array_equal(series.trial, [2, 3])
    np.testing.assert_allclose(series.value, [75.0, 20.0])
    assert series.line is not None
    np.testing.assert_array_equal(series.line, [50.0, 50.0])


def test_slice_points_vary_one_parameter_through_the_incumbent():
    points = views.slice_points(_study(STUDY), "b", count=5)
    assert [p["b"] for p in points] == [-1.0, -0.5, 0.0, 0.5, 1.0]
    assert all(p["a"] == 1.5 for p in points)
    with pytest.raises(ValueError, match="no numeric parameter 'c'"):
        views.slice_points(_study(STUDY), "c")


def test_incumbent_is_the_middle_of_the_box_before_any_trial():
    assert views.incumbent(_study(STUDY, best=None)) == {"a": 1.0, "b": 0.0}


def test_merit_slice_merges_grid_and_trials_on_one_sorted_axis():
    points = [{"a": 1.5, "b": v} for v in (-1.0, 0.0, 1.0)]
    predictions = _predictions(
        [
            {"mean": 0.1, "std": 0.3, "merit": 0.4},
            {"mean": 0.5, "std": 0.1, "merit": 0.6},
            {"mean": 0.2, "std": 0.2, "merit": 0.4},
        ]
    )
    trials = [
        _trial(1, reward=0.45, params={"a": 1.0, "b": 0.5}),
        _trial(2, state="pending", params={"a": 1.0, "b": -0.5}),
        _trial(3, reward=0.3, params={"a": 1.0, "b": -0.75}),
    ]
    view = views.merit_slice("b", points, predictions, trials)
    np.testing.assert_array_equal(view.x, [-1.0, -0.75, 0.0, 0.5, 1.0])
    # The curves are interpolated linearly at the trials' values: no holes for uPlot.
    np.testing.assert_allclose(view.mean, [0.1, 0.2, 0.5, 0.35, 0.2])
    np.testing.assert_allclose(view.upper, [0.4, 0.45, 0.6, 0.5, 0.4])
    np.testing.assert_allclose(view.lower, [-0.2, -0.05, 0.4, 0.2, 0.0], atol=1e-12)
    np.testing.assert_allclose(view.merit, [0.4, 0.45, 0.6, 0.5, 0.4])
    nan = math.nan
    np.testing.assert_array_equal(view.trials, [nan, 0.3, nan, 0.45, nan])
    assert len({len(a) for a in view.as_data()}) == 1
    low, high = view.y_range
    assert low == pytest.approx(-0.2 - 0.04) and high == pytest.approx(0.6 + 0.04)


def test_merit_slice_band_shows_the_confidence_and_the_noise_apart():
    points = [{"b": v} for v in (0.0, 1.0)]
    predictions = _predictions(
        [
            {"mean": 0.5, "std": 0.3, "merit": 0.8, "noise": 0.4},  # σ 0.3, σs 0.4: 0.5 in all
            {"mean": 0.5, "std": 0.1, "merit": 0.6},  # a server that reports no noise
        ]
    )
    view = views.merit_slice("b", points, predictions, [])
    np.testing.assert_allclose(view.upper - view.mean, [0.3, 0.1])  # the merit's σ
    np.testing.assert_allclose(view.spread_upper - view.mean, [0.5, 0.1])  # √(σ² + σs²)
    np.testing.assert_allclose(view.mean - view.spread_lower, [0.5, 0.1])
    assert view.y_range[0] < 0.0 < 1.0 < view.y_range[1]


def test_merit_slice_refuses_a_prediction_count_mismatch():
    with pytest.raises(ValueError, match="3 slice points but 2 predictions"):
        views.merit_slice("b", [{"b": 0.0}] * 3, [Prediction(mean=0, std=0, merit=0)] * 2, [])


def test_summary_shows_counts_best_and_hyperparameters():
    trials = [_trial(1, reward=0.2), _trial(2, state="pending"), _trial(3, state="failed"),
              _trial(13, reward=0.9)]  # fmt: skip
    text = views.summary_markdown(_study(STUDY), trials)
    assert "**Trials:** 2 complete · 1 pending · 1 failed · 0 expired" in text
    assert "**Best return:** 0.9 (trial 3)" in text  # its number in the study, not its id
    assert "a = 1.5, b = -0.25" in text
    assert "σa 0.7" in text and "merit at ∞ 0.7" in text
    assert "a 0.2, b 0.3" in text
    assert views.MODEL_TERMS in text  # what each of them means


def test_summary_says_when_the_search_exploits_one_mode_in_the_servers_words():
    note = "the merit far from the data (0.2) is below the best told reward (0.9) and ..."
    study = _study(STUDY, model={**STUDY["model"], "search": "exploiting one mode",
                                 "search_note": note})  # fmt: skip
    assert f"**Search:** exploiting one mode: {note}" in views.summary_markdown(study, [])
    assert "**Search:**" not in views.summary_markdown(_study(STUDY), [])


def test_the_trial_table_filters_sorts_pages_and_exports_what_it_selects():
    trials = [
        _trial(i + 10, reward=None if i % 5 == 4 else i / 100, number=i, merit=0.5, shift=1.0,
               state="pending" if i % 5 == 4 else "complete", params={"a": i / 30, "b": "left"})
        for i in range(30)
    ]  # fmt: skip
    newest = views.trial_table(_study(STUDY), trials, page_size=10)
    assert (newest.shown, newest.pages, newest.page) == (30, 3, 1)
    lines = newest.markdown.splitlines()
    assert lines[0] == "| # | state | return | a | b | μ | σ | merit | shift |"
    assert len(lines) == 2 + 10 and lines[2].startswith("| 29 | pending | – | 0.967 | left |")
    assert views.trial_table(_study(STUDY), trials, page=9, page_size=10).page == 3  # clamped
    best = views.trial_table(_study(STUDY), trials, "complete", "best first", page_size=10)
    assert best.shown == 24 and best.markdown.splitlines()[2].startswith("| 28 | complete | 0.28")
    cost = views.trial_table(_study(STUDY, direction="minimize"), trials, "complete", "best first")
    assert cost.markdown.splitlines()[2].startswith("| 0 | complete | 0 |")
    rows = list(csv.reader(io.StringIO(best.csv)))
    assert rows[0] == ["number", "state", "reward", "a", "b", "mean", "std", "merit", "shift"]
    assert len(rows) == 1 + 24 and rows[1][:5] == ["28", "complete", "0.28", str(28 / 30), "left"]
    assert views.trial_table(_study(STUDY), trials, "failed").markdown == "No failed trials."
    with pytest.raises(ValueError, match="state must be one of"):
        views.trial_table(_study(STUDY), trials, "done")


def test_best_trial_and_counts_come_from_the_trials():
    trials = [_trial(1, reward=0.7), _trial(2, state="pending"), _trial(3, reward=0.7),
              _trial(4, state="failed"), _trial(5, reward=0.2)]  # fmt: skip
    best = views.best_trial(trials)
    assert best is not None and best.id == 1  # the earliest of the tied
    study = views.with_trials(_study(STUDY, best=None), trials)
    assert study.best is not None and study.best.id == 1
    assert study.counts == Counts(pending=1, complete=3, failed=1, expired=0)
    assert study.model == _study(STUDY).model
    assert views.best_trial([_trial(1, state="pending")]) is None


def test_typed_parameters_slice_on_their_own_scale_and_choices_are_no_axis() -> None:
    study = _study(
        {
            "name": "t",
            "parameters": [
                {"name": "kp", "low": 1.0, "high": 1e4, "log": True, "type": "float"},
                {"name": "n", "low": 1, "high": 8, "type": "int"},
                {"name": "finger", "choices": ["a", "b"], "type": "choice"},
            ],
            "best": None,
        }
    )
    assert views.parameter_names(study) == ["kp", "n"]
    # No trial yet: the geometric middle, a whole number, the first choice.
    assert views.incumbent(study) == {"kp": 100.0, "n": 4, "finger": "a"}
    kp = [p["kp"] for p in views.slice_points(study, "kp", count=5)]
    assert np.allclose(kp, [1.0, 10.0, 100.0, 1000.0, 1e4])
    n = [p["n"] for p in views.slice_points(study, "n", count=61)]
    assert n == list(range(1, 9)) and all(isinstance(v, int) for v in n)
    with pytest.raises(ValueError, match="no numeric parameter 'finger'"):
        views.slice_points(study, "finger")


def test_summary_shows_the_recommendation_and_choices_as_they_are():
    best = {"id": 7, "number": 2, "state": "complete", "reward": 0.9,
            "params": {"a": 1.5, "b": "left"}}  # fmt: skip
    deploy = Recommendation(params={"a": 1.0, "b": "right"}, mean=0.8, std=0.05, reward=0.7,
                            trial_id=5)  # fmt: skip
    text = views.summary_markdown(_study(STUDY, best=best), [], deploy)
    assert "at a = 1.5, b = left" in text
    assert "**To deploy:** μ 0.8 ± 0.05" in text and "at a = 1, b = right" in text


def test_the_best_trial_of_a_cost_is_the_lowest():
    trials = [_trial(1, reward=0.2), _trial(2, reward=0.9), _trial(3, reward=0.5)]
    cheapest = views.with_trials(_study(STUDY, direction="minimize"), trials).best
    assert cheapest is not None and cheapest.id == 1
    best = views.with_trials(_study(STUDY), trials).best
    assert best is not None and best.id == 2


def test_importance_is_the_normalised_inverse_width_with_what_it_means():
    study = _study({"model": {"widths": {"kp": 0.1, "kd": 0.4}, "fitted_trials": 12}})
    rows = views.parameter_importance(study)
    assert [r[0] for r in rows] == ["kp", "kd"]
    assert [r[2] for r in rows] == pytest.approx([0.8, 0.2])
    text = views.importance_markdown(study, "WHAT IT MEANS")
    assert text.startswith("WHAT IT MEANS") and "| kp | 0.1 | 80.0 % |" in text
    assert "fitted by marginal likelihood on the first 12" in text
    fixed = views.importance_markdown(_study({"model": {"widths": {"a": 0.2, "b": 0.2}}}), "")
    assert "50.0 %" in fixed and "set in the study's settings" in fixed
    assert "Nothing yet" in views.importance_markdown(_study({"model": None}), "")
    assert views.parameter_importance(_study({"model": {"widths": {}}})) == []


MIXED = {
    "name": "m",
    "parameters": [
        {"name": "kp", "low": 0.1, "high": 100.0, "log": True},
        {"name": "b", "low": -1.0, "high": 1.0},
        {"name": "mode", "choices": ["slow", "fast"]},
        {"name": "n", "type": "int", "low": 1, "high": 4},
    ],
    "best": {"id": 2, "number": 1, "state": "complete", "reward": -1.0,
             "params": {"kp": 10.0, "b": 0.5, "mode": "fast", "n": 3}},
    "model": {"widths": {"kp": 0.2, "b": 0.4, "mode": 0.1, "n": 0.8}},
}  # fmt: skip


def test_parallel_coordinates_keep_the_users_units_and_only_complete_trials():
    trials = [
        _trial(1, reward=-5.0, number=0, params={"kp": 1.0, "b": -1.0, "mode": "slow", "n": 1}),
        _trial(2, reward=-1.0, number=1, params={"kp": 10.0, "b": 0.5, "mode": "fast", "n": 3}),
        _trial(3, state="pending", number=2, params={"kp": 0.1, "b": 0.0, "mode": "slow", "n": 2}),
    ]
    view = views.parallel_coordinates(_study(MIXED), trials)
    assert [a.label for a in view.axes] == ["kp (log)", "b", "mode", "n"]
    assert [a.scale for a in view.axes] == ["log", "linear", "choice", "linear"]
    # Values as the user gave them (a choice as its index); shares on each axis's own scale.
    np.testing.assert_allclose(view.values, [[1.0, -1.0, 0, 1], [10.0, 0.5, 1, 3]])
    np.testing.assert_allclose(view.unit, [[1 / 3, 0.0, 0.0, 0.0], [2 / 3, 0.75, 1.0, 2 / 3]])
    np.testing.assert_array_equal(view.reward, [-5.0, -1.0])
    np.testing.assert_array_equal(view.number, [0, 1])
    assert view.scale == (-5.0, -1.0)  # the study's own range, for the colours
    empty = views.parallel_coordinates(_study(MIXED), [])
    assert empty.values.shape == (0, 4) and empty.scale is None


def test_contour_points_are_one_grid_through_the_best_trial_on_each_scale():
    xs, ys, points = views.contour_points(_study(MIXED), "kp", "b")
    assert len(xs) == len(ys) == views.CONTOUR_SIZE == 30
    assert len(points) == 900  # one predict request
    np.testing.assert_allclose(xs, np.geomspace(0.1, 100.0, 30))  # log kp: evenly in log
    np.testing.assert_allclose(ys, np.linspace(-1.0, 1.0, 30))
    # Row by row: y outer, x inner; the others held at the best trial.
    assert points[1] == {"kp": xs[1], "b": -1.0, "mode": "fast", "n": 3}
    assert points[30]["b"] == ys[1] and points[30]["kp"] == xs[0]
    # An integer axis: its whole numbers only.
    xs, ys, points = views.contour_points(_study(MIXED), "n", "b", size=10)
    np.testing.assert_array_equal(xs, [1, 2, 3, 4])
    assert len(points) == 40 and all(isinstance(p["n"], int) for p in points)
    with pytest.raises(ValueError, match="two different parameters"):
        views.contour_points(_study(MIXED), "b", "b")
    with pytest.raises(ValueError, match="no parameter 'speed'"):
        views.contour_points(_study(MIXED), "kp", "speed")
    # A choice axis: each of its categories, at its index.
    xs, ys, points = views.contour_points(_study(MIXED), "kp", "mode", size=5)
    np.testing.assert_array_equal(ys, [0, 1])
    assert [p["mode"] for p in points[::5]] == ["slow", "fast"]


def test_contour_reshapes_the_predictions_onto_the_grid_with_the_trials_and_the_best():
    xs, ys, points = views.contour_points(_study(MIXED), "kp", "b", size=3)
    predictions = _predictions(
        [{"mean": p["b"], "std": 0.1, "merit": p["b"] + 0.2} for p in points]
    )
    trials = [_trial(1, reward=0.1, params={"kp": 1.0, "b": 0.0}), _trial(2, state="pending")]
    view = views.contour(_study(MIXED), xs, ys, "kp", "b", predictions, trials)
    assert view.mean.shape == view.merit.shape == (3, 3)
    np.testing.assert_allclose(view.mean[:, 0], [-1.0, 0.0, 1.0])  # μ varies up, along b
    np.testing.assert_allclose(view.merit - view.mean, 0.2)
    np.testing.assert_array_equal(view.tried, [[1.0, 0.0]])
    assert view.best == (10.0, 0.5) and view.x_axis.scale == "log"
    with pytest.raises(ValueError, match="a 3×3 contour grid but 2 predictions"):
        views.contour(_study(MIXED), xs, ys, "kp", "b", predictions[:2], trials)


def test_most_important_ranks_by_the_widths_then_the_declared_order():
    assert views.most_important(_study(MIXED)) == ["mode", "kp", "b"]
    assert views.most_important(_study(MIXED, model=None)) == ["kp", "b", "mode"]
    assert views.most_important(_study({"parameters": [{"name": "x"}]})) == ["x"]


def test_the_contour_projects_only_the_best_trials_when_there_are_many():
    xs, ys, _ = views.contour_points(_study(MIXED), "kp", "b", size=2)
    predictions = _predictions([{"mean": 0.0, "std": 0.1, "merit": 0.1}] * 4)
    trials = [_trial(i, reward=float(i), params={"kp": 1.0, "b": i / 1000}) for i in range(500)]
    view = views.contour(_study(MIXED), xs, ys, "kp", "b", predictions, trials)
    assert len(view.tried) == views.CONTOUR_TRIALS == 200
    assert view.tried[:, 1].min() == pytest.approx(0.3)  # trials 300-499, the best returns
    cost = views.contour(
        _study(MIXED, direction="minimize"), xs, ys, "kp", "b", predictions, trials
    )
    assert cost.tried[:, 1].max() == pytest.approx(0.199)  # a cost's best are its lowest
