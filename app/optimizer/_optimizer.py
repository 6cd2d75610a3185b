"""Algorithm 1 of the paper behind an ask/tell interface.

Notation: d parameters; N told trials with unit-box points ``U`` (N, d) and rewards ``r`` (N,);
P pending points ``P`` (P, d) in the unit box; widths ℓ (d,) so whitened points are U / ℓ.
"""

from __future__ import annotations

import dataclasses
import functools
import math
import time
from collections.abc import Mapping, Sequence
from dataclasses import dataclass
from typing import Any, Literal

import numpy as np
from numpy.typing import ArrayLike, NDArray
from scipy.stats import qmc

from ._blas import BlasThreads
from ._fit import (
    Hyperparameters,
    default_hyperparameters,
    fit_choosing_noise,
    fit_hyperparameters,
)
from ._gp import GaussianProcess, squared_distances
from ._merit import Posterior, merit, posterior
from ._mode_search import BoundTerms, mode_search
from ._noise import NoiseModel, fit_heteroscedastic, fit_noise
from ._schedule import FitSchedule
from ._settings import Settings, default_max_width, moved_blas_threads
from ._space import Parameter, ParameterSpace
from ._subset import select_subset
from ._warp import Targets, fit_choosing_warp, model_targets

# Two unit-box points closer than this (max-norm) are the same point (a pending trial told).
SAME_POINT = 1e-9
# A pending believer is conditioned on with this fraction of σs as its noise: the GP-BUCB
# believer is a noiseless observation (σ collapses there), the small noise keeps K + σ²I
# well conditioned when a believer sits on a told point.
BELIEVER_NOISE = 0.05
# Told rewards beyond this magnitude are refused: differences of two of them must stay finite.
MAX_REWARD = 1e300
# A batch's pick is climbed again only when the best mode left is worse than an earlier pick by
# more than this fraction of σa: smaller differences (modes a hair apart) do not matter.
BATCH_SLACK = 1e-3
# Steps of a batch pick's climb out of the dip a believer made in σ (M never decreases, so any
# number of steps gives a point at least as good as where it starts).
RECLIMB_ITERATIONS = 3
# The search "exploits one mode" when the merit far from the data is below the best told reward
# and the last EXPLOIT_WINDOW trials lie within one width of each other (search_state).
EXPLOIT_WINDOW = 5
EXPLORING = "exploring"
DIRECTIONS = ("maximize", "minimize")
# Moves of the discrete ascent after the relaxed mode search (integers and choices).
DISCRETE_PASSES = 8
EXPLOITING = "exploiting one mode"
# With no_repeats (no_pending_repeats), a mode within SAME_MODE widths of a told (pending)
# point is not asked: the best different point is sought on rings of these radii (widths)
# around it (_distinct).
SAME_MODE = 1e-3
RING_RADII = (0.01, 0.03, 0.1, 0.3)
RING_DIRECTIONS = 16
# κ grows while the search stalls (kappa_stall) only while some probe point of the box has σ
# above this fraction of σa (_unexplored): once the model has seen the whole box, it stops.
UNEXPLORED = 0.3


@dataclass(frozen=True)
class Suggestion:
    """The next trial and why: the quantities of the paper's Fig. 4."""

    x: NDArray[np.float64]  # (d,) original units
    mean: float  # μ, reward units
    std: float  # σ, reward units
    merit: float  # μ + κσ
    confidence_share: float  # κσ / (merit - prior mean) (nan before any data)
    shift: float  # ‖(x - x_prev) / ℓ‖ in the unit box from the previous told point (nan: none)
    initial: bool  # an initial point, not a mode
    complete: bool = True  # False: the mode search stopped at its deadline (search_seconds)


@dataclass(frozen=True)
class Recommendation:
    """The point to deploy (`Optimizer.recommend`): a told point and the model's view of it."""

    x: NDArray[np.float64]  # (d,) the user's units
    mean: float  # μ there, the user's units
    std: float  # σ of μ there
    index: int  # its place among the told trials (0-based, in the order told)
    told: float  # the value told there


@dataclass(frozen=True)
class ModelHyperparameters:
    """The model's hyperparameters as `Optimizer.model_hyperparameters` gives them."""

    amplitude: float  # σa, reward units (at the best told reward when warped)
    noise: float  # σs, the same units
    widths: tuple[float, ...]  # ℓ per model coordinate, unit-box lengths
    max_step: float  # m, widths
    kappa: float  # κ now (Optimizer.kappa)
    merit_at_infinity: float  # the merit far from every trial: the prior mean plus κσa
    fitted_trials: int | None  # the fit in use came from the first this many told trials
    warped: bool  # the GP models warped rewards (setting warping)
    noise_prior: Literal["lognormal", "flat"]  # the prior σs was fitted under (noise_prior)

    def to_dict(self) -> dict[str, Any]:
        """Gives the JSON form (`Optimizer.hyperparameters`): the fields, widths a list."""
        out = dataclasses.asdict(self)
        out["widths"] = list(self.widths)
        return out


@dataclass(frozen=True)
class _Model:
    """The GP with believers, and the map from model units to reward units."""

    gp: GaussianProcess
    hyper: Hyperparameters
    targets: Targets
    stored: NDArray[np.intp]  # (K,) told trials conditioned on: all, up to max_exact
    noise: NoiseModel | None = None  # σs(x) (noise_model "heteroscedastic"); None: hyper.noise


