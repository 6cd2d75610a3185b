"""The heteroscedastic noise model: σs(x) from a second, non-zero-mean GP on log σs².

The paper (end of Sec. II-C): "heteroscedastic [confidence intervals] can be implemented by
simply modeling them with a second non-zero-mean GPR". Setting ``noise_model``
"heteroscedastic"; the fixed-point iteration is that of Kersting et al. (2007)'s most-likely
heteroscedastic GP, with the residuals' expected size in closed form instead of samples.

Notation (whitened coordinates of the first GP, ``_gp``):

- ``Y`` (n, d), ``t`` (n,)  the first GP's stored points and targets (model units)
- ``s2`` (n,)     each point's noise variance s_j² in the first GP, S = diag(s2)
- A = (K + S)⁻¹, α = A t; the residuals at the stored points r = t - μ(Y) = S α, and under
  the model Cov r = S A S, so E r_j² = s_j⁴ A_jj = λ_j s_j², with λ_j = s_j² A_jj ∈ (0, 1] the
  share of r_j that is noise (1 far inside dense data, → 0 at a lone point, whose residual
  says nothing of the noise)
- ``c``           the second GP's prior mean: log σs² of the homoscedastic fit
- g(x)            the second GP (amplitude NOISE_AMPLITUDE, the first GP's kernel and
                  widths) on the targets z_j - c; log σs²(x) = c + g(x)

Each iteration estimates log of the true noise variance at y_j by linearising
log(r_j² / E r_j²) ≈ λ_j log(σ_j² / s_j²) + log χ²₁, whose mean is -γ (γ = 1.2704) and whose
variance is π²/2:

    z_j = log s_j² + (log(r_j² / (λ_j s_j²)) + γ) / λ_j,    noise variance (π²/2) / λ_j²,

so a point whose residual is mostly noise counts fully and a lone one hardly at all. The second
GP's posterior mean at the stored points gives the next s² (clamped to [floor², ceiling²]);
NOISE_ITERATIONS such rounds, from the homoscedastic s² = exp(c). The first GP then conditions
on these s², and its posterior variance v(x), the merit's confidence term σ = √v, is that of a
model whose noise is σs(x)²: the Eq. 2 bounds of ``_mode_search`` need of the noise only that it
be a positive diagonal S, which it is (each bound is derived for per-point σ_j²).
"""

from __future__ import annotations

import math
import time
from collections.abc import Callable, Mapping
from dataclasses import dataclass, field, replace
from typing import Any

import numpy as np
from numpy.typing import NDArray

from ._fit import (
    LARGEST_NOISE,
    Hyperparameters,
    fit_hyperparameters,
    noiseless_cap,
    time_left,
)
from ._gp import GaussianProcess, solve_lower
from ._warp import model_targets

NOISE_MODELS = ("homoscedastic", "heteroscedastic")
# Rounds of the fixed-point iteration (Kersting et al. iterate a fixed few times).
NOISE_ITERATIONS = 3
# The second GP's amplitude in log σs²: within one standard deviation the noise's variance
# differs from the homoscedastic fit's by a factor of e^1.5 ≈ 4.5 (its σs by 2.1).
NOISE_AMPLITUDE = 1.5
# E log χ²₁ = ψ(½) + log 2 = -γ, and Var log χ²₁ = π²/2 (a squared Gaussian's log).
_LOG_CHI2_BIAS = 1.2703628454614782
_LOG_CHI2_VARIANCE = math.pi**2 / 2.0
# λ_j below this counts as this: a residual that is less than 5 % noise says next to nothing.
_LEAST_SHARE = 0.05
# r_j² / E r_j² is floored here before its log: log χ²₁ has a long left tail (an exact fit).
_LEAST_RATIO = 1e-4


@dataclass(frozen=True)
class NoiseModel:
    """σs(x)² = exp(c + g(x)) in model units, clamped to [floor², ceiling²]: the bounds of a
    fitted σs (``_fit``), min_noise and LARGEST_NOISE times the targets' root-mean-square (the
    ceiling at least the fit's σs, which may be given)."""

    gp: GaussianProcess  # g, on the first GP's stored points (whitened), targets z - c
    offset: float  # c, log σs² of the homoscedastic fit
    floor: float  # smallest σs (model units)
    ceiling: float  # largest σs (model units)
    stored: NDArray[np.float64] = field(repr=False)  # (n,) σs² at the first GP's points

    def variance(self, Z: NDArray[np.float64]) -> NDArray[np.float64]:
        """Gives σs(z)² (q,) at whitened points Z (q, d): exp(c + the second GP's mean)."""
        log_var = self.offset + self.gp.mean_var(Z)[0]
        return np.clip(np.exp(log_var), self.floor**2, self.ceiling**2)


