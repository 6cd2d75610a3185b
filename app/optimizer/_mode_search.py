"""The mode search of Sec. II-C: Eq. 2's bounded step, run from many starts at once.

Notation (whitened coordinates z = u / widths, W = I; see ``_gp``):

- ``gp``     the posterior: stored points Y (n, d), α (n,), A = (K + σs² I)⁻¹ (n, n), a = σa
- ``Z``      (S, d) the current point x_n of each of S starts; ``D`` (S, n) ‖z - y_j‖
- ``r``      (S,) the radius of the ball the bounds hold on (≤ m, the max step)
- midpoints  c_ij = (y_i + y_j) / 2 and Δ_ij = ‖y_i - y_j‖; ρ_ij = ‖z - c_ij‖ with
             ρ_ij² = ½ D_i² + ½ D_j² - ¼ Δ_ij²

The paper's sum-of-Gaussians form (Sec. II-A, with the constants checked: the product of the
Gaussians at y_i and y_j is exp(-¼ Δ_ij²) exp(-ρ_ij²)):

    μ(z) = Σ_j α_j a² exp(-½ D_j²)
    v(z) = a² - Σ_ij γ_ij a² exp(-ρ_ij²),   γ_ij = a² A_ij exp(-¼ Δ_ij²)

Per-Gaussian bounds over a ball of radius r (each Gaussian is radial, so its worst point in the
ball is its closest approach, distance (D - r)⁺, or its farthest, D + r):

- H1(δ) = sup_{ρ≥δ} ‖∂² exp(-½ρ²)‖ = sup max(|ρ²-1|, 1) exp(-½ρ²), ≤ exp(-δ²/6) (the paper's)
- H2(δ) = sup_{ρ≥δ} ‖∂² exp(-ρ²)‖ = 2 H1(√2 δ)

Superposition (Sec. II-C): q(μ) = a² Σ_j |α_j| H1((D_j - r)⁺), exact and O(S n). For v the
superposition runs over n² midpoints; instead of O(S n² d) distances it uses a Gaussian
envelope H2((ρ - r)⁺) ≤ C_β(r) exp(-β ρ²), β < 1, which factorises,

    exp(-β ρ_ij²) = exp(-½β D_i²) exp(-½β D_j²) exp(¼β Δ_ij²),

so Σ_ij |γ_ij| H2(...) ≤ C_β uᵀ G_β u with u_i = exp(-½β D_i²): one matrix product (BLAS) per
β instead of S n² transcendental functions. The bound used is the smallest over a few β.

p(v), a positive lower bound of v on the ball, is the largest of three valid bounds:
superposition (a² - Σ_{γ>0} γ_ij a² max_ball exp(-ρ²), the γ<0 terms only add), a Taylor
bound v(z) - ‖∂v‖ r - ½ q(v) r², and a floor that can never be ≤ 0: the posterior precision
of f(z) is at most 1/a² + Σ_j k(z, y_j)² / (a⁴ σs²) (f(y_j) = β_j f(z) + e_j, and the residual
noise covariance is at least diag(σ_j²)), so v ≥ 1 / (1/a² + Σ_j max_ball k(·, y_j)² / (a⁴ σ_j²)).

Tighter, data-free curvature bounds, used where they are smaller. Along a unit direction e let
g(τ) = f(z + τe); for the whitened kernel Var g' = a² and Var g'' = 3a² a priori, and a
posterior variance never exceeds the prior one. With v = Var(g | data) and σ = √v,

    σ'' = [Cov(g'', g) + Var(g') - Cov(g', g)² / v] / σ ≥ Cov(g'', g) / σ ≥ -√(Var g'') ≥ -√3 a,

the middle terms being a conditional variance (≥ 0) and the last step Cauchy-Schwarz. So the
merit's σ part can never curve down faster than √3 a, whatever the data; the Sec. II-D
argument needs only this one-sided bound. For μ, which lies in the kernel's RKHS with norm²
αᵀKα, Cauchy-Schwarz gives |μ''| ≤ √3 a ‖μ‖_H. The superposition bounds sum |α_j| and |γ_ij|,
and with clustered data and little noise the signed coefficients cancel in μ and v but not in
the bounds (measured: q(v) = 1410 for 10 points in 1-D with σs = 0.1, against 1.7 for the
data-free σ bound), and Eq. 2's steps shrink to 1e-4 widths: the data-free bounds keep them usable.

The derivation of the data-free bounds needs of the kernel only Var g'' = λ4 a² (its fourth
spectral moment): with the Matérn 5/2 kernel of ``_kernels`` (λ4 = 25) they hold with 5a for
√3 a. The superposition bounds are sums of Gaussians and hold for the Gaussian kernel only, so
with any other kernel every step uses the data-free ones (``BoundTerms.superposition``).

Step (Eq. 2): s = ∂M / (q(μ) + κ q(v) / √p(v)), each term the smaller of the superposition and
the data-free bound, truncated to ‖s‖ ≤ r. With many data the data-free bounds win almost
everywhere; where two kernel sums per start (cheap lower bounds of the superposition ones, kept
up to date with the points) prove that they win at every start, the superposition is skipped:
the same step, bit for bit (``BoundTerms.data_free_wins``). The ball shrinks to about
twice the last step and grows back when the step is truncated: a smaller ball gives tighter
bounds, and every step is still an Eq. 2 step on a ball of radius ≤ m. A step leaving the box
is clipped back; clipping each coordinate keeps the step's sign and shrinks it, so the Sec. II-D
lower bound on the merit gain stays non-negative. A guard makes M non-decreasing in floating
point (and covers the -∂v∂vᵀ/(4σ³) part of ∂²σ that the paper's q(v)/√p(v) omits): a step
that would lower M is halved until it does not, or dropped.
"""

