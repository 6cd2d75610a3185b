"""The Gaussian-process posterior of the return, in whitened coordinates.

Notation (paper, Sec. II-A), all in whitened coordinates z = u / widths, where the kernel's W is
the identity:

- ``Y``   (n, d)  stored points y_j (told trials, then pending "believers")
- ``t``   (n,)    their targets (already shifted/scaled by the caller)
- ``a``           amplitude σa, k(z, y) = a² exp(-½ ‖z - y‖²) (the paper's Gaussian kernel;
                  ``kernel`` "matern52" is the Matérn 5/2 one instead, see ``_kernels``)
- ``s``           noise σs, the Gram matrix is K + s² I = L Lᵀ, ``L`` (n, n) lower triangular;
                  ``noise_var`` (n,) holds each point's s² (pending believers get less, so that
                  σ collapses at them)
- ``alpha`` (n,)  α = (K + s² I)⁻¹ t
- ``Z``   (q, d)  query points; ``Ks`` (q, n) their kernel rows k(z_q, y_j)

μ(z) = k(z)ᵀ α and v(z) = a² - k(z)ᵀ (K + s² I)⁻¹ k(z), prior mean zero. The inverse is never
formed in the hot path (triangular solves); it is formed once, lazily, for the mode search's
bounds, which need its entries (the paper's γ_ij).
"""

from __future__ import annotations

from dataclasses import dataclass, field
from functools import cached_property

import numpy as np
import scipy.linalg
from numpy.typing import NDArray

from ._kernels import gradient_weights, kernel_of

# Smallest posterior variance reported, relative to a²: round-off can push a²-kᵀAk below zero.
VARIANCE_FLOOR = 1e-12
# Jitter added to the diagonal only when a Cholesky fails, relative to the mean diagonal.
_FIRST_JITTER = 1e-10
_MAX_JITTER = 1e-2
_TRTRS = scipy.linalg.lapack.dtrtrs


def solve_lower(
    L: NDArray[np.float64], B: NDArray[np.float64], *, transpose: bool = False
) -> NDArray[np.float64]:
    """Gives L⁻¹ B (or L⁻ᵀ B) for a lower-triangular float64 L (n, n) and B (n, k).

    The LAPACK call ``scipy.linalg.solve_triangular(L, B, lower=True, check_finite=False)``
    makes, with the same arguments (so the same numbers to the bit), without its per-call
    validation and batching wrapper: the mode search solves about 90 times per ask, and at
    N = 200 that wrapper was a tenth of an ask.
    """
    if B.size == 0:
        return np.zeros(B.shape)
    trans = 1 if transpose else 0
    if L.flags.f_contiguous:
        x, info = _TRTRS(L, B, lower=1, trans=trans)
    else:  # trtrs expects Fortran order: solve the transposed system, as scipy does
        x, info = _TRTRS(L.T, B, lower=0, trans=1 - trans)
    if info != 0:
        raise np.linalg.LinAlgError(f"triangular solve failed (LAPACK trtrs info {info})")
    return x


def squared_distances(
    Z: NDArray[np.float64], Y: NDArray[np.float64], Y_sq: NDArray[np.float64] | None = None
) -> NDArray[np.float64]:
    """Gives the (q, n) matrix of squared Euclidean distances between rows of Z and Y
    (``Y_sq``, if given, holds the rows' squared norms)."""
    if Y_sq is None:
        Y_sq = (Y * Y).sum(1)
    sq = (Z * Z).sum(1)[:, None] + Y_sq[None, :] - 2.0 * (Z @ Y.T)
    return np.maximum(sq, 0.0)  # (q, n); round-off can make tiny distances negative


def kernel(
    Z: NDArray[np.float64], Y: NDArray[np.float64], amplitude: float, name: str = "gaussian"
) -> NDArray[np.float64]:
    """Gives the (q, n) kernel in whitened coordinates: a² exp(-½ ‖z - y‖²) for the Gaussian."""
    return kernel_of(name, squared_distances(Z, Y), amplitude**2)


def cholesky_with_jitter(K: NDArray[np.float64]) -> NDArray[np.float64]:
    """Gives the lower Cholesky factor of K, adding a growing diagonal jitter only on failure."""
    try:
        return scipy.linalg.cholesky(K, lower=True, check_finite=False)
    except scipy.linalg.LinAlgError:
        pass
    scale = float(np.mean(np.abs(np.diag(K)))) if K.size else 1.0
    if not np.isfinite(scale) or scale <= 0.0:
        scale = 1.0
    jitter = _FIRST_JITTER * scale
    while jitter <= _MAX_JITTER * scale:
        try:
            return scipy.linalg.cholesky(
                K + jitter * np.eye(K.shape[0]), lower=True, check_finite=False
            )
        except scipy.linalg.LinAlgError:
            jitter *= 10.0
    raise ValueError(
        "the Gram matrix is not positive definite even with jitter: "
        "increase the noise setting or check the data for NaN"
    )


