"""`MeritSampler`: Merit's GP-UCB mode search as an Optuna sampler.

    import optuna
    from app.integrations.optuna import MeritSampler

    study = optuna.create_study(sampler=MeritSampler(seed=0))
    study.optimize(objective, n_trials=60)

The study's continuous, log, integer, stepped and categorical parameters are proposed jointly
(``infer_relative_search_space`` / ``sample_relative``) by one :class:`app.optimizer.Optimizer`
built from the study's trials; what Merit does not model (a parameter outside the
intersection search space, a dynamic range) goes to an independent sampler, random by default,
as Optuna's own GPSampler does.

- Complete trials are told (values of the study's direction); failed trials, and complete
  ones whose value is not finite, are told as failures (`Optimizer.fail`: the worst value so
  far at that point, never suggested again); pruned trials are left out, as GPSampler does.
- Running trials are pending points (GP-BUCB believers), so ``n_jobs > 1`` and several
  processes on one storage spread out.
- The trials already in the study are the warm start: switching sampler mid-study works.
- Each suggestion's explanation (μ, σ, merit, confidence share, shift, whether it is an initial
  point) is stored as trial system attributes ``merit:mean`` and so on, which
  ``trial.system_attrs``, optuna-dashboard and ``study.trials_dataframe(attrs=(...,
  "system_attrs"))`` (with pandas) show.
"""

from __future__ import annotations

import math
from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field
from typing import Any

import numpy as np

try:
    import optuna
    from optuna.distributions import (
        BaseDistribution,
        CategoricalDistribution,
        FloatDistribution,
        IntDistribution,
    )
    from optuna.samplers import BaseSampler, RandomSampler
    from optuna.search_space import IntersectionSearchSpace
    from optuna.study import Study, StudyDirection
    from optuna.trial import FrozenTrial, TrialState
except ImportError as error:  # pragma: no cover - the extra is missing
    raise ImportError(
        "app.integrations.optuna needs Optuna: pip install 'merit[optuna]'"
    ) from error

from app.integrations._columns import Column
from app.optimizer import BlasThreads, Optimizer, Settings

ATTR_PREFIX = "merit:"


def _column(name: str, d: BaseDistribution) -> Column:
    """Gives the Merit column of an Optuna distribution (a stepped one as its step's index)."""
    if isinstance(d, CategoricalDistribution):
        return Column(name, choices=tuple(d.choices))
    if isinstance(d, IntDistribution):
        if d.step == 1:
            return Column(name, d.low, d.high, integer=True, log=d.log)
        count = (d.high - d.low) // d.step
        return Column(name, d.low, d.high, integer=True, step=d.step, count=count)
    if isinstance(d, FloatDistribution):
        if d.step is not None:
            count = round((d.high - d.low) / d.step)
            return Column(name, d.low, d.high, step=d.step, count=count)
        return Column(name, d.low, d.high, log=d.log)
    raise ValueError(f"MeritSampler cannot model the distribution {d!r} of {name!r}")


@dataclass
class _Fitted:
    """The optimizer of one study and search space, and the trials it was told."""

    key: tuple[Any, ...]
    optimizer: Optimizer
    columns: list[Column]
    told: set[int] = field(default_factory=set)