from __future__ import annotations

import itertools
import time
from dataclasses import dataclass
from functools import lru_cache

import numpy as np
from numpy.typing import NDArray

from ._gp import GaussianProcess, Values, squared_distances
from ._kernels import FOURTH_MOMENT
from ._merit import merit, merit_gradient

# Exponents β of the Gaussian envelopes; the tightest wins per start. Small β has a small
# constant (good for near midpoints), larger β decays faster (good for far ones).
ENVELOPE_BETAS = (0.3, 0.6)
# The ball radius takes values m 2^-k; below m 2^-(LEVELS-1) it stops shrinking.
RADIUS_LEVELS = 30
_GUARD_HALVINGS = 30
_LOG2 = float(np.log(2.0))
_U_STAR = 3.0 - 2.0 * _LOG2  # where exp(-u/2) meets the plateau 2 exp(-3/2) of H1
# The shortcut of ``BoundTerms.data_free_wins`` compares cheap lower bounds of the
# superposition bounds with the data-free ones; this relative slack covers the round-off of
# both sides (≤ 1e-12 for n sums of ulp-accurate terms) many times over. Below the floor,
# subnormal terms could round up by more than that, and the shortcut is not taken.
_SHORTCUT_SLACK = 1e-9
_SHORTCUT_FLOOR = 1e-200


def log_h1(delta: NDArray[np.float64]) -> NDArray[np.float64]:
    """Gives log H1(δ), the log of sup_{ρ≥δ} ‖∂² exp(-½ρ²)‖ (Sec. II-C bound for μ's Gaussians)."""
    u = np.asarray(delta, dtype=float) ** 2
    with np.errstate(divide="ignore", invalid="ignore"):
        tail = np.log(np.maximum(u - 1.0, 1e-300)) - 0.5 * u
    return np.where(u <= _U_STAR, -0.5 * u, np.where(u <= 3.0, _LOG2 - 1.5, tail))


def log_h2(delta: NDArray[np.float64]) -> NDArray[np.float64]:
    """Gives log H2(δ), the log of sup_{ρ≥δ} ‖∂² exp(-ρ²)‖ = 2 H1(√2 δ) (bound for v's)."""
    return _LOG2 + log_h1(np.sqrt(2.0) * np.asarray(delta, dtype=float))


