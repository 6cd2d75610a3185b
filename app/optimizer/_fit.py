"""Marginal-likelihood fit (with weak priors) of the widths W, amplitude σa and noise σs.

Notation (unit box, not whitened, since the widths are what is fitted):

- ``U`` (n, d) told points in the unit box, ``t`` (n,) their targets in model units
- θ = log [ℓ_1 … ℓ_d, σa, σs] restricted to the free ones; L-BFGS-B on θ with box bounds
- K = σa² exp(-½ Σ_k (Δ_k / ℓ_k)²) + σs² I = L Lᵀ, α = K⁻¹ t (the Gaussian kernel; the
  Matérn 5/2 one of ``_kernels`` likewise, with ∂K/∂log ℓ_k = G ∘ (Δ_k / ℓ_k)²),
  -log p(t) = ½ tᵀα + Σ log L_ii + ½ n log 2π,
  ∂/∂θ = -½ tr((ααᵀ - K⁻¹) ∂K/∂θ)
"""

from __future__ import annotations

import math
import threading
import time
from collections.abc import Mapping
from dataclasses import dataclass
from typing import Any

import numpy as np
import scipy.linalg
import scipy.optimize
from numpy.typing import NDArray

from ._gp import cholesky_with_jitter
from ._kernels import gradient_weights, kernel_of

# Sane bounds, relative to the targets' root-mean-square (1 when standardised): length scales
# from a hundredth of the box to `max_width` box lengths (Settings; far beyond the box, 20, in
# the paper's presets), noise from `min_noise` (Settings: nearly noiseless, 1e-5, a floor for
# the arithmetic, not a model of the noise) to twice the signal.
SHORTEST_WIDTH = 0.01
AMPLITUDE_BOUNDS = (0.05, 20.0)
MIN_NOISE = 1e-5
LARGEST_NOISE = 2.0
# Weak log-normal priors (the fit is a maximum a posteriori, which is the marginal likelihood
# plus these terms): with few trials in several dimensions the likelihood alone favours tiny
# widths that explain everything as noise. Widths follow the dimension-scaled prior of
# Hvarfner et al. (2024), log ℓ ~ N(μ0 + ½ log d, 3), with μ0 = √2 - log 5 (median 0.82 √d
# instead of their 4.1 √d: measured better on Hartmann-6 and no worse on Branin and 1-D and 2-D
# test functions, where their longer widths made the model overconfident); log σs² ~ N(-4, 1)
# relative to the signal, as in BoTorch; the amplitude log σa ~ N(log rms, 1).
_WIDTH_PRIOR_LOCATION = float(np.sqrt(2.0) - np.log(5.0))
_WIDTH_PRIOR_VARIANCE = 3.0
NOISE_PRIOR = (-4.0, 1.0)
# The near-flat alternative (setting ``noise_prior`` "adaptive"): the same location, a standard
# deviation of 10 in log σs², so a noise-free simulator's rewards may be fitted as noise-free.
FLAT_NOISE_PRIOR = (-4.0, 100.0)
# With ``noise_prior`` "adaptive", a fit under the flat noise prior replaces the log-normal one
# when it explains the targets better by more than this many nats per trial (the likelihood and
# the other priors, the noise prior left out): a noise-free cost gains 0.5-2 nats per trial; the
# noisy rewards measured gained at most 0.12, and under 0.03 from 25 trials on (docs:
# exploration).
NOISELESS_GAIN_PER_TRIAL = 0.2
# ... and only when its σs is at most this fraction of the log-normal fit's: noise-free rewards
# drop it 10 to 1000 times; noisy ones, where the flat prior can still gain a little, by at most
# 2.5 times.
NOISELESS_DROP = 0.1
# A log-normal fit whose σs is this fraction of the targets' rms or less (log σs² seven prior
# standard deviations below the prior's location, -4 - 7) found them noise-free on its own: the
# flat fit, its widths' cap the longer one, is then kept whenever it explains them no worse.
# Without this rule, a long run on an exact reward went back to the log-normal fit once that
# fit's σs had fallen to the flat one's (the drop above no longer held; docs: exploration). A
# smooth exact reward drives σs far below it (branin: 0.05 % of the rms after 44 trials); a
# rugged one the GP cannot resolve leaves a misfit that looks like noise of about 1 % (levy10
# in 10-D after 90 trials), and stays on the log-normal fit.
EXACT_NOISE = math.exp(-5.5)
_AMPLITUDE_PRIOR_VARIANCE = 1.0
_MAX_ITERATIONS = 60
_CACHE_SIZE = 128


