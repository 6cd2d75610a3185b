"""Gives one small ask/tell adapter per optimizer compared in `merit bench peers`.

Every adapter maximises, works in the problem's own units, and is driven the same way: the
runner tells it the shared initial points (without asking), then alternates `ask()` and
`tell(x, reward)`. Each peer runs through its own public ask/tell API with its defaults; the
only setting changed is the number of random start-up trials, set to the shared initial design
so that no peer spends extra trials on random points the others do not get.
"""

from __future__ import annotations

import functools
import hashlib
import json
import os
import warnings
from collections.abc import Callable
from importlib import metadata
from pathlib import Path
from typing import Any, Protocol

import numpy as np

# A JSON object of Merit settings for the benchmark's Merit runs (variants; {} = defaults).
MERIT_SETTINGS_ENV = "MERIT_BENCH_SETTINGS"


class Peer(Protocol):
    """An optimizer behind ask/tell, maximising a reward inside box bounds."""

    def ask(self) -> np.ndarray:
        """Gives the next point to try, shape (d,), inside the bounds."""
        ...

    def tell(self, x: np.ndarray, reward: float) -> None:
        """Records the reward observed at x (asked or not)."""
        ...


class RandomSearch:
    """Uniform random points inside the bounds: the baseline every method must beat."""

    def __init__(self, bounds: np.ndarray, seed: int, n_initial: int) -> None:
        self._bounds = bounds
        self._rng = np.random.default_rng(seed)

    def ask(self) -> np.ndarray:
        """Gives a uniform random point in the box."""
        return self._rng.uniform(self._bounds[:, 0], self._bounds[:, 1])

    def tell(self, x: np.ndarray, reward: float) -> None:
        """Ignores the reward: random search does not learn."""


def merit_settings() -> dict[str, Any]:
    """Gives the settings Merit runs with in the benchmark: its defaults ({}) unless
    MERIT_SETTINGS_ENV holds a JSON object (`merit bench peers --merit-settings`)."""
    settings = json.loads(os.environ.get(MERIT_SETTINGS_ENV) or "{}")
    if not isinstance(settings, dict):
        raise ValueError(f"{MERIT_SETTINGS_ENV} must hold a JSON object, got {settings!r}")
    return settings


def parse_merit_settings(text: str) -> dict[str, Any]:
    """Gives the Merit settings of a JSON object (`--merit-settings`), {} when text is empty;
    raises ValueError when they are not valid Merit settings."""
    if not text:
        return {}
    from app.optimizer import Settings

    variant = json.loads(text)  # json.JSONDecodeError is a ValueError
    if not isinstance(variant, dict):
        raise ValueError(f"settings must be a JSON object, got {text!r}")
    Settings.from_dict(variant)
    return variant


def set_merit_settings(text: str) -> None:
    """Makes Merit run with the settings of a JSON object (`--merit-settings`), or with its
    defaults when text is empty; raises ValueError when they are not valid Merit settings."""
    variant = parse_merit_settings(text)
    if not variant:
        os.environ.pop(MERIT_SETTINGS_ENV, None)
        return
    os.environ[MERIT_SETTINGS_ENV] = json.dumps(variant)


class MeritPeer:
    """Merit's `Optimizer` with its default settings (or merit_settings()), the shared design
    as initial points."""

    def __init__(self, bounds: np.ndarray, seed: int, initial_points: np.ndarray) -> None:
        from app.optimizer import Optimizer

        peer_version("merit")  # the digest of the source just imported
        # Given initial points replace Merit's own Sobol design (docs/INTERFACES.md), so Merit
        # starts from exactly the points every other peer is told.
        self._opt = Optimizer(
            bounds.tolist(), seed=seed, initial_points=initial_points, settings=merit_settings()
        )

    @property
    def optimizer(self) -> Any:
        """Gives the `app.optimizer.Optimizer` this peer drives (`merit bench replay`)."""
        return self._opt

    def ask(self) -> np.ndarray:
        """Gives Merit's next point: the best mode of the merit."""
        return np.asarray(self._opt.ask(), dtype=float)

    def tell(self, x: np.ndarray, reward: float) -> None:
        """Tells Merit the reward at x."""
        self._opt.tell(x, reward)