class Optimizer:
    """Kroemer & Peters (2011) GP-UCB mode search: ``ask`` a point, ``tell`` its reward.

    ``settings`` are the method's (`Settings`); how it runs is given beside them.
    ``blas_threads`` caps the BLAS threads while it computes: 1 by default (its matrices are
    small, and more threads mostly spin on a busy machine), None leaves BLAS alone, and a
    `BlasThreads` is one cap shared by several optimizers. ``fits`` is the fit schedule
    (`FitSchedule`, held as ``fits``): when the hyperparameters are fitted, whether a fit due
    is computed inside suggest or deferred to be computed elsewhere (a server's), and the
    `FitCache` the fits are kept in by their inputs, which several optimizers may share so that
    one rebuilt from the same trials fits nothing again; by default a schedule of its own that
    fits inside suggest. A settings dict that still holds the deprecated key ``blas_threads``
    sets the cap when ``blas_threads`` is left at 1 (with a DeprecationWarning).
    """

    def __init__(
        self,
        bounds: Sequence[tuple[float, float]] | ArrayLike | None = None,
        seed: int | np.random.Generator = 0,
        settings: Settings | Mapping[str, Any] | None = None,
        initial_points: ArrayLike | None = None,
        *,
        parameters: Sequence[Mapping[str, Any] | Parameter] | None = None,
        direction: str = "maximize",
        blas_threads: int | BlasThreads | None = 1,
        fits: FitSchedule | None = None,
    ) -> None:
        moved, threads = moved_blas_threads(settings)  # the deprecated settings key, if given
        self.space = ParameterSpace(bounds, parameters)
        self.settings = Settings.coerce(settings)
        if isinstance(blas_threads, BlasThreads):
            self._blas = blas_threads  # shared with other optimizers (a server's)
        else:
            self._blas = BlasThreads(threads if moved and blas_threads == 1 else blas_threads)
        # When the hyperparameters are fitted and where, and the fits made (its own, or a
        # server's: deferred fits, a shared cache).
        self.fits = FitSchedule() if fits is None else fits
        self.fits.bind(self, self._blas)
        if direction not in DIRECTIONS:
            raise ValueError(f"direction must be one of {DIRECTIONS}, got {direction!r}")
        self.direction = direction
        # Inside, rewards are maximised: a minimised value is told, and shown, negated back.
        self._sign = 1.0 if direction == "maximize" else -1.0
        d = self.space.dim
        self._D = self.space.unit_dim  # the model's unit-box coordinates (d without choices)
        widths = self.settings.widths
        if isinstance(widths, tuple) and len(widths) != d:
            raise ValueError(
                f"setting 'widths' has {len(widths)} values but there are {d} parameters: "
                "give one width per parameter, or a single number"
            )
        if isinstance(seed, np.random.Generator):
            self._seed = int(seed.integers(2**63 - 1))
        elif isinstance(seed, int | np.integer) and not isinstance(seed, bool):
            self._seed = int(seed)
        else:
            raise ValueError(f"seed must be an int or a numpy Generator, got {seed!r}")
        self._user_initial = initial_points is not None
        # The user's initial points as given, handed out as they are (a log scale's round trip
        # through the unit box would change their last digits); None on a plain float space,
        # whose round trip is exact enough and whose trials stay as they always were.
        self._initial_x: NDArray[np.float64] | None = None
        if initial_points is not None:
            points = np.asarray(initial_points, dtype=float)
            if points.size == 0:
                self._initial = np.empty((0, self._D))
            else:
                self._initial = self.space.validate(points, "initial point")
                if not self.space.plain:
                    rows = points.reshape(self._initial.shape[0], -1)
                    self._initial_x = np.clip(rows, self.space.low, self.space.high)
        else:
            self._initial = self._initial_design()
        self._U = np.empty((0, self._D))
        self._r = np.empty(0)  # the rewards the model uses (maximised; failures: the worst)
        self._told = np.empty(0)  # the values told, maximised (nan: a failed trial)
        self._P = np.empty((0, self._D))
        self._cached: tuple[tuple[int, bytes, int | None], _Model] | None = None
        # (key, the GP on the told trials, its noise model: noise_model "heteroscedastic")
        self._told_gp: (
            tuple[tuple[int, float, float, bytes], GaussianProcess, NoiseModel | None] | None
        ) = None
        self._repeat_check: tuple[int, bool] | None = None  # (n_told, _deterministic())
        self._stall_check: tuple[tuple[int, bytes], int] | None = None  # (key, _stalled())
        self._stagnation_check: tuple[tuple[int, float, float, bytes], int] | None = None
        self._deadline: float | None = None  # of the search under way (search_seconds)
        self._timed_out = False
        self._unexplored_check: tuple[tuple[int, bytes], bool] | None = None
        self._probe_points: NDArray[np.float64] | None = None

    # ---- state -------------------------------------------------------------------------

    @property
    def n_told(self) -> int:
        """Gives the number of told trials."""
        return int(self._r.shape[0])

    @property
    def dim(self) -> int:
        """Gives the number of parameters d."""
        return self.space.dim

    def tell(self, x: ArrayLike, reward: float) -> None:
        """Stores a trial's reward; any point inside the bounds, suggested or not."""
        u = self.space.validate(x, "x")
        if u.shape[0] != 1:
            raise ValueError(f"tell takes one point of shape ({self.dim},), got {np.shape(x)}")
        if isinstance(reward, bool) or not isinstance(reward, int | float | np.number):
            raise ValueError(f"reward must be a finite number, got {reward!r}")
        value = float(reward)
        if not math.isfinite(value):
            raise ValueError(
                f"reward is {value}: a completed trial needs a finite reward "
                "(report a failed episode as failed instead)"
            )
        if abs(value) > MAX_REWARD:
            raise ValueError(
                f"reward {value:g} is beyond ±{MAX_REWARD:g}, where the model's arithmetic "
                "overflows: rescale the rewards"
            )
        self._store(u, self._sign * value)

    def fail(self, x: ArrayLike) -> None:
        """Stores a failed trial (an episode that crashed, a policy that was unsafe): the model
        counts it as the worst reward told so far at its point (0 while nothing is told), so
        the search moves away from it and never hands the same point out again for nothing."""
        u = self.space.validate(x, "x")
        if u.shape[0] != 1:
            raise ValueError(f"fail takes one point of shape ({self.dim},), got {np.shape(x)}")
        self._store(u, math.nan)

    def _store(self, u: NDArray[np.float64], value: float) -> None:
        """Appends a told point (1, D) with its maximised value (nan: failed)."""
        self._U = np.vstack([self._U, u])
        self._told = np.append(self._told, value)
        failed = np.isnan(self._told)
        if failed.any():
            worst = float(np.min(self._told[~failed])) if (~failed).any() else 0.0
            self._r = np.where(failed, worst, self._told)
        else:
            self._r = np.append(self._r, value)
        match = self._find(self._P, u[0])
        if match is not None:
            self._P = np.delete(self._P, match, axis=0)

    @property
    def n_failed(self) -> int:
        """Gives the number of failed trials told (`fail`)."""
        return int(np.count_nonzero(np.isnan(self._told)))

    def set_pending(self, X: ArrayLike) -> None:
        """Replaces the pending points (asked, not told) that the GP conditions on as believers."""
        points = np.asarray(X, dtype=float)
        if points.size == 0:
            self._P = np.empty((0, self._D))
            return
        self._P = self.space.validate(points, "pending point")

    def ask(self) -> NDArray[np.float64]:
        """Gives the next point to try (d,) and marks it pending."""
        s = self.suggest()
        self._P = np.vstack([self._P, self.space.validate(s.x, "x")])
        return s.x.copy()

    # ---- model ---------------------------------------------------------------------------

    @property
    def max_width(self) -> float:
        """Gives the cap of the fitted widths in box lengths: the setting, else min(1, √(d/6))."""
        width = self.settings.max_width
        return default_max_width(self._D) if width is None else width

    @property
    def kappa(self) -> float:
        """Gives κ of the merit M = μ + κσ now: the setting, grown with the told trials when
        ``kappa_growth`` > 0 as κ √(1 + g log(N / n0)), N ≥ n0 the told trials and n0 the
        initial design's size (at least 1), so σ counts for more the longer a search runs; with
        ``kappa_clock`` "stagnation" as κ √(1 + g log(max(1, S / n0))) instead, S the told
        trials since the search last made progress (`_stagnation`): the trials clock restarted
        at each progress, so a search that keeps making progress keeps κ, and after progress
        the search refines for n0 trials at κ as it explored for n0 before the growth began; and
        grown further while the search stays on one mode when ``kappa_stall`` > 0, by
        √(1 + g_s max(0, m - W) / W) with m the trailing trials within one width of the last
        one (`_stalled`) and W = EXPLOIT_WINDOW, so that σ elsewhere wins in the end."""
        s = self.settings
        kappa = s.kappa
        if s.kappa_growth > 0.0:
            n0 = max(1, self._initial.shape[0])
            if s.kappa_clock == "stagnation":
                growth = math.log(max(1.0, self._stagnation() / n0))
            else:
                growth = math.log(max(1.0, self.n_told / n0))
            kappa *= math.sqrt(1.0 + s.kappa_growth * growth)
        if s.kappa_stall > 0.0:
            excess = max(0, self._stalled() - EXPLOIT_WINDOW) if self._unexplored() else 0
            kappa *= math.sqrt(1.0 + s.kappa_stall * excess / EXPLOIT_WINDOW)
        return kappa

    def _unexplored(self) -> bool:
        """Gives whether the box has a region the model has not seen that the trials could
        afford to look at: the box holds no more corners (2^d) and cells of one width (∏ 1/ℓ)
        than there are told trials, and some probe point (the corners, up to 64 of them, the
        face centres and 64 Sobol points) has σ above UNEXPLORED σa. Cached per number of told
        trials and fit."""
        widths = self._hyperparameters().widths
        key = (self.n_told, widths.tobytes())
        if self._unexplored_check is not None and self._unexplored_check[0] == key:
            return self._unexplored_check[1]
        cells = max(2.0**self._D, float(np.prod(1.0 / np.minimum(widths, 1.0))))
        if cells > self.n_told:
            # More corners, or cells of one width, than trials: covering the box is beyond the
            # budget, and the search does better refining what it has found (levy10, hartmann6).
            self._unexplored_check = (key, False)
            return False
        self._model()  # builds the GP on the told trials alone (no believers): _told_gp
        assert self._told_gp is not None
        gp = self._told_gp[1]
        _, var = gp.mean_var(self._probes() / widths)
        answer = bool(np.max(var) > (UNEXPLORED * gp.amplitude) ** 2)
        self._unexplored_check = (key, answer)
        return answer

    def _probes(self) -> NDArray[np.float64]:
        """Gives the fixed probe points of `_unexplored` (P, d) in the unit box."""
        if self._probe_points is None:
            d = self._D
            rng = np.random.default_rng([self._seed, 4])
            if d <= 6:
                corners = (np.arange(2**d)[:, None] >> np.arange(d)) & 1
            else:
                corners = rng.integers(0, 2, (64, d))
            faces = np.full((2 * d, d), 0.5)
            faces[np.arange(d), np.arange(d)] = 0.0
            faces[d + np.arange(d), np.arange(d)] = 1.0
            sobol = qmc.Sobol(d, scramble=True, seed=rng).random_base2(6)
            self._probe_points = np.vstack([corners.astype(float), faces, sobol])
        return self._probe_points

    def _stagnation(self) -> int:
        """Gives S, the number of told trials after the last one that made progress: that
        raised the best posterior mean at the told points before it by more than the fitted
        noise σs (μ and σs of the GP on every told trial, no believers; the design's trials
        never count as progress, so S = N - n0 when no later trial made any). μ, not the told
        reward, so that a lucky draw of noise is not taken for progress. Cached per number of
        told trials and fit."""
        n0 = self._initial.shape[0]
        if self.n_told <= n0:
            return 0
        self._model()  # builds the GP on the told trials alone (no believers): _told_gp
        assert self._told_gp is not None
        key, gp, _ = self._told_gp
        if self._stagnation_check is not None and self._stagnation_check[0] == key:
            return self._stagnation_check[1]
        if gp.n == self.n_told:
            mean = gp.t - gp.noise_var * gp.alpha  # μ at a stored point, exactly
        else:  # beyond max_exact: the GP holds a subset of the told trials
            mean, _ = gp.mean_var(self._U / self._hyperparameters().widths)
        best = np.maximum.accumulate(np.concatenate([[-np.inf], mean]))  # best[k]: first k
        earlier = best[n0:-1]  # (N - n0,) the best before each trial after the design
        progress = np.flatnonzero(mean[n0:] > earlier + gp.noise)
        last = n0 + int(progress[-1]) + 1 if progress.size else n0  # trials up to it
        stagnation = self.n_told - last
        self._stagnation_check = (key, stagnation)
        return stagnation

    def _stalled(self) -> int:
        """Gives m, the number of trailing model-chosen trials that lie within one width
        (whitened distance ≤ 1) of the last told trial and none of which beat the best reward
        before it by more than the fitted noise σs: how long the search has stayed on one mode
        without progress. Cached per number of told trials and fit."""
        chosen = self.n_told - self._initial.shape[0]
        if chosen <= 1:
            return max(0, chosen)
        widths = self._hyperparameters().widths
        key = (self.n_told, widths.tobytes())
        if self._stall_check is not None and self._stall_check[0] == key:
            return self._stall_check[1]
        recent = self._U[-chosen:] / widths  # (chosen, d) whitened
        far = np.linalg.norm(recent - recent[-1], axis=1) > 1.0
        # A trial that beat every earlier one by more than the noise σs is progress, not a
        # stall: a noise-free search refining its optimum keeps doing so.
        hyper = self._hyperparameters()
        targets = self._targets(self._r, warped=hyper.warped)
        sigma = hyper.noise * float(
            targets.reward_slope(targets.to_model(np.max(self._r, keepdims=True)))[0]
        )
        earlier = np.maximum.accumulate(self._r)[-chosen - 1 : -1]  # (chosen,)
        progress = self._r[-chosen:] > earlier + sigma
        hits = np.flatnonzero((far | progress)[::-1])
        m = int(hits[0]) if hits.size else chosen
        self._stall_check = (key, m)
        return m

    def search_state(self) -> tuple[str, str]:
        """Gives (state, sentence): EXPLOITING when the merit far from the data (the prior mean
        plus κσa) is below the best told reward and the last EXPLOIT_WINDOW told trials lie
        within one width of each other, so no unexplored point can win until σ grows there;
        else EXPLORING. The sentence says why, in reward units."""
        if self.n_told < self._initial.shape[0] + EXPLOIT_WINDOW or self.n_told < 2:
            return EXPLORING, "too few trials told to tell"
        with self._blas.limit():
            model = self._model()
        far = self._far_merit(model)
        best = float(np.max(self._r))
        shown_far, shown_best = self._sign * far, self._sign * best  # the user's units
        Z = self._U[-EXPLOIT_WINDOW:] / model.hyper.widths  # (w, d) whitened
        spread = float(np.max(np.linalg.norm(Z[:, None, :] - Z[None, :, :], axis=2)))
        if far < best and spread <= 1.0:
            return EXPLOITING, (
                f"the merit far from the data ({shown_far:.4g}) is {self._worse} the best told "
                f"{self._noun} ({shown_best:.4g}) and the last {EXPLOIT_WINDOW} trials lie "
                f"within {spread:.2g} widths of each other: the search refines one mode, and "
                "no unexplored region can win until its σ grows"
            )
        return EXPLORING, (
            f"the merit far from the data ({shown_far:.4g}) "
            + ("reaches" if far >= best else f"is {self._worse}")
            + f" the best told {self._noun} ({shown_best:.4g}); the last {EXPLOIT_WINDOW} "
            f"trials span {spread:.2g} widths"
        )

    @property
    def _worse(self) -> str:
        return "below" if self._sign > 0 else "above"

    @property
    def _noun(self) -> str:
        return "reward" if self._sign > 0 else "value"

    def model_hyperparameters(self) -> ModelHyperparameters:
        """Gives the model's σa, σs (reward units; at the best told reward when the GP models
        warped rewards, ``warped``), widths (unit box), m, κ and M at infinity, and how many told
        trials the fit in use came from. Computes the fit the schedule wants first, unless the
        schedule defers it (`FitSchedule`)."""
        with self._blas.limit():
            model = self._model()
        scale = self._reward_scale(model)
        a = model.hyper.amplitude * scale
        if model.targets.warp is None:
            far = model.targets.offset + self.kappa * a
        else:
            far = self._far_merit(model)
        return ModelHyperparameters(
            amplitude=float(a),
            noise=float(model.hyper.noise * scale),
            widths=tuple(float(w) for w in model.hyper.widths),
            max_step=self.settings.max_step,
            kappa=self.kappa,
            merit_at_infinity=float(self._sign * far),
            fitted_trials=self.fits.in_use(),
            warped=bool(model.hyper.warped),
            noise_prior="flat" if model.hyper.flat_noise else "lognormal",
        )

    @property
    def hyperparameters(self) -> dict[str, Any]:
        """Gives `model_hyperparameters()` as a dict (its JSON form, widths a list)."""
        return self.model_hyperparameters().to_dict()

    def predict(self, X: ArrayLike) -> Posterior:
        """Gives μ, σ and the merit (reward units) at points X (n, d), pending ones included."""
        U = self.space.validate(X, "X")
        with self._blas.limit():
            model = self._model()
            Z = U / model.hyper.widths
            mean, var = model.gp.mean_var(Z)
            noise = self._noise_at(model, Z, mean)
        result = dataclasses.replace(self._posterior(model, mean, var), noise=noise)
        if self._sign > 0:
            return result
        # Minimised: μ in the user's units, and the merit the lower bound μ - κσ.
        return Posterior(mean=-result.mean, std=result.std, merit=-result.merit, noise=noise)

    def _noise_at(
        self, model: _Model, Z: NDArray[np.float64], mean: NDArray[np.float64]
    ) -> NDArray[np.float64]:
        """Gives σs (q,) at whitened points Z, in reward units (through a warp, at μ): the
        second GP's σs(x) with noise_model "heteroscedastic", else the one σs."""
        if model.noise is None:
            noise = np.full(Z.shape[0], model.hyper.noise)
        else:
            noise = np.sqrt(model.noise.variance(Z))
        targets = model.targets
        if targets.warp is None:
            return targets.scale * noise
        return targets.reward_slope(mean) * noise

    def recommend(self) -> Recommendation:
        """Gives the point to deploy: the told point of the best posterior mean (the highest,
        or the lowest when minimising), with its μ ± σ in the user's units. With noisy returns
        the best told trial is often a lucky draw; μ averages the trials around it."""
        if self.n_told == 0 or self.n_failed == self.n_told:
            raise ValueError("nothing to recommend: no trial with a reward has been told")
        ok = np.flatnonzero(~np.isnan(self._told))
        with self._blas.limit():
            model = self._model()
            mean, var = model.gp.mean_var(self._U[ok] / model.hyper.widths)
        best = int(np.argmax(mean))
        index = int(ok[best])
        there = self._posterior(model, mean[best : best + 1], np.maximum(var[best : best + 1], 0.0))
        return Recommendation(
            x=self.space.from_unit(self._U[index][None, :])[0],
            mean=self._sign * float(there.mean[0]),
            std=float(there.std[0]),
            index=index,
            told=self._sign * float(self._told[index]),
        )

    def suggest(self) -> Suggestion:
        """Gives the next trial: an initial point, else the best mode of the merit (Alg. 1).

        The search is anytime: past ``search_seconds`` it stops with the best mode found so
        far, and the suggestion says so (``complete`` is False)."""
        self._start_clock()
        with self._blas.limit():
            s = self._suggest()
        return s if not self._timed_out else dataclasses.replace(s, complete=False)

    def _start_clock(self) -> None:
        self._deadline = time.monotonic() + self.settings.search_seconds
        self._timed_out = False

    def suggest_batch(self, k: int) -> list[Suggestion]:
        """Gives the next k trials, each chosen with the ones before it pending (believers).

        The first is what ``suggest`` gives. Later ones are GP-BUCB picks without k searches:
        the modes one search reached are the candidates, and each pick is the best of them
        under the GP with the earlier picks as believers (σ has collapsed at those; see
        ``_pick``); a new search, on the merit with every believer so far, runs only when each
        candidate has been picked. The state is unchanged afterwards: nothing is marked pending.
        """
        if isinstance(k, bool) or not isinstance(k, int | np.integer) or k < 1:
            raise ValueError(f"k must be an integer >= 1, got {k!r}")
        saved = self._P
        self._start_clock()
        picks: list[Suggestion] = []
        candidates = np.empty((0, self._D))  # unit box, modes of the first search
        try:
            with self._blas.limit():
                for _ in range(int(k)):
                    initial = self._next_initial()
                    if initial is not None:
                        u = initial
                    else:
                        model = self._model()
                        chosen = self._P[saved.shape[0] :]
                        if candidates.shape[0] == 0:
                            rng = self._rng()
                            candidates = self._modes(model, self._starts(model, rng))
                            best = self._distinct(model, candidates, rng)
                            candidates = np.vstack([best[None, :], candidates[1:]])
                            chosen = chosen[:0]  # a new search: its best mode is the pick
                        u, candidates = self._pick(model, candidates, chosen)
                        if chosen.shape[0] and self.settings.no_pending_repeats:
                            # A reclimb can end beside an earlier pick (a near-repeat on a
                            # flat top): move it off, as a first pick is (_distinct).
                            u = self._distinct(
                                model, np.vstack([u[None, :], candidates]), self._rng()
                            )
                        if not self.space.plain:
                            u = self._runnable(
                                model, np.vstack([u[None, :], candidates]), self._rng()
                            )
                    picks.append(self._explain(u, initial=initial is not None))
                    self._P = np.vstack([self._P, u[None, :]])
        finally:
            self._P = saved
        if self._timed_out:
            return [dataclasses.replace(p, complete=False) for p in picks]
        return picks

    def _pick(
        self, model: _Model, candidates: NDArray[np.float64], chosen: NDArray[np.float64]
    ) -> tuple[NDArray[np.float64], NDArray[np.float64]]:
        """Gives the next pick of a batch and the candidates left (all but the one taken, if any).

        Without earlier picks (`chosen` empty) it is the search's best mode, as suggest gives.
        Else it is the candidate of highest merit under the model, which has the earlier picks
        as believers, climbed again (RECLIMB_ITERATIONS steps, on that merit) when it is on an
        earlier pick's hill (closer to it than the merge radius or the search's tolerance, in
        widths: σ collapsed there, and the best point is beside it). When even the best
        candidate is below the merit at an earlier pick by more than BATCH_SLACK σa (every start
        climbed to modes now covered by believers), the climb starts from that pick instead.
        """
        if chosen.shape[0] == 0:
            return candidates[0], candidates[1:]
        widths = model.hyper.widths
        mean, var = model.gp.mean_var(np.vstack([candidates, chosen]) / widths)
        values = merit(mean, np.sqrt(var), self.kappa)
        n = candidates.shape[0]
        best, known = int(np.argmax(values[:n])), int(np.argmax(values[n:]))
        if values[best] < values[n + known] - BATCH_SLACK * model.gp.amplitude:
            # No candidate is taken, so none is used up.
            return self._modes(model, chosen[known][None, :], RECLIMB_ITERATIONS)[0], candidates
        rest = np.delete(candidates, best, axis=0)
        u = candidates[best]
        # Within the merge radius of an earlier pick a candidate is on that pick's hill (as a
        # merged start is), where the believer collapsed σ: climb it away from there.
        same_hill = max(self.settings.tolerance, self.settings.merge_radius)
        if np.min(np.linalg.norm((chosen - u) / widths, axis=1)) < same_hill:
            u = self._modes(model, u[None, :], RECLIMB_ITERATIONS)[0]
        return u, rest

    def _modes(
        self, model: _Model, starts: NDArray[np.float64], iterations: int | None = None
    ) -> NDArray[np.float64]:
        """Gives the modes (S, d) reached from the starts (unit box), best merit first, after
        at most `iterations` steps (the setting's max_iterations by default)."""
        widths = model.hyper.widths
        s = self.settings
        modes = mode_search(
            model.gp,
            starts / widths,
            1.0 / widths,  # the unit box in whitened coordinates
            kappa=self.kappa,
            max_step=s.max_step,
            tolerance=s.tolerance,
            max_iterations=s.max_iterations if iterations is None else iterations,
            expansions=s.expansions,
            merge_radius=s.merge_radius,
            terms=BoundTerms(model.gp, s.max_step),
            deadline=self._deadline,
        )
        self._timed_out = self._timed_out or modes.timed_out
        # Merged starts stopped on the way up a hill that a start of higher merit climbed on:
        # never first, and good places for a batch's later picks to climb from (_pick).
        order = np.argsort(-modes.merit, kind="stable")
        return np.clip(modes.z[order] * widths, 0.0, 1.0)

    def _suggest(self) -> Suggestion:
        """Gives the next trial (the work of suggest)."""
        initial = self._next_initial()
        if initial is not None:
            return self._explain(initial, initial=True)
        model = self._model()
        rng = self._rng()
        modes = self._modes(model, self._starts(model, rng))
        u = self._distinct(model, modes, rng)
        if not self.space.plain:
            u = self._runnable(model, np.vstack([u[None, :], modes]), rng)
        return self._explain(u, initial=False)

    def _runnable(
        self, model: _Model, candidates: NDArray[np.float64], rng: np.random.Generator
    ) -> NDArray[np.float64]:
        """Gives the best runnable point (integers rounded, choices one-hot) of the relaxed
        candidates (S, D), the first one preferred, that is neither pending nor failed: a point
        the search reached in the relaxed box may round to one a worker is already running.
        When every candidate rounds to such a point, random runnable points are tried, then the
        first candidate's rounding is given as it is (a space with fewer points than workers)."""
        snapped = self.space.snap(candidates)
        snapped = np.vstack([self._discrete_ascent(model, snapped[0]), snapped])
        busy = np.vstack([self._P, self._U[np.isnan(self._told)]])  # pending, and failed
        if busy.shape[0] == 0:
            return snapped[0]

        def free_of(points: NDArray[np.float64]) -> NDArray[np.float64]:
            gaps = np.max(np.abs(points[:, None, :] - busy[None, :, :]), axis=2)  # (S, B)
            return points[np.min(gaps, axis=1) > SAME_POINT]

        free = free_of(snapped)
        if free.shape[0] == 0:
            free = free_of(self.space.snap(rng.random((64, self._D))))
            if free.shape[0] == 0:
                return snapped[0]
        if np.max(np.abs(free[0] - snapped[0])) <= SAME_POINT:
            return free[0]
        mean, var = model.gp.mean_var(free / model.hyper.widths)
        return free[int(np.argmax(merit(mean, np.sqrt(var), self.kappa)))]

    def _discrete_ascent(self, model: _Model, u: NDArray[np.float64]) -> NDArray[np.float64]:
        """Gives the runnable point reached from the runnable u (D,) by moving one integer or
        choice parameter at a time to the value of highest merit (`ParameterSpace.neighbours`),
        until no move raises the merit (at most DISCRETE_PASSES moves): the relaxed search sees
        a choice only through the cube between its one-hot vertices, and rounding its mode may
        land beside the best vertex."""
        widths = model.hyper.widths

        def merits(points: NDArray[np.float64]) -> NDArray[np.float64]:
            mean, var = model.gp.mean_var(points / widths)
            return merit(mean, np.sqrt(var), self.kappa)

        best, value = u, float(merits(u[None, :])[0])
        for _ in range(DISCRETE_PASSES):
            around = self.space.neighbours(best)
            if around.shape[0] == 0:
                break
            values = merits(around)
            k = int(np.argmax(values))
            if values[k] <= value:
                break
            best, value = around[k], float(values[k])
        return best

    def _deterministic(self) -> bool:
        """Gives whether the told rewards look deterministic: some point was told more than
        once, every point told more than once got the same reward each time (to 1e-12 of its
        size), and no two different points got exactly the same reward. The last guards
        rewards that are clipped or rounded (noise clipped at 1 gives the top reward again and
        again, wherever it is told). Cached per number of told trials."""
        if self._repeat_check is not None and self._repeat_check[0] == self.n_told:
            return self._repeat_check[1]
        _, group, counts = np.unique(
            np.round(self._U / SAME_POINT), axis=0, return_inverse=True, return_counts=True
        )
        group = group.ravel()
        repeated = counts[group] > 1
        answer = False
        if repeated.any():
            r, g = self._r[repeated], group[repeated]
            low = np.full(counts.shape[0], np.inf)
            high = np.full(counts.shape[0], -np.inf)
            np.minimum.at(low, g, r)
            np.maximum.at(high, g, r)
            told = np.unique(g)
            same = bool(np.all(high[told] - low[told] <= 1e-12 * (1.0 + np.abs(high[told]))))
            first = np.zeros(counts.shape[0])
            first[group[::-1]] = self._r[::-1]  # one reward per distinct point
            answer = same and np.unique(first).shape[0] == counts.shape[0]
        self._repeat_check = (self.n_told, answer)
        return answer

    def _distinct(
        self, model: _Model, modes: NDArray[np.float64], rng: np.random.Generator
    ) -> NDArray[np.float64]:
        """Gives the first of the modes (S, d), best first, unless it repeats a point it must
        not (`_avoided`): then the best, by merit, of the other modes and of the points on
        rings of RING_RADII widths around it (axis and random directions, clipped to the box)
        that repeat none.

        A mode within SAME_MODE widths of such a point is a repeat. A told point is avoided
        only once the rewards have shown that a repeat teaches nothing (``no_repeats``,
        `_deterministic`): on noisy rewards, asking the best point again is how the merit
        refines its mean there. A pending point is avoided while it runs
        (``no_pending_repeats``): its reward is on its way, and a second worker on the same
        point would learn it twice at once. A failed point (`fail`) is always avoided,
        whatever the settings: trying it again would fail again, and a study whose every
        episode fails must still move on.
        """
        avoided = self._avoided()
        if avoided.shape[0] == 0:
            return modes[0]
        widths = model.hyper.widths
        told = avoided / widths  # (N, d) whitened

        def fresh(points: NDArray[np.float64]) -> NDArray[np.bool_]:
            gaps = squared_distances(points / widths, told)  # (S, N), whitened
            return np.min(gaps, axis=1) > SAME_MODE**2

        ok = fresh(modes)
        if ok[0]:
            return modes[0]
        d = self._D
        directions = np.vstack([np.eye(d), -np.eye(d), rng.standard_normal((RING_DIRECTIONS, d))])
        directions /= np.linalg.norm(directions, axis=1, keepdims=True)
        ring = np.vstack(
            [np.clip(modes[0] + r * directions * widths, 0.0, 1.0) for r in RING_RADII]
        )
        candidates = np.vstack([modes[ok], ring[fresh(ring)]])
        if candidates.shape[0] == 0 and self.n_failed:
            anywhere = rng.random((64, d))
            candidates = anywhere[fresh(anywhere)]
        if candidates.shape[0] == 0:
            return modes[0]
        mean, var = model.gp.mean_var(candidates / widths)
        return candidates[int(np.argmax(merit(mean, np.sqrt(var), self.kappa)))]

    def _avoided(self) -> NDArray[np.float64]:
        """Gives the points (M, d) in the unit box that a mode must not repeat (`_distinct`):
        the told ones once the rewards look deterministic (``no_repeats``), else the failed
        ones; and the pending ones (``no_pending_repeats``), a batch's earlier picks included."""
        s = self.settings
        repeats = s.no_repeats and self._deterministic()
        told = self._U if repeats else self._U[np.isnan(self._told)]
        if not s.no_pending_repeats or self._P.shape[0] == 0:
            return told
        return np.vstack([told, self._P])

    # ---- Algorithm 1's pieces ----------------------------------------------------------

    def _rng(self) -> np.random.Generator:
        """Gives the Generator of this state: the same told/pending counts, the same draws."""
        return np.random.default_rng([self._seed, self.n_told, self._P.shape[0]])

    def _initial_design(self) -> NDArray[np.float64]:
        """Gives the initial design (n_initial, D) in the unit box, runnable (`snap`)."""
        d = self.dim
        s = self.settings
        n = s.n_initial if s.n_initial is not None else (4 if d == 1 else min(10, 2 * d + 2))
        if n == 0:
            return np.empty((0, self._D))
        if s.initial_design == "equispaced":
            if d != 1 or not self.space.plain:
                raise ValueError(
                    "initial_design 'equispaced' is defined for one float parameter (the "
                    f"paper's 1-D benchmark) but there are {d} parameters: use 'sobol'"
                )
            return ((np.arange(n) + 0.5) / n)[:, None]  # cell midpoints, symmetric in [0, 1]
        sobol = qmc.Sobol(self._D, scramble=True, seed=np.random.default_rng([self._seed, 1]))
        return self.space.snap(sobol.random_base2(max(0, math.ceil(math.log2(n))))[:n])

    def _next_initial(self) -> NDArray[np.float64] | None:
        """Gives the first initial point neither told nor pending, or None."""
        if not self._user_initial and self.n_told >= self._initial.shape[0]:
            return None  # enough trials: the design is skipped
        for u in self._initial:
            if self._find(self._U, u) is None and self._find(self._P, u) is None:
                return u
        return None

    @staticmethod
    def _find(points: NDArray[np.float64], u: NDArray[np.float64]) -> int | None:
        """Gives the index of the first row of points equal to u within SAME_POINT, or None."""
        if points.shape[0] == 0:
            return None
        hits = np.flatnonzero(np.max(np.abs(points - u), axis=1) <= SAME_POINT)
        return int(hits[0]) if hits.size else None

    def _targets(self, r: NDArray[np.float64], *, warped: bool = False) -> Targets:
        """Gives the map of rewards to model units: unchanged, or (``standardize``) warped when
        the fit chose the warp, then shifted by the prior mean (the lowest or the mean told
        reward) and divided by their spread."""
        return model_targets(r, warped=warped, **self._target_options())

    def _target_options(self) -> dict[str, Any]:
        """Gives `model_targets`'s options from the settings (all but the rewards and warped)."""
        s = self.settings
        return {
            "standardize": s.standardize,
            "prior_mean": s.prior_mean,
            "tail": s.warping == "tail",
        }

    def _posterior(
        self, model: _Model, mean: NDArray[np.float64], var: NDArray[np.float64]
    ) -> Posterior:
        """Gives μ, σ and the merit in reward units of the GP's mean and variance (model
        units). Through a warp, μ is the inverse image of the warped mean (the predictive
        median), the merit the same quantile of the reward as the warped merit, and σ the
        merit's distance from μ over κ, so that M = μ + κσ still holds (its local scale where
        κ = 0)."""
        targets, std = model.targets, np.sqrt(var)
        if targets.warp is None:
            return posterior(targets.offset + targets.scale * mean, targets.scale * std, self.kappa)
        kappa = self.kappa
        mu = targets.to_reward(mean)
        if kappa == 0.0:
            return Posterior(mean=mu, std=targets.reward_slope(mean) * std, merit=mu)
        upper = targets.to_reward(mean + kappa * std)
        return Posterior(mean=mu, std=(upper - mu) / kappa, merit=upper)

    def _far_merit(self, model: _Model) -> float:
        """Gives the merit far from every trial (reward units): the prior mean plus κσa."""
        far = self.kappa * model.hyper.amplitude
        if model.targets.warp is None:
            return model.targets.offset + far * model.targets.scale
        return float(model.targets.to_reward(np.array([far]))[0])

    def _reward_scale(self, model: _Model) -> float:
        """Gives dr/dt at the best told reward: model units to reward units there."""
        targets = model.targets
        if targets.warp is None:
            return targets.scale
        best = targets.to_model(np.max(self._r, keepdims=True))
        return float(targets.reward_slope(best)[0])

    def _hyperparameters(self) -> Hyperparameters:
        """Gives the hyperparameters: fixed ones as set, the others fitted on the schedule."""
        s = self.settings
        d = self._D
        fixed_widths = self._fixed_widths()
        fitted = self.fits.fitted()
        if fitted is None:
            t = self._targets(self._r).to_model(self._r)
            rms = float(np.sqrt(np.mean(t**2))) if t.size else 0.0
            guess = default_hyperparameters(d, rms if rms > 0.0 else 1.0, self.max_width)
            return Hyperparameters(
                amplitude=s.amplitude if s.amplitude is not None else guess.amplitude,
                noise=s.noise if s.noise is not None else guess.noise,
                widths=fixed_widths if fixed_widths is not None else guess.widths,
            )
        return fitted

    def _fixed_widths(self) -> NDArray[np.float64] | None:
        """Gives the widths the settings fix (d,), or None when they are fitted."""
        widths = self.settings.widths
        if widths is None:
            return None
        per_parameter = np.broadcast_to(np.asarray(widths, dtype=float), (self.dim,))
        return self.space.expand(per_parameter).copy()

    def _fit_call(self, size: int) -> functools.partial[Hyperparameters]:
        """Gives the fit on the first `size` told trials as a call on copies of its inputs."""
        s = self.settings
        fixed_widths = self._fixed_widths()
        U, r = self._U[:size].copy(), self._r[:size].copy()
        rng = np.random.default_rng([self._seed, 2, size])
        if size > s.fit_max_points:
            keep = np.sort(rng.choice(size, s.fit_max_points, replace=False))
            U, r = U[keep], r[keep]
        options: dict[str, Any] = {
            "amplitude": s.amplitude,
            "noise": s.noise,
            "widths": fixed_widths,
            "rng": rng,
            "restarts": s.fit_restarts,
            "max_width": self.max_width,
            "kernel": s.kernel,
            "min_noise": s.min_noise,
            "seconds": s.fit_seconds,
            "cache": self.fits.cache,
        }
        choose_noise = s.noise_prior == "adaptive"
        if s.warping != "none" and s.standardize:
            # Two fits, the plain and the warped GP, and the better explanation of r is kept;
            # then, with noise_prior "adaptive", the better of two noise priors for it.
            warp_fit = functools.partial(
                fit_choosing_warp,
                U,
                r,
                prior_mean=s.prior_mean,
                tail=s.warping == "tail",
                choose_noise=choose_noise,
                noiseless_max_width=s.noiseless_max_width,
                **options,
            )
            return self._heteroscedastic(warp_fit, U, r, options)
        t = self._targets(r).to_model(r)
        if choose_noise:
            fit = functools.partial(
                fit_choosing_noise, U, t, noiseless_max_width=s.noiseless_max_width, **options
            )
        else:
            fit = functools.partial(fit_hyperparameters, U, t, **options)
        return self._heteroscedastic(fit, U, r, options)

    def _heteroscedastic(
        self,
        fit: functools.partial[Hyperparameters],
        U: NDArray[np.float64],
        r: NDArray[np.float64],
        options: dict[str, Any],
    ) -> functools.partial[Hyperparameters]:
        """Gives the fit, followed with noise_model "heteroscedastic" by a refit of σa and the
        widths under σs(x) (`fit_heteroscedastic`); the fit itself otherwise."""
        s = self.settings
        if s.noise_model != "heteroscedastic":
            return fit
        return functools.partial(
            fit_heteroscedastic,
            fit,
            U,
            r,
            targets=self._target_options(),
            noiseless_max_width=s.noiseless_max_width,
            **{k: v for k, v in options.items() if k not in ("noise", "rng", "restarts")},
        )

    def _model(self) -> _Model:
        """Gives the GP on the told trials plus the pending believers (cached per state)."""
        hyper = self._hyperparameters()  # a fit due now is computed first: the key names it
        key = (self.n_told, self._P.tobytes(), self.fits.in_use())
        if self._cached is None or self._cached[0] != key:
            self._cached = (key, self._build_model(hyper))
        return self._cached[1]

    def _build_model(self, hyper: Hyperparameters) -> _Model:
        """Gives a new GP with the hyperparameters on the told trials plus the believers."""
        targets = self._targets(self._r, warped=hyper.warped)
        t = targets.to_model(self._r)
        Y = self._U / hyper.widths  # (N, d) whitened
        stored = np.arange(self.n_told)
        if self.n_told > self.settings.max_exact:
            # Past max_exact trials, a subset of data (offset and scale still use them all).
            rng = np.random.default_rng([self._seed, 3, self.n_told])
            stored = select_subset(self._U, self._r, hyper.widths, self.settings.max_exact, rng)
            Y, t = Y[stored], t[stored]
        key = (self.n_told, hyper.amplitude, hyper.noise, hyper.widths.tobytes())
        if self._told_gp is None or self._told_gp[0] != key:
            # Every pick of a batch, and every ask while no trial is told, reuses this one.
            s = self.settings
            kernel = s.kernel
            noise: NoiseModel | None = None
            if s.noise_model == "heteroscedastic" and t.size:
                # σs(x) from the second GP (_noise), bounded as a fitted σs is (_fit).
                noise = fit_noise(
                    Y, t, hyper.amplitude, hyper.noise, kernel=kernel, min_noise=s.min_noise
                )
            self._told_gp = (
                key,
                GaussianProcess.condition(
                    Y,
                    t,
                    hyper.amplitude,
                    hyper.noise,
                    None if noise is None else noise.stored,
                    kernel_name=kernel,
                ),
                noise,
            )
        _, gp, noise = self._told_gp
        if self._P.shape[0]:
            Yp = self._P / hyper.widths  # (P, d)
            believed, _ = gp.mean_var(Yp)  # GP-BUCB: a pending point's target is its own mean
            # The told trials' factor grows by the believers' block: O(N² P), not O(N³).
            gp = gp.extend(Yp, believed, np.full(len(Yp), (BELIEVER_NOISE * hyper.noise) ** 2))
        return _Model(gp=gp, hyper=hyper, targets=targets, stored=stored, noise=noise)

    def _starts(self, model: _Model, rng: np.random.Generator) -> NDArray[np.float64]:
        """Gives the mode-search starts (S, d) in the unit box.

        Every told point (Alg. 1) up to ``max_starts`` of them, beyond that the best by merit,
        plus ``extra_starts`` uniform random points.
        """
        s = self.settings
        n = model.stored.shape[0]
        told = self._U if n == self.n_told else self._U[model.stored]
        if n > s.max_starts:
            told = told[self._best_stored(model, s.max_starts)]
        # With no told point and no extra start requested, one random start still answers.
        extra = rng.random((max(s.extra_starts, 1 if told.shape[0] == 0 else 0), self._D))
        if not s.face_starts or self.n_told == 0:
            return np.vstack([told, extra])
        return np.vstack([told, extra, self._face_points(self._U[int(np.argmax(self._r))])])

    @staticmethod
    def _face_points(u: NDArray[np.float64]) -> NDArray[np.float64]:
        """Gives u's projections onto the 2d faces of the unit box and its nearest corner
        (2d + 1, d): optima on a bound are common in robot tasks, and a climb from inside stops
        at the first mode on its way."""
        d = u.shape[0]
        faces = np.repeat(u[None, :], 2 * d, axis=0)
        faces[np.arange(d), np.arange(d)] = 0.0
        faces[d + np.arange(d), np.arange(d)] = 1.0
        return np.vstack([faces, np.round(u)[None, :]])

    def _best_stored(self, model: _Model, k: int) -> NDArray[np.intp]:
        """Gives the indices (into model.stored) of the k stored points of highest merit.

        At a stored point μ_i = t_i - σs² α_i exactly, and 0 ≤ σ_i ≤ σs a / √(a² + σs²)
        (since (K + σs² I)⁻¹_ii ≥ 1 / (a² + σs²)): only the points whose upper bound reaches
        the k-th best lower bound can be in the top k, and only those need their σ computed.
        """
        gp = model.gp
        n = model.stored.shape[0]
        kappa = self.kappa
        s2 = gp.noise_var[:n]
        a2 = gp.amplitude**2
        mean = gp.t[:n] - s2 * gp.alpha[:n]
        upper = mean + kappa * np.sqrt(s2 * a2 / (a2 + s2))
        kth = np.partition(mean, n - k)[n - k]
        candidates = np.flatnonzero(upper >= kth)
        _, var = gp.mean_var(gp.Y[candidates])
        score = mean[candidates] + kappa * np.sqrt(var)
        return candidates[np.argsort(-score, kind="stable")[:k]]

    def _explain(self, u: NDArray[np.float64], *, initial: bool) -> Suggestion:
        """Gives the Suggestion of the unit-box point u with its μ, σ, merit and shift."""
        x = self.space.from_unit(u[None, :])[0]
        if initial and self._initial_x is not None:
            given = self._find(self._initial, u)
            if given is not None:
                x = self._initial_x[given].copy()
        kappa = self.kappa
        if self.n_told == 0 and self._P.shape[0] == 0:
            mean, std, merit_value, share = math.nan, math.nan, math.nan, math.nan
            widths = self._hyperparameters().widths
        else:
            model = self._model()
            widths = model.hyper.widths
            m, v = model.gp.mean_var((u / widths)[None, :])
            post = self._posterior(model, m, v)
            mean, std, merit_value = float(post.mean[0]), float(post.std[0]), float(post.merit[0])
            # The share of the merit above the prior mean that is confidence (the paper's Fig. 4
            # C, where the prior mean is zero): the prior mean is where an unexplored point's μ
            # sits, the lowest told reward by default, so this stays in [0, 1] unless μ
            # undershoots it.
            prior = float(model.targets.to_reward(np.zeros(1))[0])
            above = merit_value - prior
            excess = kappa * std if model.targets.warp is None else merit_value - mean
            share = excess / above if above != 0.0 else math.nan
        shift = float(np.linalg.norm((u - self._U[-1]) / widths)) if self.n_told else math.nan
        return Suggestion(
            x=x,
            mean=self._sign * mean,
            std=std,
            merit=self._sign * merit_value,
            confidence_share=share,
            shift=shift,
            initial=initial,
        )