class MeritSampler(BaseSampler):
    """An Optuna sampler that asks Merit's optimizer (docs: the Optuna integration).

    Args:
        seed: seeds Merit's optimizer and the independent sampler; None draws one.
        settings: Merit's settings (a dict or `Settings`; docs: settings), the defaults if None.
        independent_sampler: for parameters Merit does not model; RandomSampler(seed) if None.
        warn_independent_sampling: log when a parameter falls back to it after the first
            trial of a study.
        blas_threads: the BLAS threads Merit's optimizer computes on (1 by default: its
            matrices are small; None leaves BLAS alone; `Optimizer(blas_threads=...)`).
    """

    def __init__(
        self,
        *,
        seed: int | None = None,
        settings: Mapping[str, Any] | Settings | None = None,
        independent_sampler: BaseSampler | None = None,
        warn_independent_sampling: bool = True,
        blas_threads: int | None = 1,
    ) -> None:
        self._seed = _fresh_seed() if seed is None else int(seed)
        self._blas = BlasThreads(blas_threads)  # ValueError unless None or 1…64
        self._settings = Settings.coerce(settings)
        self._independent_sampler = independent_sampler or RandomSampler(seed=seed)
        self._warn_independent_sampling = warn_independent_sampling
        self._intersection = IntersectionSearchSpace()
        self._fitted: _Fitted | None = None

    def reseed_rng(self) -> None:
        self._seed = _fresh_seed()
        self._fitted = None
        self._independent_sampler.reseed_rng()

    def infer_relative_search_space(
        self, study: Study, trial: FrozenTrial
    ) -> dict[str, BaseDistribution]:
        self._single_objective(study)
        return {
            name: d for name, d in self._intersection.calculate(study).items() if not d.single()
        }

    def sample_relative(
        self, study: Study, trial: FrozenTrial, search_space: dict[str, BaseDistribution]
    ) -> dict[str, Any]:
        self._single_objective(study)
        if not search_space:
            return {}
        fitted = self._optimizer_for(study, search_space)
        opt, columns = fitted.optimizer, fitted.columns
        trials = study._get_trials(deepcopy=False, use_cache=True)
        for t in sorted(trials, key=lambda t: t.number):
            if t.number in fitted.told or t.number == trial.number:
                continue
            x = _point(t, columns)
            if x is None:
                continue
            if t.state == TrialState.COMPLETE and t.value is not None and math.isfinite(t.value):
                opt.tell(x, float(t.value))
            elif t.state == TrialState.FAIL or t.state == TrialState.COMPLETE:
                opt.fail(x)
            else:
                continue
            fitted.told.add(t.number)
        # Running trials change under the cache (their parameters arrive one by one): read them.
        now_running = study._get_trials(
            deepcopy=False, states=(TrialState.RUNNING,), use_cache=False
        )
        running = [
            x
            for t in now_running
            if t.number != trial.number
            for x in [_point(t, columns)]
            if x is not None
        ]
        opt.set_pending(np.array(running) if running else [])
        s = opt.suggest()
        storage = study._storage
        for key, value in (
            ("mean", s.mean),
            ("std", s.std),
            ("merit", s.merit),
            ("confidence_share", s.confidence_share),
            ("shift", s.shift),
        ):
            storage.set_trial_system_attr(
                trial._trial_id, ATTR_PREFIX + key, None if math.isnan(value) else float(value)
            )
        storage.set_trial_system_attr(trial._trial_id, ATTR_PREFIX + "initial", bool(s.initial))
        return {c.name: c.from_merit(float(v)) for c, v in zip(columns, s.x, strict=True)}

    def sample_independent(
        self,
        study: Study,
        trial: FrozenTrial,
        param_name: str,
        param_distribution: BaseDistribution,
    ) -> Any:
        self._single_objective(study)
        if self._warn_independent_sampling and trial.number > 0:
            optuna.logging.get_logger(__name__).warning(
                f"MeritSampler samples {param_name!r} of trial {trial.number} with "
                f"{type(self._independent_sampler).__name__}: it is not in the search space "
                "every earlier trial shares (a conditional or dynamic parameter)"
            )
        return self._independent_sampler.sample_independent(
            study, trial, param_name, param_distribution
        )

    def before_trial(self, study: Study, trial: FrozenTrial) -> None:
        self._independent_sampler.before_trial(study, trial)

    def after_trial(
        self,
        study: Study,
        trial: FrozenTrial,
        state: TrialState,
        values: Sequence[float] | None,
    ) -> None:
        self._independent_sampler.after_trial(study, trial, state, values)

    # ---- internals ---------------------------------------------------------------------

    @staticmethod
    def _single_objective(study: Study) -> None:
        if study._is_multi_objective():
            raise ValueError("MeritSampler optimises one objective; this study has several")

    def _optimizer_for(self, study: Study, search_space: dict[str, BaseDistribution]) -> _Fitted:
        """Gives the cached optimizer of this study and search space, or a new one (told
        nothing yet) when either changed."""
        names = sorted(search_space)
        direction = "minimize" if study.direction == StudyDirection.MINIMIZE else "maximize"
        key = (
            id(study._storage),
            study._study_id,
            direction,
            tuple((n, repr(search_space[n])) for n in names),
        )
        if self._fitted is None or self._fitted.key != key:
            columns = [_column(n, search_space[n]) for n in names]
            optimizer = Optimizer(
                parameters=[c.spec for c in columns],
                seed=self._seed,
                settings=self._settings,
                direction=direction,
                blas_threads=self._blas,
            )
            self._fitted = _Fitted(key, optimizer, columns)
        return self._fitted


def _fresh_seed() -> int:
    return int(np.random.default_rng().integers(2**31))


def _point(trial: FrozenTrial, columns: list[Column]) -> list[float] | None:
    """Gives a trial's point in Merit's coordinates, or None when it lacks a parameter or a
    value lies outside today's distribution."""
    x = []
    for c in columns:
        if c.name not in trial.params:
            return None
        v = c.to_merit(trial.params[c.name])
        if v is None:
            return None
        x.append(v)
    return x