class OptunaPeer:
    """An Optuna study with the given sampler, driven through `study.ask` / `study.tell`."""

    def __init__(self, bounds: np.ndarray, sampler: Any) -> None:
        import optuna

        optuna.logging.set_verbosity(optuna.logging.WARNING)
        self._optuna = optuna
        self._study = optuna.create_study(direction="maximize", sampler=sampler)
        self._names = [f"x{i}" for i in range(len(bounds))]
        self._space: dict[str, optuna.distributions.BaseDistribution] = {
            n: optuna.distributions.FloatDistribution(float(lo), float(hi))
            for n, (lo, hi) in zip(self._names, bounds, strict=True)
        }
        self._pending: tuple[Any, np.ndarray] | None = None

    def ask(self) -> np.ndarray:
        """Gives the sampler's next point."""
        trial = self._study.ask(self._space)
        x = np.array([trial.params[n] for n in self._names])
        self._pending = (trial, x)
        return x

    def tell(self, x: np.ndarray, reward: float) -> None:
        """Completes the asked trial at x, or adds x as a finished trial if it was not asked."""
        if self._pending is not None and np.array_equal(self._pending[1], x):
            self._study.tell(self._pending[0], reward)
            self._pending = None
            return
        params = {n: float(v) for n, v in zip(self._names, x, strict=True)}
        frozen = self._optuna.trial.create_trial(
            params=params, distributions=self._space, value=reward
        )
        self._study.add_trial(frozen)


def optuna_tpe(bounds: np.ndarray, seed: int, n_initial: int) -> OptunaPeer:
    """Gives Optuna's TPE sampler (its default), modelling from the shared design on."""
    import optuna

    sampler = optuna.samplers.TPESampler(seed=seed, n_startup_trials=n_initial)
    return OptunaPeer(bounds, sampler)


def optuna_gp(bounds: np.ndarray, seed: int, n_initial: int) -> OptunaPeer:
    """Gives Optuna's GPSampler (GP with log-EI), modelling from the shared design on."""
    import optuna

    # GPSampler imports torch only at its first GP ask; fail here, where the runner and the
    # tests can leave the peer out with a message (`pip install -e '.[peers]'` pins the CPU build).
    import torch  # noqa: F401

    sampler = optuna.samplers.GPSampler(seed=seed, n_startup_trials=n_initial)
    return OptunaPeer(bounds, sampler)


class SkoptPeer:
    """scikit-optimize's `Optimizer` with its GP (Matérn kernel, gp_hedge acquisition)."""

    def __init__(self, bounds: np.ndarray, seed: int, n_initial: int) -> None:
        from skopt import Optimizer

        self._opt = Optimizer(
            [(float(lo), float(hi)) for lo, hi in bounds],
            base_estimator="GP",
            n_initial_points=n_initial,
            random_state=seed,
        )

    def ask(self) -> np.ndarray:
        """Gives skopt's next point."""
        with warnings.catch_warnings():
            # skopt warns when it proposes a point close to a told one; that is its choice.
            warnings.simplefilter("ignore")
            return np.asarray(self._opt.ask(), dtype=float)

    def tell(self, x: np.ndarray, reward: float) -> None:
        """Tells skopt the reward; skopt minimises, so it gets the negated reward."""
        with warnings.catch_warnings():
            warnings.simplefilter("ignore")
            self._opt.tell([float(v) for v in x], -reward)