@dataclass(frozen=True)
class Hyperparameters:
    """σa, σs (model units) and the unit-box widths ℓ (d,)."""

    amplitude: float
    noise: float
    widths: NDArray[np.float64]
    # The GP models the warped rewards (setting ``warping``: the warp won on evidence, _warp.py).
    warped: bool = False
    # σs was fitted under the flat noise prior (setting ``noise_prior``: it won on evidence).
    flat_noise: bool = False


def default_hyperparameters(d: int, scale: float, max_width: float) -> Hyperparameters:
    """Gives the starting point of a fit, also used before enough trials exist to fit."""
    width = min(0.3 * np.sqrt(d), 2.0, max_width)
    return Hyperparameters(amplitude=scale, noise=0.1 * scale, widths=np.full(d, width))


def _inverse_from_cholesky(L: NDArray[np.float64]) -> NDArray[np.float64]:
    """Gives K⁻¹ (n, n) from K's lower Cholesky factor L (LAPACK potri: a third of the work
    of solving against the identity)."""
    inverse, info = scipy.linalg.lapack.dpotri(L, lower=1)
    if info != 0:
        return scipy.linalg.cho_solve((L, True), np.eye(L.shape[0]), check_finite=False)
    # potri fills the lower triangle and leaves the upper one as it was in L: zeros.
    full = inverse + inverse.T
    full[np.diag_indices_from(full)] *= 0.5
    return full


def negative_log_likelihood(
    theta: NDArray[np.float64],
    U: NDArray[np.float64],
    t: NDArray[np.float64],
    free: NDArray[np.bool_],
    fixed: NDArray[np.float64],
    kernel: str = "gaussian",
    noise_prior: tuple[float, float] | None = NOISE_PRIOR,
    noise_shape: NDArray[np.float64] | None = None,
) -> tuple[float, NDArray[np.float64]]:
    """Gives -log p(t | θ) - log p(θ) and its gradient with respect to the free log-parameters θ.

    ``fixed`` (d + 2,) holds every log-parameter [log ℓ, log σa, log σs]; ``free`` marks those
    that θ replaces. ``noise_prior`` (location, variance) is that of log σs² relative to the
    signal; None leaves the noise prior out (the evidence a choice of that prior compares).
    ``noise_shape`` (n,), if given, makes the noise heteroscedastic: point j's variance is
    σs² shape_j (setting ``noise_model``, ``_noise``).
    """
    n, d = U.shape
    full = fixed.copy()
    full[free] = theta
    widths, amplitude, noise = np.exp(full[:d]), np.exp(full[d]), np.exp(full[d + 1])
    X = U / widths  # (n, d)
    sq = (X * X).sum(1)
    D2 = np.maximum(sq[:, None] + sq[None, :] - 2.0 * X @ X.T, 0.0)  # (n, n)
    a2 = float(amplitude**2)
    Kf = kernel_of(kernel, D2, a2)  # (n, n) noise-free kernel
    S = np.eye(n) if noise_shape is None else np.diag(noise_shape)  # σs² S is the noise
    K = Kf + noise**2 * S
    try:
        L = cholesky_with_jitter(K)
    except ValueError:
        return 1e25, np.zeros_like(theta)
    alpha = scipy.linalg.cho_solve((L, True), t, check_finite=False)
    nll = 0.5 * t @ alpha + np.log(np.diag(L)).sum() + 0.5 * n * np.log(2.0 * np.pi)
    B = np.outer(alpha, alpha) - _inverse_from_cholesky(L)
    BK = B * Kf  # (n, n)
    BG = BK if kernel == "gaussian" else B * gradient_weights(kernel, D2, Kf, a2)  # G = Kf there
    grad = np.empty(d + 2)
    # ∂K/∂log ℓ_k = G ∘ (Δ_k / ℓ_k)², summed with B via Σ_ij M_ij (x_ik - x_jk)².
    row = BG.sum(1)
    grad[:d] = -0.5 * (2.0 * (row @ (X * X)) - 2.0 * ((BG @ X) * X).sum(0))
    grad[d] = -0.5 * 2.0 * BK.sum()  # ∂K/∂log σa = 2 Kf
    trace = np.trace(B) if noise_shape is None else float(np.diag(B) @ noise_shape)
    grad[d + 1] = -0.5 * 2.0 * noise**2 * trace  # ∂K/∂log σs = 2 σs² S
    # Priors (negative log densities up to constants) in the same log-parameters.
    width_mean = _WIDTH_PRIOR_LOCATION + 0.5 * np.log(d)
    nll += 0.5 * float(np.sum((full[:d] - width_mean) ** 2)) / _WIDTH_PRIOR_VARIANCE
    grad[:d] += (full[:d] - width_mean) / _WIDTH_PRIOR_VARIANCE
    mean_square = float(np.mean(t**2))  # 0 also when tiny targets underflow when squared
    log_rms = 0.5 * np.log(mean_square) if mean_square > 0.0 else 0.0
    nll += 0.5 * (full[d] - log_rms) ** 2 / _AMPLITUDE_PRIOR_VARIANCE
    grad[d] += (full[d] - log_rms) / _AMPLITUDE_PRIOR_VARIANCE
    if noise_prior is not None:
        location, variance = noise_prior
        log_var = 2.0 * full[d + 1] - 2.0 * log_rms  # noise variance relative to the signal's
        nll += 0.5 * (log_var - location) ** 2 / variance
        grad[d + 1] += 2.0 * (log_var - location) / variance
    return float(nll), grad[free]