@lru_cache(maxsize=64)
def envelope_constants(max_step: float) -> tuple[NDArray[np.float64], NDArray[np.float64]]:
    """Gives C_β(r) for H2((ρ-r)⁺) and for exp(-((ρ-r)⁺)²), each (RADIUS_LEVELS, len(BETAS)).

    C_β(r) = sup_ρ f((ρ - r)⁺) exp(β ρ²), taken on a fine grid up to where the product is
    decreasing for good, then raised by 1 % so that the grid cannot miss the peak.
    """
    radii = max_step * 2.0 ** -np.arange(RADIUS_LEVELS)
    c_h2 = np.empty((RADIUS_LEVELS, len(ENVELOPE_BETAS)))
    c_g2 = np.empty_like(c_h2)
    for b, beta in enumerate(ENVELOPE_BETAS):
        for k, r in enumerate(radii):
            rho = np.linspace(0.0, r / (1.0 - beta) + 12.0 / np.sqrt(1.0 - beta), 40001)
            delta = np.maximum(rho - r, 0.0)
            c_h2[k, b] = 1.01 * np.exp(np.max(log_h2(delta) + beta * rho**2))
            c_g2[k, b] = 1.01 * np.exp(np.max(-(delta**2) + beta * rho**2))
    return c_h2, c_g2


@dataclass(frozen=True)
class LocalBounds:
    """q(μ), q(v) and p(v) on the ball of radius r around each of S points, each (S,)."""

    q_mean: NDArray[np.float64]
    q_var: NDArray[np.float64]
    p_var: NDArray[np.float64]


