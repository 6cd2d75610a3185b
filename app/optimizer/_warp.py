"""The map from told rewards to the GP's targets, with an optional monotone warp (``warping``).

A GP with one amplitude and one set of widths fits a reward whose range spans orders of
magnitude (a cost 10⁶ far from the optimum and 10⁻³ near it) by its large values: the
differences between the best trials then sit below the fitted noise, and the search cannot
refine them. A warp w = g(r), increasing, evens that spread out. "power" is the Yeo-Johnson
transform ψ_λ (Yeo & Johnson 2000) of the standardised rewards z = (r − c) / s with λ of maximum
likelihood; "tail" (the default) applies it below the mean only (z < 0, λ in [1, 2]: from the
identity to a logarithm) and leaves the good rewards, whose noise the search must judge, as
told. Each fit fits the plain and the warped GP and keeps the warp only where it raises the
evidence clearly (`fit_choosing_warp`).

The GP models t = (w − offset) / scale. Since g is increasing, the merit μ_t + κσ_t is a
quantile of the warped predictive distribution and its inverse image is the same quantile of
the reward's: the mode search's ascent and its step bound (Eq. 2) act on the GP unchanged, and
only the reported values pass through the inverse. μ is reported as the inverse image of μ_t
(the predictive median), σ as the merit's distance from μ over κ, so that M = μ + κσ holds.
"""

from __future__ import annotations

import math
import time
from dataclasses import dataclass, replace
from typing import Any

import numpy as np
from numpy.typing import NDArray
from scipy import optimize

from ._fit import (
    Hyperparameters,
    fit_hyperparameters,
    negative_log_posterior,
    noise_chosen,
    time_left,
)

WARPINGS = ("none", "power", "tail")

# The warp is kept where it raises the evidence by more than this many nats per told trial: a
# clear gain, not a marginal one. A cost spanning orders of magnitude gains 0.4 to 0.9 (BBOB at
# 10 to 30 trials); noisy rewards of even spread clustered near their best, such as the paper's
# splines, gain up to 0.25, and lose by the warp (docs: exploration).
WARP_GAIN_PER_TRIAL = 0.35

# λ is fitted in [0, 2], where the warp maps the real line onto itself: below 0 it is bounded
# above (a merit past the bound would have no reward), above 2 bounded below (a mean that
# undershoots the worst reward would have none). At 2 the bad tail is compressed by a log.
LAMBDA_RANGE = (0.0, 2.0)
# The tail warp (of the rewards below their mean only) compresses, from the identity (λ = 1) to
# a logarithm (λ = 2).
TAIL_LAMBDA_RANGE = (1.0, 2.0)
# The fewest told rewards for which λ is fitted (below, the warp is the identity).
MIN_WARP_POINTS = 4
# Beyond this |reward| the mean and spread are summed in units of the largest one.
HUGE = 1e150
# The smallest base of a power in the inverse: keeps values past the warp's range finite.
_FLOOR = np.nextafter(-1.0, 0.0)


def yeo_johnson(z: NDArray[np.float64], lam: float) -> NDArray[np.float64]:
    """Gives ψ_λ(z): ((1 + z)^λ − 1) / λ for z ≥ 0, −((1 − z)^(2−λ) − 1) / (2 − λ) below
    (the logarithms at λ = 0 and λ = 2), increasing in z for every λ."""
    z = np.asarray(z, dtype=float)
    out = np.empty_like(z)
    pos = z >= 0.0
    up, down = np.log1p(z[pos]), np.log1p(-z[~pos])
    out[pos] = up if lam == 0.0 else np.expm1(lam * up) / lam
    out[~pos] = -down if lam == 2.0 else -np.expm1((2.0 - lam) * down) / (2.0 - lam)
    return out


def yeo_johnson_inverse(w: NDArray[np.float64], lam: float) -> NDArray[np.float64]:
    """Gives z with ψ_λ(z) = w; a w past the warp's range gives a finite z beyond every
    reward that maps inside it."""
    w = np.asarray(w, dtype=float)
    out = np.empty_like(w)
    pos = w >= 0.0
    if lam == 0.0:
        out[pos] = np.expm1(np.minimum(w[pos], 700.0))
    else:
        out[pos] = np.expm1(_log1p_clipped(lam * w[pos]) / lam)
    if lam == 2.0:
        out[~pos] = -np.expm1(np.minimum(-w[~pos], 700.0))
    else:
        out[~pos] = -np.expm1(
            np.minimum(_log1p_clipped(-(2.0 - lam) * w[~pos]) / (2.0 - lam), 700.0)
        )
    return out