class FitCache:
    """Fitted hyperparameters by the fit's inputs (the oldest of more than `size` dropped).

    One optimizer holds one, its own unless it was given one to share: a server's model cache
    gives all its optimizers the same, so an optimizer rebuilt from the same trials costs no
    second fit. Thread-safe (a background fit fills it while asks read it). A copy sent to
    another process (a pickled fit job) starts empty there.
    """

    def __init__(self, size: int = _CACHE_SIZE) -> None:
        self.size = size
        self._entries: dict[bytes, Hyperparameters] = {}
        self._lock = threading.Lock()

    def __reduce__(self) -> tuple[type[FitCache], tuple[int]]:
        return type(self), (self.size,)

    def __len__(self) -> int:
        with self._lock:
            return len(self._entries)

    def get(self, key: bytes) -> Hyperparameters | None:
        """Gives the fit stored under key, or None."""
        with self._lock:
            return self._entries.get(key)

    def put(self, key: bytes, fitted: Hyperparameters) -> None:
        """Stores a fit under key."""
        with self._lock:
            if key not in self._entries and len(self._entries) >= self.size:
                self._entries.pop(next(iter(self._entries)))
            self._entries[key] = fitted


def fit_hyperparameters(
    U: NDArray[np.float64],
    t: NDArray[np.float64],
    *,
    amplitude: float | None,
    noise: float | None,
    widths: NDArray[np.float64] | None,
    rng: np.random.Generator,
    restarts: int,
    max_width: float = 20.0,
    kernel: str = "gaussian",
    min_noise: float = MIN_NOISE,
    seconds: float | None = None,
    noise_prior: tuple[float, float] = NOISE_PRIOR,
    start: Hyperparameters | None = None,
    cache: FitCache | None = None,
    noise_shape: NDArray[np.float64] | None = None,
) -> Hyperparameters:
    """Gives the maximum-marginal-likelihood hyperparameters; the given ones stay fixed.

    ``seconds`` bounds the fit's time: past it, no restart begins and the running one stops,
    and the best optimum found so far is the answer (not cached, so a later call may do
    better).

    ``widths`` fixes every width, or, where it holds NaN, only the others (a profile of the
    objective over some widths, as `merit bench replay` draws). Starts from the defaults (or
    ``start``) and from ``restarts`` random perturbations of them (drawn from ``rng``);
    ``noise_prior`` is the (location, variance) of log σs² relative to the signal; fitted
    widths stay in
    [SHORTEST_WIDTH, max_width] and the fitted noise in [min_noise, LARGEST_NOISE] times the
    targets' root-mean-square. With a ``cache``, results are looked up and stored there by
    their inputs, so rebuilding an optimizer from the same trials (as a server does) costs no
    second fit and gives the same answer. ``noise_shape`` (n,) makes point j's noise variance
    σs² shape_j (`negative_log_likelihood`).
    """
    d = U.shape[1]
    scale = float(np.sqrt(np.mean(t**2))) or 1.0
    if start is None:
        start = default_hyperparameters(d, scale, max_width)
    width_free = np.ones(d, dtype=bool) if widths is None else np.isnan(widths)
    fixed = np.log(
        np.concatenate(
            [
                np.where(width_free, start.widths, widths if widths is not None else 1.0),
                [amplitude if amplitude is not None else start.amplitude],
                [noise if noise is not None else start.noise],
            ]
        )
    )
    free = np.concatenate([width_free, [amplitude is None, noise is None]])

    def assemble(full: NDArray[np.float64]) -> Hyperparameters:
        # The given values exactly (not exp(log(x))), the fitted ones from θ.
        return Hyperparameters(
            amplitude if amplitude is not None else float(np.exp(full[d])),
            noise if noise is not None else float(np.exp(full[d + 1])),
            np.where(width_free, np.exp(full[:d]), widths if widths is not None else 1.0),
        )

    if not free.any():
        return assemble(fixed)
    draws = rng.standard_normal((restarts, int(free.sum())))
    parts = [U, t, fixed, free, draws, np.float64(max_width), np.float64(min_noise)]
    if noise_prior != NOISE_PRIOR:
        parts.append(np.array(noise_prior, dtype=np.float64))
    if noise_shape is not None:
        parts.append(np.asarray(noise_shape, dtype=np.float64))
    key = b"".join(part.tobytes() for part in parts) + kernel.encode()
    if cache is not None:
        known = cache.get(key)
        if known is not None:
            return known
    lower = np.log(
        np.concatenate(
            [np.full(d, SHORTEST_WIDTH), [AMPLITUDE_BOUNDS[0] * scale], [min_noise * scale]]
        )
    )[free]
    upper = np.log(
        np.concatenate(
            [np.full(d, max_width), [AMPLITUDE_BOUNDS[1] * scale], [LARGEST_NOISE * scale]]
        )
    )[free]
    theta0 = np.clip(fixed[free], lower, upper)
    best_theta, best_value = theta0, np.inf
    deadline = None if seconds is None else time.monotonic() + seconds
    cut = False

    def stop_at_deadline(intermediate_result: scipy.optimize.OptimizeResult) -> None:
        nonlocal cut
        if deadline is not None and time.monotonic() > deadline:
            cut = True
            raise StopIteration

    for x0 in [theta0, *[np.clip(theta0 + z, lower, upper) for z in draws]]:
        if cut:
            break
        result = scipy.optimize.minimize(
            negative_log_likelihood,
            x0,
            args=(U, t, free, fixed, kernel, noise_prior, noise_shape),
            jac=True,
            method="L-BFGS-B",
            bounds=list(zip(lower, upper, strict=True)),
            options={"maxiter": _MAX_ITERATIONS},
            callback=stop_at_deadline if deadline is not None else None,
        )
        if np.isfinite(result.fun) and result.fun < best_value:
            best_theta, best_value = result.x, float(result.fun)
    full = fixed.copy()
    full[free] = best_theta
    fitted = assemble(full)
    if cut or cache is None:
        return fitted
    cache.put(key, fitted)
    return fitted


