"""The merit M(x) = μ(x) + κ σ(x), the paper's upper confidence bound (Sec. II-A).

It depends only on the posterior: a mean, a standard deviation and their gradients.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np
from numpy.typing import NDArray


@dataclass(frozen=True)
class Posterior:
    """The posterior at n points in reward units: mean μ, std σ and merit μ + κσ, each (n,),
    and, where the caller asked for it (`Optimizer.predict`), the noise σs of a trial there.

    σ is the confidence in μ (the merit's term); σs the spread of one trial's reward around μ,
    the same everywhere unless the setting ``noise_model`` is "heteroscedastic"."""

    mean: NDArray[np.float64]
    std: NDArray[np.float64]
    merit: NDArray[np.float64]
    noise: NDArray[np.float64] | None = field(default=None)


def merit(mean: NDArray[np.float64], std: NDArray[np.float64], kappa: float) -> NDArray[np.float64]:
    """Gives M = μ + κσ elementwise (Sec. II-A)."""
    return mean + kappa * std


def merit_gradient(
    grad_mean: NDArray[np.float64], grad_std: NDArray[np.float64], kappa: float
) -> NDArray[np.float64]:
    """Gives ∂M = ∂μ + κ ∂σ (Eq. 2's numerator), same shape as the inputs."""
    return grad_mean + kappa * grad_std


def posterior(mean: NDArray[np.float64], std: NDArray[np.float64], kappa: float) -> Posterior:
    """Gives the Posterior of the given mean and std with its merit."""
    return Posterior(mean=mean, std=std, merit=merit(mean, std, kappa))
