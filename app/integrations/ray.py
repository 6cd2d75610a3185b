"""`MeritSearch`: Merit's GP-UCB mode search as a Ray Tune searcher.

    from ray import tune
    from app.integrations.ray import MeritSearch

    tuner = tune.Tuner(
        trainable,
        param_space={"kp": tune.loguniform(1.0, 1e4), "n": tune.randint(1, 9)},
        tune_config=tune.TuneConfig(
            search_alg=MeritSearch(seed=0), metric="reward", mode="max", num_samples=64,
            max_concurrent_trials=2,
        ),
    )

The in-process :class:`app.optimizer.Optimizer` proposes every trial of the Tune run. Trials
that are running are pending points (GP-BUCB believers), so concurrent trials spread out;
a trial that errors, or reports no finite metric, is told as a failure (`Optimizer.fail`). The
searcher's state is its trial history, so ``save``/``restore`` (which Tune calls by itself, and
``Tuner.restore`` uses) rebuild the same optimizer, and a restored run neither loses nor
repeats a trial.

Search spaces: ``tune.uniform``, ``tune.loguniform``, ``tune.quniform`` (a stepped float),
``tune.randint``, ``tune.lograndint``, ``tune.qrandint`` and ``tune.choice``, nested or not;
grid search and the random-only samplers (``tune.randn``, ``tune.sample_from``) are refused.
"""

from __future__ import annotations

import math
import pickle
from collections.abc import Mapping
from typing import Any

try:
    from ray.tune.search import Searcher
    from ray.tune.search.sample import (
        Categorical,
        Domain,
        Float,
        Integer,
        LogUniform,
        Quantized,
        Uniform,
    )
    from ray.tune.search.variant_generator import parse_spec_vars
    from ray.tune.utils.util import flatten_dict, unflatten_dict
except ImportError as error:  # pragma: no cover - the extra is missing
    raise ImportError("app.integrations.ray needs Ray Tune: pip install 'merit[ray]'") from error

import numpy as np

from app.integrations._columns import Column
from app.optimizer import BlasThreads, Optimizer, Settings


def _column(name: str, domain: Domain) -> Column:
    """Gives the Merit column of a Tune domain (a quantised one as its step's index)."""
    sampler = domain.get_sampler()
    step: float | None = None
    if isinstance(sampler, Quantized):
        step = float(sampler.q)
        sampler = sampler.sampler
    if isinstance(domain, Categorical) and isinstance(sampler, Uniform):
        return Column(name, choices=tuple(domain.categories))
    if not isinstance(domain, Float | Integer) or not isinstance(sampler, Uniform | LogUniform):
        raise ValueError(
            f"MeritSearch cannot model {name!r}: a {type(domain).__name__} sampled by "
            f"{type(sampler).__name__} (use uniform, loguniform, quniform, randint, "
            "lograndint, qrandint or choice)"
        )
    log = isinstance(sampler, LogUniform)
    integer = isinstance(domain, Integer)
    low, high = float(domain.lower), float(domain.upper)
    if integer and step is None:
        high -= 1.0  # randint's upper bound is exclusive
    if step is None:
        return Column(name, low, high, integer=integer, log=log)
    if log:
        raise ValueError(f"MeritSearch cannot model {name!r}: a quantised log scale")
    count = math.floor((high - low) / step + 1e-9)
    return Column(name, low, high, integer=integer, step=step, count=count)


