"""Random 7th-order spline reward functions on [0, 1]: the problem set of the paper's III-A.

The paper says only "100 randomly generated 7th order spline reward functions", rewards with
"uniform noise of width 0.1, but restricted to a range of [0, 1]". The construction chosen here:

- a B-spline of degree 7 (`scipy.interpolate.BSpline`) with `n_coefficients = 12` coefficients
  drawn i.i.d. from N(0, 1);
- uniform knots with spacing h = 1 / (n_coefficients - 7), extended 7 spans beyond each end, so
  [0, 1] is covered by 5 full spans and every point of it is a blend of 8 basis functions (no
  clamped ends, so the ends are neither pinned nor special);
- min-max scaled into [0, 1]: the extremes are located on a grid of 4,001 points and refined by a
  bounded scalar search, so the scaled function has minimum 0 and maximum 1.

Function i of seed s is drawn from `numpy.random.default_rng([s, i])`, so the first N functions
of a seed are the same whatever N is, and the same seed always gives the same functions.

A trial at x returns clip(f(x) + u, 0, 1) with u ~ U(-w/2, w/2), w = 0.1. The figure of merit is
the *expected* reward g(f(x)) = E[clip(f(x) + u, 0, 1)], in closed form (`expected_reward`); its
maximum over x is g(1) = 1 - w/8 = 0.9875, the "maximum expected reward given the noise" line.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from numpy.typing import ArrayLike, NDArray
from scipy.interpolate import BSpline
from scipy.optimize import minimize_scalar

DEGREE = 7
N_COEFFICIENTS = 12
NOISE_WIDTH = 0.1
_SCAN_POINTS = 4001


def _ramp_mean(a: NDArray[np.float64], half_width: float) -> NDArray[np.float64]:
    """Give E[max(a + u, 0)] for u ~ U(-half_width, half_width), elementwise."""
    inside = (a + half_width) ** 2 / (4.0 * half_width)
    return np.where(a <= -half_width, 0.0, np.where(a >= half_width, a, inside))


def expected_reward(value: ArrayLike, noise_width: float = NOISE_WIDTH) -> NDArray[np.float64]:
    """Give E[clip(v + u, 0, 1)], u ~ U(-w/2, w/2): the noise-free worth of a point of value v.

    clip(y, 0, 1) = y - max(y - 1, 0) + max(-y, 0), and each ramp has a closed-form mean.
    """
    v = np.asarray(value, dtype=float)
    if noise_width <= 0.0:
        return np.clip(v, 0.0, 1.0)
    h = noise_width / 2.0
    return v - _ramp_mean(v - 1.0, h) + _ramp_mean(-v, h)


def max_expected_reward(noise_width: float = NOISE_WIDTH) -> float:
    """Give the best expected reward any point can have: g(1), since g is increasing in v."""
    return float(expected_reward(1.0, noise_width))


@dataclass(frozen=True)
class SplineReward:
    """One reward function: a degree-7 B-spline on [0, 1], min-max scaled into [0, 1]."""

    spline: BSpline
    low: float  # the spline's minimum on [0, 1]
    high: float  # its maximum
    argmax: float  # where the scaled function reaches 1
    noise_width: float = NOISE_WIDTH

    def value(self, x: ArrayLike) -> NDArray[np.float64]:
        """Give the noise-free function value f(x) in [0, 1]."""
        raw = self.spline(np.clip(np.asarray(x, dtype=float), 0.0, 1.0))
        return np.clip((raw - self.low) / (self.high - self.low), 0.0, 1.0)

    def expected(self, x: ArrayLike) -> NDArray[np.float64]:
        """Give the expected (noise-averaged) reward of x, the benchmark's figure of merit."""
        return expected_reward(self.value(x), self.noise_width)

    def sample(self, x: ArrayLike, rng: np.random.Generator) -> float:
        """Give one noisy trial at x: clip(f(x) + U(-w/2, w/2), 0, 1)."""
        v = float(self.value(np.asarray(x, dtype=float).reshape(-1)[0]))
        u = rng.uniform(-self.noise_width / 2.0, self.noise_width / 2.0)
        return float(np.clip(v + u, 0.0, 1.0))

    @property
    def max_expected(self) -> float:
        """Give the best expected reward of this function (the same for all: g(1))."""
        return max_expected_reward(self.noise_width)


def _refine(fun: BSpline, grid: NDArray[np.float64], i: int, sign: float) -> tuple[float, float]:
    """Give (x, value) of the extremum of `sign * fun` near grid point i, refined between its
    neighbours (the grid only brackets it)."""
    lo = grid[max(i - 1, 0)]
    hi = grid[min(i + 1, grid.size - 1)]
    res = minimize_scalar(
        lambda x: -sign * float(fun(x)), bounds=(lo, hi), method="bounded", options={"xatol": 1e-10}
    )
    best_x, best = float(grid[i]), float(fun(grid[i]))
    if sign * float(fun(res.x)) > sign * best:
        best_x, best = float(res.x), float(fun(res.x))
    return best_x, best


def make_function(rng: np.random.Generator, noise_width: float = NOISE_WIDTH) -> SplineReward:
    """Give one random reward function drawn from rng (construction in the module docstring)."""
    n_spans = N_COEFFICIENTS - DEGREE
    h = 1.0 / n_spans
    # n + k + 1 uniform knots; the base interval [t_k, t_n] is exactly [0, 1].
    knots = (np.arange(N_COEFFICIENTS + DEGREE + 1) - DEGREE) * h  # (n + k + 1,)
    coefficients = rng.standard_normal(N_COEFFICIENTS)  # (n,)
    spline = BSpline(knots, coefficients, DEGREE, extrapolate=False)
    grid = np.linspace(0.0, 1.0, _SCAN_POINTS)
    values = spline(grid)
    _, low = _refine(spline, grid, int(np.argmin(values)), -1.0)
    argmax, high = _refine(spline, grid, int(np.argmax(values)), 1.0)
    return SplineReward(spline=spline, low=low, high=high, argmax=argmax, noise_width=noise_width)


def make_functions(n: int, seed: int, noise_width: float = NOISE_WIDTH) -> list[SplineReward]:
    """Give the first n reward functions of a seed; function i comes from rng([seed, i])."""
    if n < 1:
        raise ValueError(f"need at least one function, got n={n}")
    return [make_function(np.random.default_rng([seed, i]), noise_width) for i in range(n)]