@dataclass(frozen=True)
class Gradients:
    """μ, σ, v at q points and their gradients in whitened coordinates."""

    mean: NDArray[np.float64]  # (q,)
    var: NDArray[np.float64]  # (q,)
    std: NDArray[np.float64]  # (q,)
    grad_mean: NDArray[np.float64]  # (q, d)
    grad_var: NDArray[np.float64]  # (q, d)
    grad_std: NDArray[np.float64]  # (q, d)
    sq_dist: NDArray[np.float64] = field(repr=False)  # (q, n) ‖z_q - y_j‖²


@dataclass(frozen=True)
class Values:
    """μ and v at q points, with the (q, n) kernel rows and the (n, q) V = L⁻¹ k behind them."""

    sq_dist: NDArray[np.float64] = field(repr=False)  # (q, n) ‖z_q - y_j‖²
    Ks: NDArray[np.float64] = field(repr=False)  # (q, n) k(z_q, y_j)
    V: NDArray[np.float64] = field(repr=False)  # (n, q)
    mean: NDArray[np.float64]  # (q,)
    var: NDArray[np.float64]  # (q,)

    def take(self, rows: NDArray[np.intp]) -> Values:
        """Gives the values of the points `rows` only."""
        return Values(
            sq_dist=self.sq_dist[rows],
            Ks=self.Ks[rows],
            V=self.V[:, rows],
            mean=self.mean[rows],
            var=self.var[rows],
        )


