"""Shared data for the optimizer's tests: small random GPs in whitened coordinates."""

from __future__ import annotations

import numpy as np

from app.optimizer._gp import GaussianProcess


def random_gp(
    seed: int,
    n: int,
    d: int,
    *,
    amplitude: float = 1.0,
    noise: float = 0.1,
    spread: float = 3.0,
    kernel: str = "gaussian",
) -> GaussianProcess:
    """Gives a GP on n random points in a whitened box of side ``spread`` with smooth targets."""
    rng = np.random.default_rng(seed)
    Y = rng.random((n, d)) * spread
    t = np.sin(Y).sum(1) + 0.1 * rng.standard_normal(n)
    return GaussianProcess.condition(Y, t - t.mean(), amplitude, noise, kernel_name=kernel)