def negative_log_posterior(
    U: NDArray[np.float64],
    t: NDArray[np.float64],
    hyper: Hyperparameters,
    kernel: str,
    noise_prior: tuple[float, float] | None = NOISE_PRIOR,
) -> float:
    """Gives the objective the fit minimises, -log p(t | θ) - log p(θ) up to a constant, at
    the hyperparameters θ (fixed ones included); ``noise_prior`` None leaves that prior out."""
    full = np.log(np.concatenate([hyper.widths, [hyper.amplitude, hyper.noise]]))
    value, _ = negative_log_likelihood(
        full[:0], U, t, np.zeros(full.size, dtype=bool), full, kernel, noise_prior
    )
    return value


def choose_noise_prior(
    U: NDArray[np.float64],
    t: NDArray[np.float64],
    hyper: Hyperparameters,
    *,
    kernel: str,
    max_width: float,
    min_noise: float,
    widths: NDArray[np.float64] | None,
    amplitude: float | None,
    seconds: float | None = None,
    cache: FitCache | None = None,
    noiseless_max_width: float | None = None,
) -> Hyperparameters:
    """Gives ``hyper`` (fitted under the log-normal noise prior) or the fit under the flat one
    where the rewards look noise-free: it explains the targets t better by more than
    NOISELESS_GAIN_PER_TRIAL nats per trial of p(t | θ) p(θ) without the noise prior, its σs is
    at most NOISELESS_DROP times hyper's, and no two different points share a target exactly
    (clipped or rounded rewards do, and a run of equal values is explained exactly however
    noisy the rest).

    The log-normal prior keeps σs within a factor of 3 of 0.14 of the signal: right for a
    robot's returns, wrong for a simulator whose rewards have no noise, where it blurs every
    difference below that level and the search cannot refine its best trials. The flat fit
    starts from ``hyper`` (one L-BFGS-B run, no restarts); its widths stay at most
    ``noiseless_max_width`` box lengths (`noiseless_cap`: the larger of it and ``max_width``;
    None: ``max_width``), since exact rewards can show a long width that noisy ones cannot.
    """
    distinct = np.unique(np.column_stack([U, t]), axis=0)  # a point told twice counts once
    if np.unique(distinct[:, -1]).size < distinct.shape[0]:
        return hyper
    flat = fit_hyperparameters(
        U,
        t,
        amplitude=amplitude,
        noise=None,
        widths=widths,
        rng=np.random.default_rng(0),
        restarts=0,
        max_width=noiseless_cap(max_width, noiseless_max_width),
        kernel=kernel,
        min_noise=min_noise,
        seconds=seconds,
        noise_prior=FLAT_NOISE_PRIOR,
        start=hyper,
        cache=cache,
    )
    gain = negative_log_posterior(U, t, hyper, kernel, None) - negative_log_posterior(
        U, t, flat, kernel, None
    )
    dropped = flat.noise <= NOISELESS_DROP * hyper.noise
    clearly = gain > NOISELESS_GAIN_PER_TRIAL * t.size and dropped
    if clearly or (gain >= 0.0 and exact_already(hyper, t)):
        return Hyperparameters(flat.amplitude, flat.noise, flat.widths, hyper.warped, True)
    return hyper