def _log1p_clipped(a: NDArray[np.float64]) -> NDArray[np.float64]:
    """Gives log(1 + a), with 1 + a clipped above 0 (past the warp's range)."""
    return np.log1p(np.maximum(a, _FLOOR))


def yeo_johnson_slope(z: NDArray[np.float64], lam: float) -> NDArray[np.float64]:
    """Gives dψ_λ/dz: (1 + z)^(λ−1) for z ≥ 0, (1 − z)^(1−λ) below."""
    z = np.asarray(z, dtype=float)
    return np.where(z >= 0.0, (1.0 + np.abs(z)) ** (lam - 1.0), (1.0 + np.abs(z)) ** (1.0 - lam))


def log_likelihood(z: NDArray[np.float64], lam: float, *, tail: bool = False) -> float:
    """Gives the profile log-likelihood of λ: ψ_λ(z) normal with its own mean and variance,
    plus the log-Jacobian Σ log ψ'(z) = (λ − 1) Σ sign(z) log(1 + |z|); with ``tail`` the warp
    of z < 0 only (the identity above), whose Jacobian sums over z < 0."""
    w = yeo_johnson(z, lam)
    if tail:
        w = np.where(z >= 0.0, z, w)
    var = float(np.var(w))
    if not var > 0.0:
        return -math.inf
    logs = np.sign(z) * np.log1p(np.abs(z))
    jacobian = (lam - 1.0) * float(np.sum(logs[z < 0.0] if tail else logs))
    return -0.5 * z.size * math.log(var) + jacobian


@dataclass(frozen=True)
class Warp:
    """An increasing map of rewards, w = ψ_λ((r − center) / spread), with its inverse."""

    center: float
    spread: float
    lam: float
    tail: bool = False  # warp the rewards below the center only (the identity above)

    def __call__(self, r: NDArray[np.float64]) -> NDArray[np.float64]:
        z = (np.asarray(r, dtype=float) - self.center) / self.spread
        w = yeo_johnson(z, self.lam)
        return np.where(z >= 0.0, z, w) if self.tail else w

    def inverse(self, w: NDArray[np.float64]) -> NDArray[np.float64]:
        w = np.asarray(w, dtype=float)
        z = yeo_johnson_inverse(w, self.lam)
        if self.tail:
            z = np.where(w >= 0.0, w, z)
        return self.center + self.spread * z

    def slope(self, r: NDArray[np.float64]) -> NDArray[np.float64]:
        """Gives dw/dr at rewards r."""
        z = (np.asarray(r, dtype=float) - self.center) / self.spread
        slope = yeo_johnson_slope(z, self.lam)
        return (np.where(z >= 0.0, 1.0, slope) if self.tail else slope) / self.spread


def fit_warp(r: NDArray[np.float64], *, tail: bool = False) -> Warp | None:
    """Gives the Yeo-Johnson warp of maximum likelihood for the standardised rewards r; None
    (the identity) below MIN_WARP_POINTS rewards or when they are all equal."""
    r = np.asarray(r, dtype=float)
    if r.size < MIN_WARP_POINTS:
        return None
    # Rewards near the largest float overflow the sums of mean and std: work in units of the
    # largest |reward| then.
    peak = float(np.max(np.abs(r)))
    unit = peak if peak > HUGE else 1.0
    center = float(np.mean(r / unit)) * unit
    spread = float(np.std(r / unit)) * unit
    if not spread > 1e-12 * (1.0 + abs(center)):
        return None
    z = (r - center) / spread
    result = optimize.minimize_scalar(
        lambda lam: -log_likelihood(z, lam, tail=tail),
        bounds=TAIL_LAMBDA_RANGE if tail else LAMBDA_RANGE,
        method="bounded",
        options={"xatol": 1e-3},
    )
    return Warp(center=center, spread=spread, lam=float(result.x), tail=tail)


@dataclass(frozen=True)
class Targets:
    """The map between told rewards r and the GP's targets t = (g(r) − offset) / scale, g the
    warp (the identity without one)."""

    offset: float
    scale: float
    warp: Warp | None = None

    def to_model(self, r: NDArray[np.float64]) -> NDArray[np.float64]:
        """Gives the targets t of rewards r."""
        w = r if self.warp is None else self.warp(r)
        return (w - self.offset) / self.scale

    def to_reward(self, t: NDArray[np.float64]) -> NDArray[np.float64]:
        """Gives the rewards of targets t (the inverse of to_model)."""
        w = self.offset + self.scale * np.asarray(t, dtype=float)
        return w if self.warp is None else self.warp.inverse(w)

    def reward_slope(self, t: NDArray[np.float64]) -> NDArray[np.float64]:
        """Gives dr/dt at targets t: a σ of the GP times it is a σ in reward units there."""
        t = np.asarray(t, dtype=float)
        if self.warp is None:
            return np.full_like(t, self.scale)
        with np.errstate(divide="ignore", over="ignore"):
            slope = self.scale / self.warp.slope(self.to_reward(t))
        return np.minimum(slope, np.finfo(float).max)