class BoundTerms:
    """The per-data quantities the bounds need, computed once per posterior (the n² ones lazily)."""

    def __init__(self, gp: GaussianProcess, max_step: float) -> None:
        self.gp = gp
        self.max_step = float(max_step)
        self.c_h2, self.c_g2 = envelope_constants(self.max_step)
        self._radii = self.max_step * 2.0 ** -np.arange(RADIUS_LEVELS, dtype=float)  # m 2^-k
        self.radius_min = self.max_step * 2.0 ** -(RADIUS_LEVELS - 1)
        n = gp.n
        # Data-free curvature bounds (derivation at the top): -∂²σ ≤ √3 a along any direction,
        # and |∂²μ| ≤ √3 a ‖μ‖_H with ‖μ‖_H² = αᵀKα = tᵀα - Σ σ_j² α_j².
        rkhs_sq = float(gp.t @ gp.alpha - gp.alpha @ (gp.noise_var * gp.alpha)) if n else 0.0
        # (√3 is √λ4 of the Gaussian kernel; other kernels have their own, see _kernels.)
        root = np.sqrt(FOURTH_MOMENT[gp.kernel])
        self.q_std_global = float(root * gp.amplitude)
        self.q_mean_global = float(root * gp.amplitude * np.sqrt(max(rkhs_sq, 0.0)))
        # The superposition bounds are sums of Gaussians: other kernels use the data-free ones.
        self.superposition = gp.kernel == "gaussian"
        self._diag_lower = _diagonal_lower(gp)  # (n,)
        self._shortcut_terms(gp)
        self._G: list[tuple[NDArray[np.float64], NDArray[np.float64]]] | None = None

    def _matrices(self) -> list[tuple[NDArray[np.float64], NDArray[np.float64]]]:
        """Gives, per β, G_β = a⁴ |A| exp(-(1-β) Δ²/4) and its part with A > 0 (n, n)."""
        if self._G is None:
            gp = self.gp
            a4 = gp.amplitude**4
            A = gp.inverse  # (n, n)
            delta_sq = _pairwise_sq(gp.Y)  # (n, n) Δ_ij²
            A_abs = np.abs(A)
            A_pos = np.maximum(A, 0.0)
            self._G = []
            for beta in ENVELOPE_BETAS:
                E = a4 * np.exp(-(1.0 - beta) * 0.25 * delta_sq)  # (n, n) Gaussian envelope form
                self._G.append((A_abs * E, A_pos * E))
        return self._G

    def radius(self, level: NDArray[np.intp]) -> NDArray[np.float64]:
        """Gives the ball radius m 2^-k of each level k."""
        return self._radii[level]

    def _shortcut_terms(self, gp: GaussianProcess) -> None:
        """Sets what ``data_free_wins`` needs, once per posterior (derivation there)."""
        a2 = gp.amplitude**2
        self.kernel_weights = kernel_weights(gp)  # (n, 2), columns |α_j| and d_j
        total = np.float64(self._diag_lower.sum())  # W = Σ_j d_j
        with np.errstate(all="ignore"):  # inf or NaN here only means no shortcut
            # Exponent p_β of s in each β's lower bound, and C_β(r) W^(1-p) a^(-2p) per level,
            # so that the bound is coefficient · (a² s)^p with a² s the second kernel sum.
            self._shortcut_powers = tuple(max(2.0 * beta, 1.0) for beta in ENVELOPE_BETAS)
            scale = [total ** (1.0 - p) * np.float64(a2) ** -p for p in self._shortcut_powers]
            self._shortcut_coefficients = self.c_h2 * np.array(scale)  # (RADIUS_LEVELS, β)
            # Each sum at least _SHORTCUT_FLOOR of its largest value a² Σ_j w_j (all x_j = 1).
            self._shortcut_floor = _SHORTCUT_FLOOR * (a2 * self.kernel_weights.sum(0) + gp.n)
        keep = 1.0 - _SHORTCUT_SLACK
        self._mean_threshold = self.q_mean_global / keep
        self._std_threshold = self.q_std_global / keep

    def data_free_wins(
        self, kernel_sums: NDArray[np.float64], std: NDArray[np.float64], level: NDArray[np.intp]
    ) -> bool:
        """Tells whether, at every one of the S points, both data-free curvature bounds are
        provably below the superposition ones, so that Eq. 2's denominator is the data-free
        q(μ) + κ √3 a there whatever ``bounds`` would give: then it need not run.

        ``kernel_sums`` (S, 2) holds Σ_j k(z, y_j) w_j for the columns w of ``kernel_weights``
        at the centres, ``std`` (S,) σ = √v there. With x_j = exp(-½ D_j²) = k(z, y_j) / a²:

        - q(μ) = a² Σ_j |α_j| H1((D_j - r)⁺) ≥ a² Σ_j |α_j| x_j, as H1(δ) ≥ exp(-½δ²) (each
          branch of ``log_h1``) and (D - r)⁺ ≤ D.
        - ``bounds`` runs the superposition for v only where its diagonal lower bound, the
          smallest over β of C_β(r) Σ_j d_j exp(-β D_j²) with d_j = ``_diag_lower``, is below
          √3 a √v. Here exp(-β D²) = x^(2β) with x ≤ 1: for 2β ≤ 1, x^(2β) ≥ x; for 2β > 1,
          Jensen (t ↦ t^(2β) convex) gives Σ_j d_j x_j^(2β) ≥ W (s / W)^(2β), with
          s = Σ_j d_j x_j and W = Σ_j d_j. Where the superposition is skipped, q(v) = inf, and
          q(v)/√p(v) gives way to √3 a whatever p(v) is.

        Both are all-or-nothing: ``bounds`` on a subset of the rows could round differently
        (its matrix products depend on the batch), so the shortcut holds for all or for none.
        """
        if not self.superposition:
            return True  # no superposition bounds to compare with: the data-free ones hold
        if self.gp.n == 0 or not (kernel_sums >= self._shortcut_floor).all():
            return False
        if not (kernel_sums[:, 0] >= self._mean_threshold).all():  # q(μ) ≥ a² Σ_j |α_j| x_j
            return False
        coefficients = self._shortcut_coefficients[level]  # (S, β)
        threshold = self._std_threshold * std
        for b, power in enumerate(self._shortcut_powers):
            sums = kernel_sums[:, 1] if power == 1.0 else kernel_sums[:, 1] ** power
            if not (coefficients[:, b] * sums >= threshold).all():  # ≤ bounds' diagonal one
                return False
        return True

    def bounds(
        self,
        sq_dist: NDArray[np.float64],
        var: NDArray[np.float64],
        grad_var_norm: NDArray[np.float64],
        level: NDArray[np.intp],
        needed_below: float | None = None,
    ) -> LocalBounds:
        """Gives q(μ), q(v), p(v) on the balls of radius m 2^-level around the S points.

        ``sq_dist`` (S, n) holds D², ``var`` (S,) v and ``grad_var_norm`` (S,) ‖∂v‖ at the
        centres. With ``needed_below``, the O(n²) superposition for v is skipped at the points
        where q(v)/√p(v) provably cannot be below it (the data-free bound wins there): their
        q(v) is returned as inf and p(v) is the floor.
        """
        gp = self.gp
        a2 = gp.amplitude**2
        S = len(var)
        r = self.radius(level)  # (S,)
        D = np.sqrt(sq_dist)  # (S, n)
        near = np.maximum(D - r[:, None], 0.0)  # (S, n) closest approach of the ball to y_j
        q_mean = a2 * (np.exp(log_h1(near)) @ np.abs(gp.alpha))  # Sec. II-C bound q(μ)
        # Σ_j max_ball k(·, y_j)² / σ_j², each point with its own noise variance
        information = (a2 * a2) * (np.exp(-(near**2)) @ (1.0 / gp.noise_var))
        p_floor = a2 * a2 / (a2 + information)  # information bound: v ≥ 1 / (1/a² + Σ k²/(a⁴σ²))
        U = _envelope_rows(sq_dist)  # (S, n) u_i per β
        todo = np.ones(S, dtype=bool)
        if needed_below is not None and gp.n:
            # The diagonal terms alone (G ≥ 0) bound the superposition from below, and p ≤ v.
            lower = np.min(
                [self.c_h2[level, b] * ((u * u) @ self._diag_lower) for b, u in enumerate(U)],
                axis=0,
            )
            todo = lower / np.sqrt(var) < needed_below
        q_var = np.full(S, np.inf)
        p_sup = np.full(S, -np.inf)
        if todo.any() and gp.n:
            rows = np.flatnonzero(todo)
            for b, (G_abs, G_pos) in enumerate(self._matrices()):
                u = U[b][rows]  # (s, n)
                q_b = self.c_h2[level[rows], b] * np.einsum("sn,sn->s", u @ G_abs, u)
                p_b = a2 - self.c_g2[level[rows], b] * np.einsum("sn,sn->s", u @ G_pos, u)
                q_var[rows] = np.minimum(q_var[rows], q_b)  # Sec. II-C bound q(v), envelope form
                p_sup[rows] = np.maximum(p_sup[rows], p_b)  # superposition lower bound of v
        elif not gp.n:
            q_var[:] = 0.0
        with np.errstate(invalid="ignore"):
            p_taylor = var - grad_var_norm * r - 0.5 * q_var * r**2
        p_taylor = np.where(np.isfinite(p_taylor), p_taylor, -np.inf)
        p_var = np.maximum(np.maximum(p_sup, p_taylor), p_floor)
        return LocalBounds(q_mean=q_mean, q_var=q_var, p_var=p_var)