@dataclass(frozen=True)
class GaussianProcess:
    """The GP posterior given stored points, targets and fixed hyperparameters."""

    Y: NDArray[np.float64]  # (n, d)
    t: NDArray[np.float64]  # (n,)
    amplitude: float
    noise: float
    noise_var: NDArray[np.float64] = field(repr=False)  # (n,)
    L: NDArray[np.float64] = field(repr=False)  # (n, n)
    alpha: NDArray[np.float64] = field(repr=False)  # (n,)
    kernel: str = "gaussian"  # see _kernels

    @classmethod
    def condition(
        cls,
        Y: NDArray[np.float64],
        t: NDArray[np.float64],
        amplitude: float,
        noise: float,
        noise_var: NDArray[np.float64] | None = None,
        kernel_name: str = "gaussian",
    ) -> GaussianProcess:
        """Gives the posterior after conditioning the zero-mean prior on (Y, t).

        Each point has noise variance σs² unless ``noise_var`` (n,) says otherwise.
        """
        Y = np.atleast_2d(np.asarray(Y, dtype=float))
        t = np.asarray(t, dtype=float)
        n = len(t)
        K = kernel(Y, Y, amplitude, kernel_name)  # (n, n)
        nv = np.full(n, float(noise) ** 2) if noise_var is None else np.asarray(noise_var, float)
        K[np.diag_indices(n)] += nv  # K + σs² I
        L = cholesky_with_jitter(K)
        alpha = scipy.linalg.cho_solve((L, True), t, check_finite=False)  # α = (K + σs² I)⁻¹ t
        return cls(
            Y=Y,
            t=t,
            amplitude=float(amplitude),
            noise=float(noise),
            noise_var=nv,
            L=L,
            alpha=alpha,
            kernel=kernel_name,
        )

    def extend(
        self,
        Y_new: NDArray[np.float64],
        t_new: NDArray[np.float64],
        noise_var_new: NDArray[np.float64],
    ) -> GaussianProcess:
        """Gives the posterior conditioned on the stored points and (Y_new, t_new) too.

        The same posterior as `condition` on the stacked data, in O(n² m) instead of O((n+m)³)
        for m new points: the Cholesky factor grows by a block row,

            K + S = [[K₁₁, K₁₂], [K₂₁, K₂₂]] = [[L, 0], [B, C]] [[L, 0], [B, C]]ᵀ,
            B = (L⁻¹ K₁₂)ᵀ (m, n),  C = chol(K₂₂ + S₂ - B Bᵀ) (m, m),

        where S holds each point's noise variance. (Jitter, when needed, goes on C only.)
        """
        Y_new = np.atleast_2d(np.asarray(Y_new, dtype=float))
        m = Y_new.shape[0]
        if m == 0:
            return self
        t_new = np.asarray(t_new, dtype=float)
        nv_new = np.asarray(noise_var_new, dtype=float)
        n = self.n
        if n == 0:
            return GaussianProcess.condition(
                Y_new, t_new, self.amplitude, self.noise, nv_new, self.kernel
            )
        K12 = kernel(self.Y, Y_new, self.amplitude, self.kernel)  # (n, m)
        B = solve_lower(self.L, K12).T  # (m, n)
        schur = kernel(Y_new, Y_new, self.amplitude, self.kernel) - B @ B.T  # (m, m)
        schur[np.diag_indices(m)] += nv_new
        C = cholesky_with_jitter(schur)
        L = np.zeros((n + m, n + m))
        L[:n, :n] = self.L
        L[n:, :n] = B
        L[n:, n:] = C
        t = np.concatenate([self.t, t_new])
        alpha = scipy.linalg.cho_solve((L, True), t, check_finite=False)
        return GaussianProcess(
            Y=np.vstack([self.Y, Y_new]),
            t=t,
            amplitude=self.amplitude,
            noise=self.noise,
            noise_var=np.concatenate([self.noise_var, nv_new]),
            L=L,
            alpha=alpha,
            kernel=self.kernel,
        )

    @property
    def n(self) -> int:
        """Gives the number of stored points."""
        return int(self.t.shape[0])

    @cached_property
    def _row_sq(self) -> NDArray[np.float64]:
        """Gives the stored points' squared norms (n,)."""
        return (self.Y * self.Y).sum(1)

    @cached_property
    def inverse(self) -> NDArray[np.float64]:
        """Gives A = (K + σs² I)⁻¹ (n, n), formed once for the mode search's bounds."""
        return scipy.linalg.cho_solve((self.L, True), np.eye(self.n), check_finite=False)

    def values(self, Z: NDArray[np.float64]) -> Values:
        """Gives μ and v at Z (q, d) with the kernel rows and V = L⁻¹ k(z) they came from."""
        q = Z.shape[0]
        a2 = self.amplitude**2
        if self.n == 0:
            return Values(
                sq_dist=np.zeros((q, 0)),
                Ks=np.zeros((q, 0)),
                V=np.zeros((0, q)),
                mean=np.zeros(q),
                var=np.full(q, a2),
            )
        sq_dist = squared_distances(Z, self.Y, self._row_sq)  # (q, n)
        Ks = kernel_of(self.kernel, sq_dist, a2)  # (q, n) Sec. II-A kernel, W = I
        mean = Ks @ self.alpha  # μ = k(z)ᵀ α
        V = solve_lower(self.L, Ks.T)  # (n, q)
        var = a2 - np.einsum("nq,nq->q", V, V)  # v = a² - k(z)ᵀ (K + σs² I)⁻¹ k(z)
        return Values(
            sq_dist=sq_dist, Ks=Ks, V=V, mean=mean, var=np.maximum(var, VARIANCE_FLOOR * a2)
        )

    def mean_var(self, Z: NDArray[np.float64]) -> tuple[NDArray[np.float64], NDArray[np.float64]]:
        """Gives the posterior mean and variance (q,) at Z (q, d)."""
        v = self.values(Z)
        return v.mean, v.var

    def gradients(self, Z: NDArray[np.float64], values: Values | None = None) -> Gradients:
        """Gives μ, v, σ at Z (q, d) and their gradients with respect to z.

        ``values``, if given, must be ``self.values(Z)``: its kernel rows and V are reused, so
        the gradients cost one more triangular solve, and μ and v are those numbers exactly.
        """
        q, d = Z.shape
        a2 = self.amplitude**2
        if self.n == 0:
            zeros = np.zeros((q, d))
            return Gradients(
                mean=np.zeros(q),
                var=np.full(q, a2),
                std=np.full(q, self.amplitude),
                grad_mean=zeros,
                grad_var=zeros,
                grad_std=zeros,
                sq_dist=np.zeros((q, 0)),
            )
        v = self.values(Z) if values is None else values
        mean, var, Ks = v.mean, v.var, v.Ks
        std = np.sqrt(var)
        # A k(z) = L⁻ᵀ (L⁻¹ k(z)): the second half of a Cholesky solve.
        W = solve_lower(self.L, v.V, transpose=True).T  # (q, n)
        # ∂k(z, y_j)/∂z = G_j (y_j - z), G = k for the Gaussian kernel (_kernels), so
        # Σ_j c_j ∂k_j = (G∘c) Y - (Σ_j G∘c) z.
        G = gradient_weights(self.kernel, v.sq_dist, Ks, a2)  # (q, n)
        Ka = G * self.alpha  # (q, n)
        grad_mean = Ka @ self.Y - Ka.sum(1)[:, None] * Z  # Eq. 2's ∂μ (W = I)
        Kw = G * W  # (q, n)
        grad_var = -2.0 * (Kw @ self.Y - Kw.sum(1)[:, None] * Z)  # ∂v = -2 (∂k)ᵀ A k
        grad_std = grad_var / (2.0 * std[:, None])  # ∂σ = ∂v / (2σ)
        return Gradients(
            mean=mean,
            var=var,
            std=std,
            grad_mean=grad_mean,
            grad_var=grad_var,
            grad_std=grad_std,
            sq_dist=v.sq_dist,
        )