def exact_already(hyper: Hyperparameters, t: NDArray[np.float64]) -> bool:
    """Gives whether a fit under the log-normal noise prior found the targets t noise-free
    itself: its σs is EXACT_NOISE times their root-mean-square or less, where the data pushed
    it seven prior standard deviations below the prior's location (many trials of a smooth
    exact reward do, and then the flat prior has nothing left to gain)."""
    mean_square = float(np.mean(t**2))
    return mean_square > 0.0 and hyper.noise <= EXACT_NOISE * math.sqrt(mean_square)


def noiseless_cap(max_width: float, noiseless_max_width: float | None) -> float:
    """Gives the widths' cap of a fit under the flat noise prior: the larger of the two caps
    (setting ``noiseless_max_width``), ``max_width`` where that is None."""
    return max_width if noiseless_max_width is None else max(max_width, noiseless_max_width)


def time_left(seconds: float | None, started: float) -> float | None:
    """Gives what is left of a fit's ``seconds`` since ``started`` (time.monotonic), at least
    a millisecond; None: no limit."""
    return None if seconds is None else max(1e-3, seconds - (time.monotonic() - started))


def noise_chosen(
    U: NDArray[np.float64],
    t: NDArray[np.float64],
    hyper: Hyperparameters,
    fit: Mapping[str, Any],
    started: float,
    noiseless_max_width: float | None = None,
) -> Hyperparameters:
    """Gives `choose_noise_prior` for ``hyper``, fitted to t with `fit_hyperparameters`'s
    options ``fit`` from ``started`` on (its ``seconds`` count from there): ``hyper`` itself
    when the noise is given, since there is nothing to choose."""
    if fit.get("noise") is not None:
        return hyper
    return choose_noise_prior(
        U,
        t,
        hyper,
        kernel=fit.get("kernel", "gaussian"),
        max_width=fit.get("max_width", 20.0),
        min_noise=fit.get("min_noise", MIN_NOISE),
        widths=fit.get("widths"),
        amplitude=fit.get("amplitude"),
        seconds=time_left(fit.get("seconds"), started),
        cache=fit.get("cache"),
        noiseless_max_width=noiseless_max_width,
    )


def fit_choosing_noise(
    U: NDArray[np.float64],
    t: NDArray[np.float64],
    noiseless_max_width: float | None = None,
    **fit: Any,
) -> Hyperparameters:
    """Gives `fit_hyperparameters` (U, t, **fit) under the log-normal noise prior, or under the
    flat one where it explains t clearly better (`noise_chosen`; setting ``noise_prior``
    "adaptive"), its widths capped by `noiseless_cap`."""
    started = time.monotonic()
    hyper = fit_hyperparameters(U, t, **fit)
    return noise_chosen(U, t, hyper, fit, started, noiseless_max_width)