def _diagonal_lower(gp: GaussianProcess) -> NDArray[np.float64]:
    """Gives d_j = a⁴ / (a² + σ_j²) (n,), a lower bound of a⁴ A_jj, the diagonal of each G_β.

    (A⁻¹)_ii ≥ 1 / (K + σ²I)_ii for a positive definite matrix: a cheap lower bound of the
    diagonal of A, hence of the superposition, used to skip it where it cannot win.
    """
    return gp.amplitude**4 / (gp.amplitude**2 + gp.noise_var)


def kernel_weights(gp: GaussianProcess) -> NDArray[np.float64]:
    """Gives the weights w (n, 2) of the kernel sums Σ_j k(z, y_j) w_j that
    ``BoundTerms.data_free_wins`` needs: |α_j| (for q(μ)) and d_j (for q(v))."""
    return np.column_stack([np.abs(gp.alpha), _diagonal_lower(gp)])


def _envelope_rows(sq_dist: NDArray[np.float64]) -> list[NDArray[np.float64]]:
    """Gives u_i = exp(-½β D_i²) (S, n) per β; a β twice the one before is its square."""
    rows = [np.exp(-0.5 * ENVELOPE_BETAS[0] * sq_dist)]
    for previous, beta in itertools.pairwise(ENVELOPE_BETAS):
        rows.append(rows[-1] ** 2 if beta == 2.0 * previous else np.exp(-0.5 * beta * sq_dist))
    return rows


def _pairwise_sq(Y: NDArray[np.float64]) -> NDArray[np.float64]:
    """Gives the (n, n) squared distances between rows of Y, exactly zero on the diagonal."""
    sq = (Y * Y).sum(1)
    out = np.maximum(sq[:, None] + sq[None, :] - 2.0 * (Y @ Y.T), 0.0)
    np.fill_diagonal(out, 0.0)
    return out