def fit_noise(
    Y: NDArray[np.float64],
    t: NDArray[np.float64],
    amplitude: float,
    noise: float,
    *,
    kernel: str,
    min_noise: float,
    iterations: int = NOISE_ITERATIONS,
) -> NoiseModel:
    """Gives the noise model of the first GP (amplitude σa, homoscedastic σs ``noise``) on
    (Y, t) after ``iterations`` rounds of the fixed-point iteration (module docstring)."""
    n = t.shape[0]
    rms = float(np.sqrt(np.mean(t**2))) if n else 0.0
    rms = rms or 1.0
    floor, ceiling = min_noise * rms, max(LARGEST_NOISE * rms, noise)
    offset = 2.0 * math.log(noise)  # c: the second GP's prior mean, log σs² of the fit
    s2 = np.full(n, noise**2)
    second = GaussianProcess.condition(Y[:0], t[:0], NOISE_AMPLITUDE, 1.0, kernel_name=kernel)
    for _ in range(iterations if n else 0):
        first = GaussianProcess.condition(Y, t, amplitude, noise, s2, kernel)
        L_inv = solve_lower(first.L, np.eye(n))  # (n, n) L⁻¹
        A_diag = np.einsum("ij,ij->j", L_inv, L_inv)  # A_jj = ‖L⁻¹ e_j‖², A = L⁻ᵀ L⁻¹
        residual = s2 * first.alpha  # r = t - μ(Y) = S α
        share = np.clip(s2 * A_diag, _LEAST_SHARE, 1.0)  # λ_j
        ratio = np.maximum(residual**2 / (share * s2), _LEAST_RATIO)  # r_j² / E r_j²
        z = np.log(s2) + (np.log(ratio) + _LOG_CHI2_BIAS) / share
        second = GaussianProcess.condition(
            Y, z - offset, NOISE_AMPLITUDE, 1.0, _LOG_CHI2_VARIANCE / share**2, kernel
        )
        log_s2 = offset + (second.t - second.noise_var * second.alpha)  # g at its own points
        s2 = np.clip(np.exp(log_s2), floor**2, ceiling**2)
    return NoiseModel(gp=second, offset=offset, floor=floor, ceiling=ceiling, stored=s2)


def fit_heteroscedastic(
    fit: Callable[[], Hyperparameters],
    U: NDArray[np.float64],
    r: NDArray[np.float64],
    *,
    targets: Mapping[str, Any],
    kernel: str,
    min_noise: float,
    seconds: float | None = None,
    noiseless_max_width: float | None = None,
    **options: Any,
) -> Hyperparameters:
    """Gives the hyperparameters of ``fit()`` (the homoscedastic fit on the unit-box points
    U (n, d) and rewards r), with σa and the free widths refitted under σs(x): the noise model
    of that fit (`fit_noise`) fixes each trial's noise variance, σs² shape_j, and one L-BFGS-B
    run from the first fit's values fits the rest again (Kersting et al. alternate the two).
    Without it, the widths are those that explain the noisiest region's scatter, everywhere.
    ``targets`` are `model_targets`'s options; ``options`` the rest of `fit_hyperparameters`'s
    (a fit under the flat noise prior keeps its widths' cap, `noiseless_cap`).
    """
    started = time.monotonic()
    hyper = fit()
    if r.size < 2:
        return hyper
    if hyper.flat_noise:
        cap = noiseless_cap(options.get("max_width", 20.0), noiseless_max_width)
        options = {**options, "max_width": cap}
    t = model_targets(r, warped=hyper.warped, **targets).to_model(r)
    noise = fit_noise(
        U / hyper.widths, t, hyper.amplitude, hyper.noise, kernel=kernel, min_noise=min_noise
    )
    refit = fit_hyperparameters(
        U,
        t,
        noise=hyper.noise,
        rng=np.random.default_rng(0),
        restarts=0,
        kernel=kernel,
        min_noise=min_noise,
        seconds=time_left(seconds, started),
        start=hyper,
        noise_shape=noise.stored / hyper.noise**2,
        **options,
    )
    return replace(hyper, amplitude=refit.amplitude, widths=refit.widths)
