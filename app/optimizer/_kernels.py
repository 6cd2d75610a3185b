"""The GP's stationary kernels, as functions of the squared whitened distance s = ‖z - y‖².

- "gaussian" (the paper's, Sec. II-A):  k = a² exp(-½ s)
- "matern52" (Matérn, ν = 5/2):         k = a² (1 + √5 r + 5/3 r²) exp(-√5 r),  r = √s

Both are radial, k = a² φ(s), so one weight per pair carries every derivative the code needs:
with G = -2 a² φ'(s),

    ∂k(z, y)/∂z = G (y - z),    ∂k/∂log ℓ_k = G (Δ_k / ℓ_k)²,

G = k for the Gaussian and G = 5/3 a² (1 + √5 r) exp(-√5 r) for the Matérn.

The mode search's data-free curvature bounds (``_mode_search``) need the fourth spectral
moment λ4 = Var g''(τ) / a² of the prior along a unit direction: 3 for the Gaussian and
3ν² / ((ν - 1)(ν - 2)) = 25 for the Matérn 5/2, whose sample paths are twice differentiable
(ν > 2), so that λ4 is finite. The paper's superposition bounds are sums of Gaussians and hold
for the Gaussian kernel only.
"""

from __future__ import annotations

import numpy as np
from numpy.typing import NDArray

KERNELS = ("gaussian", "matern52")
FOURTH_MOMENT = {"gaussian": 3.0, "matern52": 25.0}
_SQRT5 = float(np.sqrt(5.0))


def kernel_of(name: str, sq_dist: NDArray[np.float64], a2: float) -> NDArray[np.float64]:
    """Gives k from the squared whitened distances (any shape) and a² = σa²."""
    if name == "gaussian":
        return a2 * np.exp(-0.5 * sq_dist)  # Sec. II-A kernel, W = I
    r5 = _SQRT5 * np.sqrt(sq_dist)
    return a2 * (1.0 + r5 + (5.0 / 3.0) * sq_dist) * np.exp(-r5)


def gradient_weights(
    name: str, sq_dist: NDArray[np.float64], K: NDArray[np.float64], a2: float
) -> NDArray[np.float64]:
    """Gives G = -2 a² φ'(s) (same shape as K = kernel_of(name, sq_dist, a2)), so that
    ∂k(z, y)/∂z = G (y - z)."""
    if name == "gaussian":
        return K
    r5 = _SQRT5 * np.sqrt(sq_dist)
    # G / k = 5/3 (1 + √5 r) / (1 + √5 r + 5/3 r²): no second exponential.
    return K * ((5.0 / 3.0) * (1.0 + r5) / (1.0 + r5 + (5.0 / 3.0) * sq_dist))