@dataclass(frozen=True)
class Modes:
    """The end points of S mode searches, in whitened coordinates, with their merit."""

    z: NDArray[np.float64]  # (S, d)
    mean: NDArray[np.float64]  # (S,)
    std: NDArray[np.float64]  # (S,)
    merit: NDArray[np.float64]  # (S,)
    iterations: NDArray[np.int64]  # (S,)
    converged: NDArray[np.bool_]  # (S,)
    guarded_steps: int  # steps the floating-point guard had to shrink or drop
    merged: NDArray[np.bool_]  # (S,) stopped beside a start of higher merit (merge_radius)
    timed_out: bool = False  # stopped at the deadline, the starts still climbing where they were


class _State:
    """μ, σ and their gradients at the S current points, updated in place per subset."""

    def __init__(
        self,
        gp: GaussianProcess,
        Z: NDArray[np.float64],
        kappa: float,
        weights: NDArray[np.float64] | None = None,
    ) -> None:
        # (n, 2), see BoundTerms.data_free_wins; BoundTerms has them already
        self.kernel_weights = kernel_weights(gp) if weights is None else weights
        v = gp.values(Z)  # what gp.gradients(Z) would compute first, kept for its kernel rows
        g = gp.gradients(Z, v)
        self.Z = Z.copy()
        self.mean, self.std, self.var = g.mean, g.std, g.var
        self.grad_mean, self.grad_var, self.grad_std = g.grad_mean, g.grad_var, g.grad_std
        self.sq_dist = g.sq_dist
        self.kernel_sums = v.Ks @ self.kernel_weights  # (S, 2) Σ_j k(z, y_j) w_j
        self.merit = merit(g.mean, g.std, kappa)

    _FIELDS = (
        "Z",
        "mean",
        "std",
        "var",
        "grad_mean",
        "grad_var",
        "grad_std",
        "sq_dist",
        "kernel_sums",
        "merit",
    )

    def snapshot(self, idx: NDArray[np.intp]) -> dict[str, NDArray[np.float64]]:
        """Gives copies of every array's rows idx."""
        return {name: getattr(self, name)[idx].copy() for name in self._FIELDS}

    def restore(
        self, idx: NDArray[np.intp], saved: dict[str, NDArray[np.float64]], mask: NDArray[np.bool_]
    ) -> None:
        """Puts the saved rows back where mask holds, bit for bit.

        Recomputing them in another batch could round differently and lower M by an ulp.
        """
        for name in self._FIELDS:
            getattr(self, name)[idx[mask]] = saved[name][mask]

    def update(
        self,
        idx: NDArray[np.intp],
        gp: GaussianProcess,
        Z: NDArray[np.float64],
        kappa: float,
        values: Values | None = None,
    ) -> None:
        """Moves the points idx to Z (len(idx), d) and recomputes their posterior (reusing
        ``values``, gp.values(Z), if given)."""
        if values is None:
            values = gp.values(Z)  # as gp.gradients(Z) would, kept for its kernel rows
        g = gp.gradients(Z, values)
        self.Z[idx] = Z
        self.mean[idx], self.std[idx], self.var[idx] = g.mean, g.std, g.var
        self.grad_mean[idx], self.grad_var[idx] = g.grad_mean, g.grad_var
        self.grad_std[idx], self.sq_dist[idx] = g.grad_std, g.sq_dist
        self.kernel_sums[idx] = values.Ks @ self.kernel_weights
        self.merit[idx] = merit(g.mean, g.std, kappa)