def model_targets(
    r: NDArray[np.float64], *, standardize: bool, prior_mean: str, tail: bool, warped: bool
) -> Targets:
    """Gives the map of rewards r to model units a fit's hyperparameters go with: unchanged
    (not ``standardize``, or no rewards), else `make_targets`, warped when the fit chose the
    warp (``warped``; ``tail``: setting ``warping`` "tail")."""
    if not standardize or r.size == 0:
        return Targets(0.0, 1.0)
    return make_targets(r, prior_mean, fit_warp(r, tail=tail) if warped else None)


def make_targets(r: NDArray[np.float64], prior_mean: str, warp: Warp | None = None) -> Targets:
    """Gives the map of rewards r to model units: warped (when a warp is given), shifted by the
    prior mean (the lowest or the mean of the warped rewards) and divided by their spread."""
    w = r if warp is None else warp(r)
    # Rewards near the largest float overflow the sums of mean and std: work in units of
    # the largest |reward| then (ordinary rewards take the plain, bit-identical path).
    peak = float(np.max(np.abs(w)))
    unit = peak if peak > HUGE else 1.0
    mean = float(np.mean(w / unit)) * unit
    spread = float(np.std(w / unit)) * unit
    offset = float(np.min(w)) if prior_mean == "worst" else mean
    return Targets(offset, spread if spread > 1e-12 * (1.0 + abs(mean)) else 1.0, warp)


def fit_choosing_warp(
    U: NDArray[np.float64],
    r: NDArray[np.float64],
    *,
    prior_mean: str,
    kernel: str,
    tail: bool = False,
    seconds: float | None = None,
    choose_noise: bool = False,
    noiseless_max_width: float | None = None,
    **fit: Any,
) -> Hyperparameters:
    """Gives the fitted hyperparameters of the GP on the plain or on the warped rewards,
    whichever explains the rewards r better: the larger p(r | θ) p(θ) in reward units, the
    warped one's with the log-Jacobian of the warp, and by more than WARP_GAIN_PER_TRIAL nats
    per trial (the warped GP of Snelson et al. 2004, its warp chosen between two candidates).
    A cost of huge range is explained far better warped; noisy rewards of even spread are not,
    and keep the plain GP (docs: exploration). With ``choose_noise``, the noise prior of the
    GP kept is chosen next (`choose_noise_prior`, its flat fit's widths capped by
    ``noiseless_max_width``: `noiseless_cap`)."""
    started = time.monotonic()
    plain = make_targets(r, prior_mean)
    t = plain.to_model(r)
    hyper = fit_hyperparameters(U, t, kernel=kernel, seconds=seconds, **fit)

    options = {**fit, "kernel": kernel, "seconds": seconds}

    def chosen(targets: NDArray[np.float64], kept: Hyperparameters) -> Hyperparameters:
        if not choose_noise:
            return kept
        return noise_chosen(U, targets, kept, options, started, noiseless_max_width)

    warp = fit_warp(r, tail=tail)
    if warp is None:
        return chosen(t, hyper)
    warped = make_targets(r, prior_mean, warp)
    tw = warped.to_model(r)
    hyper_w = fit_hyperparameters(U, tw, kernel=kernel, seconds=time_left(seconds, started), **fit)
    # -log p(r) = -log p(t) - Σ log |dt/dr|: the plain map's slope is 1 / scale everywhere.
    n = r.size
    cost_plain = negative_log_posterior(U, t, hyper, kernel) + n * math.log(plain.scale)
    slopes = warp.slope(r)
    if not np.all(slopes > 0.0):
        return chosen(t, hyper)
    cost_warped = (
        negative_log_posterior(U, tw, hyper_w, kernel)
        + n * math.log(warped.scale)
        - float(np.sum(np.log(slopes)))
    )
    if cost_plain - cost_warped > WARP_GAIN_PER_TRIAL * n:
        return chosen(tw, replace(hyper_w, warped=True))
    return chosen(t, hyper)
