"""MeritSampler against Optuna's own sampler test kit (optuna.testing.pytest_samplers: the
tests Optuna runs on its samplers), and what Merit adds: believers, failures, warm starts and
the explanation in the trial's system attributes."""

from __future__ import annotations

import math
from collections.abc import Callable

import numpy as np
import pytest

optuna = pytest.importorskip("optuna", reason="the optuna extra is not installed")
kit = pytest.importorskip(
    "optuna.testing.pytest_samplers", reason="this Optuna has no sampler test kit"
)

from optuna.samplers import BaseSampler  # noqa: E402
from optuna.trial import TrialState  # noqa: E402

from app.integrations.optuna import MeritSampler  # noqa: E402

# A quick model (fixed hyperparameters, a short search) keeps the kit's hundreds of tests fast;
# the defaults are tested below.
QUICK = {"preset": "quick"}

optuna.logging.set_verbosity(optuna.logging.ERROR)


class TestBasic(kit.BasicSamplerTestCase):
    @pytest.fixture
    def sampler(self) -> Callable[[], BaseSampler]:
        return lambda: MeritSampler(seed=0, settings=QUICK)


class TestRelative(kit.RelativeSamplerTestCase):
    @pytest.fixture
    def sampler(self) -> Callable[[], BaseSampler]:
        return lambda: MeritSampler(seed=0, settings=QUICK)


class TestSingleOnly(kit.SingleOnlySamplerTestCase):
    @pytest.fixture
    def sampler(self) -> Callable[[], BaseSampler]:
        return lambda: MeritSampler(seed=0, settings=QUICK)


def _objective(trial: optuna.Trial) -> float:
    x = trial.suggest_float("x", -5.0, 5.0)
    kp = trial.suggest_float("kp", 1.0, 1e4, log=True)
    n = trial.suggest_int("n", 1, 8)
    finger = trial.suggest_categorical("finger", ["a", "b", "c"])
    return (x - 1.0) ** 2 + (math.log10(kp) - 2.0) ** 2 + abs(n - 3) + (finger != "b")


def test_the_defaults_minimise_a_mixed_problem_and_explain_each_suggestion() -> None:
    study = optuna.create_study(sampler=MeritSampler(seed=1))
    study.optimize(_objective, n_trials=40)
    assert study.best_value < 0.5
    assert study.best_params["finger"] == "b" and study.best_params["n"] == 3
    later = study.trials[-1]
    for key in ("mean", "std", "merit", "confidence_share", "shift", "initial"):
        assert f"merit:{key}" in later.system_attrs
    assert later.system_attrs["merit:merit"] <= later.system_attrs["merit:mean"]  # minimising


def test_the_same_seed_gives_the_same_trials() -> None:
    runs = []
    for _ in range(2):
        study = optuna.create_study(sampler=MeritSampler(seed=7, settings=QUICK))
        study.optimize(_objective, n_trials=15)
        runs.append([t.params for t in study.trials])
    assert runs[0] == runs[1]


def test_running_trials_are_believers_so_parallel_asks_spread_out() -> None:
    study = optuna.create_study(direction="maximize", sampler=MeritSampler(seed=2))
    study.optimize(lambda t: -((t.suggest_float("x", 0, 1) - 0.5) ** 2), n_trials=12)
    asked = [study.ask() for _ in range(4)]  # four trials running at once
    xs = [t.suggest_float("x", 0, 1) for t in asked]
    # Believers collapse σ at each running trial, and no_pending_repeats keeps a mode on one
    # from being asked again: on this noise-free bowl, without it, the later picks landed
    # within 1e-7 of each other on some CPUs.
    assert min(abs(a - b) for i, a in enumerate(xs) for b in xs[:i]) > 1e-4


def test_failed_trials_are_known_and_a_failing_region_is_left() -> None:
    def objective(trial: optuna.Trial) -> float:
        x = trial.suggest_float("x", 0.0, 1.0)
        if x > 0.5:
            raise RuntimeError("unstable")
        return x

    study = optuna.create_study(direction="maximize", sampler=MeritSampler(seed=3))
    study.optimize(objective, n_trials=30, catch=(RuntimeError,))
    failed = [t.params["x"] for t in study.trials if t.state == TrialState.FAIL]
    assert len(set(failed)) == len(failed)  # no failed point handed out twice
    assert len(failed) < 12 and study.best_value > 0.45


def test_a_study_started_with_another_sampler_warm_starts_merit() -> None:
    study = optuna.create_study(sampler=optuna.samplers.RandomSampler(seed=0))
    study.optimize(lambda t: (t.suggest_float("x", -3, 3) - 1.0) ** 2, n_trials=15)
    before = study.best_value
    sampler = MeritSampler(seed=4)
    study.sampler = sampler
    study.optimize(lambda t: (t.suggest_float("x", -3, 3) - 1.0) ** 2, n_trials=8)
    assert sampler._fitted is not None and len(sampler._fitted.told) >= 15 + 7
    assert study.best_value <= before and study.best_value < 1e-3
    xs = np.array([t.params["x"] for t in study.trials[15:]])
    assert np.all(np.abs(xs - 1.0) < 1.5)  # no new initial design: it starts from the data


def test_blas_threads_reach_the_optimizer_and_bad_counts_are_refused() -> None:
    sampler = MeritSampler(seed=3, settings=QUICK, blas_threads=2)
    study = optuna.create_study(sampler=sampler)
    study.optimize(_objective, n_trials=3)
    assert sampler._fitted is not None and sampler._fitted.optimizer._blas.threads == 2
    assert MeritSampler(blas_threads=None)._blas.threads is None  # BLAS left alone
    for bad in (0, 65, 1.5):
        with pytest.raises(ValueError, match="blas_threads"):
            MeritSampler(blas_threads=bad)  # type: ignore[arg-type]