def mode_search(
    gp: GaussianProcess,
    starts: NDArray[np.float64],
    upper: NDArray[np.float64],
    *,
    kappa: float,
    max_step: float,
    tolerance: float,
    max_iterations: int,
    expansions: int = 0,
    merge_radius: float = 0.0,
    terms: BoundTerms | None = None,
    record: list[NDArray[np.float64]] | None = None,
    deadline: float | None = None,
) -> Modes:
    """Gives the modes of M = μ + κσ reached by Eq. 2 from each start (S, d), whitened.

    The search stays in the box [0, upper]; a start stops when its step is below ``tolerance``
    and no longer growing, when no step raises M, or after ``max_iterations`` steps. With
    ``expansions`` > 0, an accepted Eq. 2 step is doubled up to that many times (never beyond
    m) while each doubling raises M further: the same direction and the same guarantee (M never
    drops), but far fewer iterations where the bounds are loose (next to a stored point with
    little noise, where √p(v) is tiny). ``expansions=0`` is the paper's Eq. 2 exactly.
    With ``merge_radius`` > 0, a start that comes within that distance (whitened, in widths) of
    another start of higher merit stops there (``merged``): the two would climb the same hill,
    and the one ahead goes on. 0 (the paper) lets every start climb to its end.
    ``record``, if given, receives a copy of every start's merit before each iteration and at
    the end (the trajectories, for tests and plots). ``deadline`` (a ``time.monotonic()``
    value) makes the search anytime: past it, the starts stop where they are (each step so far
    raised M, so every start ends at least as high as it began) and ``timed_out`` is set.
    """
    if terms is None:
        terms = BoundTerms(gp, max_step)
    S = starts.shape[0]
    st = _State(gp, np.clip(starts, 0.0, upper), kappa, terms.kernel_weights)
    level = np.zeros(S, dtype=np.intp)
    previous = np.zeros(S)
    iterations = np.zeros(S, dtype=np.int64)
    active = np.ones(S, dtype=bool)
    converged = np.zeros(S, dtype=bool)
    merged = np.zeros(S, dtype=bool)
    guarded = 0
    timed_out = False
    upper_mask = _upper_triangle(S)  # for _behind
    for _ in range(max_iterations):
        if record is not None:
            record.append(st.merit.copy())
        idx = np.flatnonzero(active)
        if idx.size == 0:
            break
        if deadline is not None and time.monotonic() > deadline:
            timed_out = True
            break
        grad = merit_gradient(st.grad_mean[idx], st.grad_std[idx], kappa)  # (a, d) ∂M
        level_idx = level[idx]
        if terms.data_free_wins(st.kernel_sums[idx], st.std[idx], level_idx):
            # The minima below would pick the data-free bounds at every start: the same numbers,
            # without the O(a n) superposition (most steps, once the data are many).
            q_mean = np.full(idx.size, terms.q_mean_global)
            q_std = np.full(idx.size, terms.q_std_global)
        else:
            b = terms.bounds(
                st.sq_dist[idx],
                st.var[idx],
                np.linalg.norm(st.grad_var[idx], axis=1),
                level_idx,
                needed_below=terms.q_std_global,
            )
            q_mean = np.minimum(b.q_mean, terms.q_mean_global)
            q_std = np.minimum(b.q_var / np.sqrt(b.p_var), terms.q_std_global)
        denominator = q_mean + kappa * q_std  # Eq. 2: q(μ) + q(v)/√p(v)
        # Far from all data (or with constant rewards) the gradient and the bounds both vanish:
        # a zero step, not 0/0.
        safe = np.where(denominator > 0.0, denominator, np.inf)
        full = grad / safe[:, None]  # (a, d) Eq. 2 step before truncation
        full_norm = _row_norms(full)
        r = terms.radius(level_idx)
        shrink = np.minimum(1.0, r / np.maximum(full_norm, 1e-300))  # ‖s‖ ≤ r ≤ m
        Z_old = st.Z[idx]
        step = np.clip(Z_old + full * shrink[:, None], 0.0, upper) - Z_old  # back into the box
        M_old = st.merit[idx].copy()
        worse = _advance(st, idx, gp, Z_old, step, upper, kappa, max_step, expansions, M_old)
        if worse.any():
            # _advance left these rows as they were: keep them, to put back if no step works.
            saved = st.snapshot(idx)
            for _ in range(_GUARD_HALVINGS):
                if not worse.any():
                    break
                guarded += int(worse.sum())
                step[worse] *= 0.5  # guard: M must not drop (round-off, the omitted σ term)
                st.update(idx[worse], gp, Z_old[worse] + step[worse], kappa)
                worse = st.merit[idx] < M_old
            if worse.any():
                step[worse] = 0.0
                st.restore(idx, saved, worse)
        step_norm = _row_norms(step)
        # The next ball: about twice this Eq. 2 step (minimum/maximum: np.clip's numbers, faster).
        target = np.minimum(np.maximum(2.0 * full_norm, terms.radius_min), max_step)
        level[idx] = np.minimum(
            np.maximum(np.floor(np.log2(max_step / target)), 0), RADIUS_LEVELS - 1
        )
        done = (step_norm <= tolerance) & (step_norm <= previous[idx])
        previous[idx] = step_norm
        iterations[idx] += 1
        converged[idx[done]] = True
        active[idx[done]] = False
        if merge_radius > 0.0:
            behind = _behind(st.Z, st.merit, active, merged, merge_radius, upper_mask)
            merged[behind] = True
            active[behind] = False
    if record is not None:
        record.append(st.merit.copy())
    return Modes(
        z=st.Z,
        mean=st.mean,
        std=st.std,
        merit=st.merit,
        iterations=iterations,
        converged=converged,
        guarded_steps=guarded,
        merged=merged,
        timed_out=timed_out,
    )