class BayesOptPeer:
    """bayesian-optimization's `BayesianOptimization` (GP, UCB) via `suggest` / `register`."""

    def __init__(self, bounds: np.ndarray, seed: int, n_initial: int) -> None:
        from bayes_opt import BayesianOptimization

        self._names = [f"x{i}" for i in range(len(bounds))]
        self._opt = BayesianOptimization(
            f=None,
            pbounds={
                n: (float(lo), float(hi)) for n, (lo, hi) in zip(self._names, bounds, strict=True)
            },
            random_state=seed,
            verbose=0,
            # A noisy problem may repeat a point; bayes_opt refuses repeats unless told.
            allow_duplicate_points=True,
        )

    def ask(self) -> np.ndarray:
        """Gives bayes_opt's next point."""
        with warnings.catch_warnings():
            warnings.simplefilter("ignore")
            params = self._opt.suggest()
        return np.array([float(params[n]) for n in self._names])

    def tell(self, x: np.ndarray, reward: float) -> None:
        """Registers the reward at x."""
        self._opt.register(
            params={n: float(v) for n, v in zip(self._names, x, strict=True)}, target=reward
        )


def merit_optuna(bounds: np.ndarray, seed: int, initial: np.ndarray) -> OptunaPeer:
    """Gives Merit through Optuna: an Optuna study with `MeritSampler` (app.integrations),
    its settings those of the native peer with the shared design's size, so that Merit makes
    no design of its own and models from the shared points on, as the native peer does."""
    from app.integrations.optuna import MeritSampler

    peer_version("merit")
    settings = {**merit_settings(), "n_initial": len(initial)}
    return OptunaPeer(bounds, MeritSampler(seed=seed, settings=settings))


Factory = Callable[[np.ndarray, int, np.ndarray], Peer]


def _without_design(
    build: Callable[[np.ndarray, int, int], Peer],
) -> Factory:
    """Gives a factory that passes a peer the size of the shared design, not the points."""
    return lambda bounds, seed, initial: build(bounds, seed, len(initial))


PEERS: dict[str, Factory] = {
    "merit": lambda bounds, seed, initial: MeritPeer(bounds, seed, initial),
    "merit-optuna": merit_optuna,
    "optuna-tpe": _without_design(optuna_tpe),
    "optuna-gp": _without_design(optuna_gp),
    "skopt-gp": _without_design(SkoptPeer),
    "bayes-opt": _without_design(BayesOptPeer),
    "random": _without_design(RandomSearch),
}


_DISTRIBUTIONS = {
    "optuna-tpe": "optuna",
    "optuna-gp": "optuna",
    "skopt-gp": "scikit-optimize",
    "bayes-opt": "bayesian-optimization",
}


@functools.cache
def peer_version(name: str) -> str:
    """Gives what a peer's results depend on: its package's version, or for Merit a digest of
    app/optimizer's source (it changes while Merit is developed, its version does not).

    Cached, so that it describes the code this process imported, not a later edit on disk.
    """
    if name == "merit-optuna":
        return f"{peer_version('merit')} via optuna {metadata.version('optuna')}"
    if name == "merit":
        import app.optimizer

        folder = Path(app.optimizer.__file__).parent
        digest = hashlib.sha256()
        for source in sorted(folder.glob("*.py")):
            digest.update(source.name.encode() + source.read_bytes())
        settings = merit_settings()
        suffix = f" settings {json.dumps(settings, sort_keys=True)}" if settings else ""
        return "source-sha256:" + digest.hexdigest()[:16] + suffix
    if name in _DISTRIBUTIONS:
        return f"{_DISTRIBUTIONS[name]} {metadata.version(_DISTRIBUTIONS[name])}"
    return "numpy " + np.__version__


def make_peer(name: str, bounds: np.ndarray, seed: int, initial_points: np.ndarray) -> Peer:
    """Gives the named peer for a box, seeded, told the shared initial design's size or points."""
    try:
        factory = PEERS[name]
    except KeyError:
        raise ValueError(f"unknown peer {name!r}: choose from {', '.join(PEERS)}") from None
    return factory(np.asarray(bounds, dtype=float), seed, np.asarray(initial_points, dtype=float))