class MeritSearch(Searcher):
    """A Ray Tune searcher that asks Merit's optimizer (docs: the Ray Tune integration).

    Args:
        space: a Tune search space (else the Tuner's ``param_space`` is used).
        metric, mode: what to optimise ("min" or "max"), else the TuneConfig's.
        seed: seeds Merit's optimizer.
        settings: Merit's settings (docs: settings), the defaults if None.
        points_to_evaluate: configurations to run first (demonstrations, a known good policy).
        blas_threads: the BLAS threads Merit's optimizer computes on (1 by default: its
            matrices are small; None leaves BLAS alone; `Optimizer(blas_threads=...)`).
    """

    def __init__(
        self,
        space: Mapping[str, Any] | None = None,
        metric: str | None = None,
        mode: str | None = None,
        seed: int = 0,
        settings: Mapping[str, Any] | Settings | None = None,
        points_to_evaluate: list[dict[str, Any]] | None = None,
        blas_threads: int | None = 1,
    ) -> None:
        super().__init__(metric=metric, mode=mode)
        self._seed = int(seed)
        self._blas = BlasThreads(blas_threads)  # ValueError unless None or 1…64
        self._settings = Settings.coerce(settings).to_dict()
        self._queue = [dict(p) for p in (points_to_evaluate or [])]
        self._space: dict[str, Any] | None = None
        self._columns: list[Column] = []
        self._constants: dict[str, Any] = {}
        self._told: list[tuple[list[float], float | None]] = []  # (x, value or None: failed)
        self._pending: dict[str, list[float]] = {}
        self._optimizer: Optimizer | None = None
        if space:
            self._set_space(dict(space))

    # ---- the Searcher interface ---------------------------------------------------------

    def set_search_properties(
        self, metric: str | None, mode: str | None, config: dict[str, Any], **spec: Any
    ) -> bool:
        if self._space is not None:
            return False
        if metric:
            self._metric = metric
        if mode:
            self._mode = mode
        self._set_space(config)
        return True

    def suggest(self, trial_id: str) -> dict[str, Any] | None:
        opt = self._ensure()
        if self._queue:
            config = self._queue.pop(0)
            flat = flatten_dict(config, prevent_delimiter=True)
            given = [c.to_merit(flat[c.name]) for c in self._columns]
            outside = [c.name for c, v in zip(self._columns, given, strict=True) if v is None]
            if outside:
                raise ValueError(
                    f"points_to_evaluate: {config} has values outside the search space for "
                    f"{outside}"
                )
            x = [float(v) for v in given if v is not None]
        else:
            opt.set_pending(np.array(list(self._pending.values())) if self._pending else [])
            x = [float(v) for v in opt.suggest().x]
        self._pending[trial_id] = x
        flat = {c.name: c.from_merit(v) for c, v in zip(self._columns, x, strict=True)}
        return unflatten_dict({**self._constants, **flat})

    def on_trial_complete(
        self, trial_id: str, result: dict[str, Any] | None = None, error: bool = False
    ) -> None:
        x = self._pending.pop(trial_id, None)
        if x is None:
            return  # not one of ours (or already told)
        value: Any = None if error or result is None else result.get(str(self._metric))
        ok = isinstance(value, int | float) and not isinstance(value, bool)
        told = float(value) if ok and math.isfinite(value) else None
        self._told.append((x, told))
        self._tell(self._ensure(), x, told)

    def get_state(self) -> dict[str, Any]:
        return {
            "space": self._space,
            "metric": self._metric,
            "mode": self._mode,
            "seed": self._seed,
            "settings": self._settings,
            "queue": self._queue,
            "told": self._told,
            "pending": self._pending,
        }

    def set_state(self, state: dict[str, Any]) -> None:
        self._metric, self._mode = state["metric"], state["mode"]
        self._seed, self._settings = state["seed"], state["settings"]
        self._queue = state["queue"]
        self._space = None
        self._optimizer = None
        if state["space"] is not None:
            self._set_space(state["space"])
        self._told = [(list(x), v) for x, v in state["told"]]
        self._pending = {k: list(v) for k, v in state["pending"].items()}
        if self._space is not None:
            opt = self._ensure()
            for x, v in self._told:
                self._tell(opt, x, v)

    def save(self, checkpoint_path: str) -> None:
        with open(checkpoint_path, "wb") as f:
            pickle.dump(self.get_state(), f)

    def restore(self, checkpoint_path: str) -> None:
        with open(checkpoint_path, "rb") as f:
            self.set_state(pickle.load(f))

    # ---- internals ---------------------------------------------------------------------

    @property
    def optimizer(self) -> Optimizer:
        """Gives the optimizer behind this searcher (its trials, `recommend()`)."""
        return self._ensure()

    def _set_space(self, config: dict[str, Any]) -> None:
        _, domains, grids = parse_spec_vars(config)
        if grids:
            raise ValueError("MeritSearch cannot run a grid search: give each parameter a range")
        flat = flatten_dict(config, prevent_delimiter=True)
        self._space = config
        self._columns = [
            _column(name, value)
            for name, value in sorted(flat.items())
            if isinstance(value, Domain)
        ]
        self._constants = {k: v for k, v in flat.items() if not isinstance(v, Domain)}
        if not self._columns and domains:
            raise ValueError("MeritSearch found no parameter to search in the space")

    def _ensure(self) -> Optimizer:
        if self._space is None or not self._columns:
            raise RuntimeError(
                "MeritSearch has no search space: give space=..., or a Tuner param_space"
            )
        if self._mode not in ("min", "max") or not self._metric:
            raise RuntimeError("MeritSearch needs metric and mode ('min' or 'max')")
        if self._optimizer is None:
            self._optimizer = Optimizer(
                parameters=[c.spec for c in self._columns],
                seed=self._seed,
                settings=self._settings,
                direction="minimize" if self._mode == "min" else "maximize",
                blas_threads=self._blas,
            )
        return self._optimizer

    @staticmethod
    def _tell(opt: Optimizer, x: list[float], value: float | None) -> None:
        if value is None:
            opt.fail(x)
        else:
            opt.tell(x, value)