def _behind(
    Z: NDArray[np.float64],
    values: NDArray[np.float64],
    active: NDArray[np.bool_],
    merged: NDArray[np.bool_],
    radius: float,
    upper_mask: NDArray[np.bool_],
) -> NDArray[np.intp]:
    """Gives the active starts within `radius` of a start (active or stopped, not merged) of
    higher merit, taken in order of merit so that the best of each cluster goes on.

    ``upper_mask`` (S, S) is True above the diagonal."""
    pool = np.flatnonzero(~merged)
    if not active.any() or pool.size < 2:
        return np.empty(0, dtype=np.intp)
    pool = pool[np.argsort(-values[pool], kind="stable")]
    close = squared_distances(Z[pool], Z[pool]) < radius * radius  # (p, p)
    later = close & upper_mask[: pool.size, : pool.size]  # (p, p) near a start behind it
    keep = np.ones(pool.size, dtype=bool)
    for i in np.flatnonzero(later.any(axis=1)):  # the other rows would remove nothing
        if keep[i]:
            keep &= ~later[i]
    return pool[~keep & active[pool]]


@lru_cache(maxsize=8)
def _upper_triangle(size: int) -> NDArray[np.bool_]:
    """Gives the (size, size) mask that is True above the diagonal (shared, read-only)."""
    mask = np.triu(np.ones((size, size), dtype=bool), 1)
    mask.flags.writeable = False
    return mask


def _row_norms(x: NDArray[np.float64]) -> NDArray[np.float64]:
    """Gives the Euclidean norms along the last axis: np.linalg.norm(x, axis=-1) bit for bit
    (the same sum), without its dispatch."""
    return np.sqrt(np.add.reduce(x * x, axis=-1))


def _advance(
    st: _State,
    idx: NDArray[np.intp],
    gp: GaussianProcess,
    Z_old: NDArray[np.float64],
    step: NDArray[np.float64],
    upper: NDArray[np.float64],
    kappa: float,
    max_step: float,
    expansions: int,
    M_old: NDArray[np.float64],
) -> NDArray[np.bool_]:
    """Moves the starts idx by their steps (in place), each doubled while that raises M.

    A step is doubled up to ``expansions`` times while each doubling raises M and the doubled
    step stays within m. Every doubling is evaluated in one batch: clipping commutes with
    doubling (a coordinate at a wall stays there), so the j-th one is clip(z + 2^j s), and it
    counts only if doublings 1 … j-1 each raised M. The gradients at the point taken reuse its
    kernel rows, so they cost one triangular solve. Gives the rows whose plain step would lower M
    (left in place, for the guard).
    """
    count = expansions + 1
    scales = 2.0 ** np.arange(count)  # (E + 1,) the step, then its doublings
    origin = Z_old[:, None, :]  # (a, 1, d)
    candidates = np.clip(origin + scales[None, :, None] * step[:, None, :], 0.0, upper)
    allowed = np.ones((idx.size, count), dtype=bool)
    if expansions:
        norms = _row_norms(candidates - origin)  # (a, E + 1)
        fits = (2.0 * norms[:, :-1] <= max_step) & (norms[:, :1] > 0.0)
        allowed[:, 1:] = np.logical_and.accumulate(fits, axis=1)
    values = gp.values(candidates[allowed])
    M = np.full(allowed.shape, -np.inf)  # (a, E + 1)
    M[allowed] = merit(values.mean, np.sqrt(values.var), kappa)
    taken = np.logical_and.accumulate(M[:, 1:] > M[:, :-1], axis=1).sum(axis=1)  # (a,) kept
    good = np.flatnonzero(M[:, 0] >= M_old)
    position = np.cumsum(allowed.ravel()) - 1  # row of each allowed candidate in `values`
    final = candidates[good, taken[good]]  # (g, d)
    st.update(idx[good], gp, final, kappa, values.take(position[good * count + taken[good]]))
    step[good] = final - Z_old[good]
    return M[:, 0] < M_old
