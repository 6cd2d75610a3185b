"""Gives the test problems of `merit bench peers`, every one as "higher reward is better".

Notation: ``X`` is ``(n, d)`` in a problem's own units, one row a parameter vector; the
functions below return ``(n,)``. Minimisation problems are negated, so a *reward* is always
maximised.

Each problem makes one :class:`Instance` per seed: the same seed gives every peer the same
function (the spline and the shift of Ackley are drawn from it), the same initial points and
the same observation noise, trial by trial (common random numbers).

Normalised reward ``(r - worst) / (best - worst)``, clipped to [0, 1], makes averages across
problems mean something. ``best`` is the known optimum; ``worst`` is the largest cost over the
domain, found as written next to each constant (the supremum where one is known). Problems whose
reward is already in [0, 1] (the splines, the PD task) use ``worst = 0, best = 1``.

Noise: the splines carry the paper's uniform noise of width 0.1, clipped to [0, 1]; the PD task
carries whatever noise its episodes have; the analytic functions are deterministic, as they are
in the literature, so no noise is added to them.
"""

from __future__ import annotations

import math
import warnings
from collections.abc import Callable
from dataclasses import dataclass

import numpy as np
from scipy.stats import qmc

from benchmarks._common import stream

Reward = Callable[[np.ndarray], np.ndarray]

# Branin's minimum, at (-π, 12.275), (π, 2.275) and (9.42478, 2.475).
BRANIN_MIN = 0.397887357729739
# Branin's maximum over [-5, 10] x [0, 15], at the corner (-5, 0).
BRANIN_MAX = 308.12909601160663
# Hartmann-6's minimum (Surjanovic & Bingham's table) and its argmin.
HARTMANN6_MIN = -3.32236801141551
HARTMANN6_ARGMIN = np.array([0.20169, 0.150011, 0.476874, 0.275332, 0.311652, 0.6573])
# Hartmann-6 is a negated sum of positive bumps, so its supremum over any domain is 0.
HARTMANN6_SUP = 0.0
# Ackley's supremum: 20 + e, approached far from the optimum.
ACKLEY_SUP = 20.0 + math.e
# Levy-10's maximum over [-10, 10]^10, at x = (-10, ..., -10): the function is a sum of terms
# in one coordinate each, and each term is largest at -10 (a grid of 2e6 points per axis).
LEVY10_MAX = 733.4452805666148

_HARTMANN_A = np.array(
    [
        [10.0, 3.0, 17.0, 3.5, 1.7, 8.0],
        [0.05, 10.0, 17.0, 0.1, 8.0, 14.0],
        [3.0, 3.5, 1.7, 10.0, 17.0, 8.0],
        [17.0, 8.0, 0.05, 10.0, 0.1, 14.0],
    ]
)
_HARTMANN_P = 1e-4 * np.array(
    [
        [1312, 1696, 5569, 124, 8283, 5886],
        [2329, 4135, 8307, 3736, 1004, 9991],
        [2348, 1451, 3522, 2883, 3047, 6650],
        [4047, 8828, 8732, 5743, 1091, 381],
    ]
)
_HARTMANN_ALPHA = np.array([1.0, 1.2, 3.0, 3.2])


def branin(X: np.ndarray) -> np.ndarray:
    """Gives Branin's function (a cost) at each row of X, shape (n, 2)."""
    x1, x2 = X[:, 0], X[:, 1]
    b = 5.1 / (4.0 * math.pi**2)
    c = 5.0 / math.pi
    t = 1.0 / (8.0 * math.pi)
    return (x2 - b * x1**2 + c * x1 - 6.0) ** 2 + 10.0 * (1.0 - t) * np.cos(x1) + 10.0


def hartmann6(X: np.ndarray) -> np.ndarray:
    """Gives the 6-D Hartmann function (a cost, minimum -3.32237) at each row of X, (n, 6)."""
    diff = X[:, None, :] - _HARTMANN_P[None, :, :]  # (n, 4, 6)
    inner = np.sum(_HARTMANN_A[None, :, :] * diff**2, axis=2)  # (n, 4)
    return -np.exp(-inner) @ _HARTMANN_ALPHA


def ackley(X: np.ndarray) -> np.ndarray:
    """Gives Ackley's function (a cost, minimum 0 at the origin) at each row of X, (n, d)."""
    d = X.shape[1]
    rms = np.sqrt(np.sum(X**2, axis=1) / d)
    mean_cos = np.sum(np.cos(2.0 * math.pi * X), axis=1) / d
    return -20.0 * np.exp(-0.2 * rms) - np.exp(mean_cos) + 20.0 + math.e


def levy(X: np.ndarray) -> np.ndarray:
    """Gives Levy's function (a cost, minimum 0 at x = 1) at each row of X, (n, d)."""
    w = 1.0 + (X - 1.0) / 4.0  # (n, d)
    head = np.sin(math.pi * w[:, 0]) ** 2
    body = np.sum((w[:, :-1] - 1.0) ** 2 * (1.0 + 10.0 * np.sin(math.pi * w[:, :-1] + 1.0) ** 2), 1)
    tail = (w[:, -1] - 1.0) ** 2 * (1.0 + np.sin(2.0 * math.pi * w[:, -1]) ** 2)
    return head + body + tail


@dataclass(frozen=True)
class Instance:
    """One seed's draw of a problem: what a peer may query, and what only the scorer knows."""

    bounds: np.ndarray  # (d, 2): low, high per parameter
    initial_points: np.ndarray  # (k, d): told to every peer before its first ask
    observe: Callable[[np.ndarray, np.random.Generator], float]  # (d,) -> one noisy reward
    expected: Reward | None  # (n, d) -> (n,) noise-free reward for scoring; None: unknown
    best: float | None  # the largest expected reward, when known
    worst: float  # the normaliser's zero (see the module docstring)
    top: float  # the normaliser's one: `best`, or 1.0 for rewards already in [0, 1]
    argmax: np.ndarray | None = None  # (d,): a point where the reward is `best`, when known

    def normalise(self, reward: np.ndarray) -> np.ndarray:
        """Gives rewards mapped to [0, 1]: 0 the worst of the domain, 1 the optimum."""
        span = self.top - self.worst
        return np.clip((np.asarray(reward, dtype=float) - self.worst) / span, 0.0, 1.0)


@dataclass(frozen=True)
class Problem:
    """A benchmark problem: a name, its dimension, and how to draw its instance for a seed."""

    name: str
    key: int  # enters every seed of the problem, so no two problems share a random stream
    dim: int
    description: str
    noise: str
    make: Callable[[int], Instance]


def sobol_design(bounds: np.ndarray, n: int, rng: np.random.Generator) -> np.ndarray:
    """Gives n scrambled-Sobol points inside the bounds, (n, d), drawn from rng."""
    sampler = qmc.Sobol(d=len(bounds), scramble=True, seed=rng)
    with warnings.catch_warnings():
        # The design size is rarely a power of 2; the first n points of the sequence are still a
        # good design, only not perfectly balanced, which scipy warns about.
        warnings.simplefilter("ignore", UserWarning)
        unit = sampler.random(n)  # (n, d) in [0, 1)
    return bounds[:, 0] + unit * (bounds[:, 1] - bounds[:, 0])


def n_initial_for(dim: int) -> int:
    """Gives the size of the shared initial design of an analytic problem: Merit's default,
    4 in 1-D, else min(10, 2d + 2)."""
    # Merit's own default design size (app.optimizer's Settings.n_initial; a test checks the
    # two agree), close to Optuna's and scikit-optimize's default of 10 random start-up
    # trials: so Merit runs at its defaults and no peer gets far fewer start-up points than
    # it would by itself.
    return 4 if dim == 1 else min(10, 2 * dim + 2)


def _noise_free(
    expected: Reward,
) -> Callable[[np.ndarray, np.random.Generator], float]:
    """Gives the observation of a deterministic problem: its expected reward, no noise."""

    def observe(x: np.ndarray, _rng: np.random.Generator) -> float:
        return float(expected(np.atleast_2d(x))[0])

    return observe


def _analytic(
    key: int, cost: Reward, bounds: np.ndarray, argmin: np.ndarray, best: float, worst: float
) -> Callable[[int], Instance]:
    """Gives a factory of noise-free instances of a negated cost with a Sobol initial design."""

    def make(seed: int) -> Instance:
        initial = sobol_design(bounds, n_initial_for(len(bounds)), stream(seed, key))

        def expected(X: np.ndarray) -> np.ndarray:
            return -cost(np.atleast_2d(X))

        return Instance(bounds, initial, _noise_free(expected), expected, best, worst, best, argmin)

    return make


def _ackley4(seed: int) -> Instance:
    """Gives Ackley in 4-D with its optimum moved to a point drawn for the seed."""
    half = 32.768
    bounds = np.array([[-half, half]] * 4)
    rng = stream(seed, 4)
    # The shift keeps the optimum away from the centre, which a design's first point or a
    # method's default start may hit by chance; it stays within the middle half of the box.
    shift = rng.uniform(-half / 2.0, half / 2.0, size=4)
    initial = sobol_design(bounds, n_initial_for(4), rng)

    def expected(X: np.ndarray) -> np.ndarray:
        return -ackley(np.atleast_2d(X) - shift)

    return Instance(bounds, initial, _noise_free(expected), expected, 0.0, -ACKLEY_SUP, 0.0, shift)


def _splines1d(seed: int) -> Instance:
    """Gives spline function number `seed` of benchmarks.splines' set for seed 0."""
    # The import waits until the problem is used, so the other problems work without it.
    from benchmarks.splines import make_function

    # Function i of seed 0 is the paper-1d benchmark's i-th function: the two benchmarks
    # then score the same rewards.
    spline = make_function(np.random.default_rng([0, seed]))
    # The paper's design: 4 equispaced points, the ends included.
    initial = np.linspace(0.0, 1.0, 4)[:, None]  # (4, 1)

    def observe(x: np.ndarray, rng: np.random.Generator) -> float:
        return spline.sample(x, rng)

    def expected(X: np.ndarray) -> np.ndarray:
        return spline.expected(np.atleast_2d(X)[:, 0])

    bounds = np.array([[0.0, 1.0]])
    argmax = np.array([spline.argmax])
    return Instance(bounds, initial, observe, expected, spline.max_expected, 0.0, 1.0, argmax)


def _pd(seed: int) -> Instance:
    """Gives the worker's PD-tuning task (8 gains), its episodes run in this process."""
    from sim_worker.tasks import get_task

    task = get_task("pd")
    names = [p["name"] for p in task.parameters]
    bounds = np.array([[p["low"], p["high"]] for p in task.parameters], dtype=float)
    # The paper's 30 clustered initial configurations, drawn by the task itself.
    initial = np.array(
        [[point[n] for n in names] for point in task.initial_points(stream(seed, 6))]
    )

    def observe(x: np.ndarray, rng: np.random.Generator) -> float:
        params = {n: float(v) for n, v in zip(names, x, strict=True)}
        return float(task.run_episode(params, rng).reward)

    # An episode's expected return is unknown: the scorer uses the observed one.
    return Instance(bounds, initial, observe, None, None, 0.0, 1.0)


def _boundary(dim: int, key: int) -> Callable[[int], Instance]:
    """Gives a factory of a family built to break a method that favours the interior: the
    optimum sits on a face or corner of [0, 1]^dim, in a narrow region beside the bound.

    Instance `seed`: three interior bumps of heights U(0.2, 0.7) and widths U(0.06, 0.2) with
    centres in [0.15, 0.85]^d, a gentle random linear trend, and one bump a quarter higher than
    all the rest, of width U(0.04, 0.12), centred just outside the box (0 to 0.05 beyond a face
    point, or a corner in half of the 2-D instances), so its peak inside the box lies on the
    bound; a floor at the
    reward's 30th percentile adds plateaus. Min-max scaled to [0, 1] on a grid; trials carry the
    splines' noise (uniform, width 0.1, clipped to [0, 1]) and are scored by the expected reward.
    """
    from benchmarks.splines import NOISE_WIDTH, expected_reward

    def make(seed: int) -> Instance:
        rng = stream(seed, key)
        centres = rng.uniform(0.15, 0.85, (3, dim))
        heights = rng.uniform(0.2, 0.7, 3)
        widths = rng.uniform(0.06, 0.2, 3)
        slope = rng.uniform(-0.1, 0.1, dim)
        edge = rng.uniform(0.1, 0.9, dim)
        sides = rng.integers(0, 2, dim).astype(float)  # which bound, per coordinate
        on_bound = (
            np.ones(dim, dtype=bool)
            if dim == 1 or rng.random() < 0.5
            else np.eye(dim)[rng.integers(dim)].astype(bool)
        )
        peak = np.where(on_bound, sides, edge)
        outward = np.where(on_bound, 2.0 * sides - 1.0, 0.0) * rng.uniform(0.0, 0.05)
        peak_centre, peak_width = peak + outward, rng.uniform(0.04, 0.12)

        def interior(X: np.ndarray) -> np.ndarray:
            X = np.atleast_2d(X)
            bumps = heights * np.exp(
                -0.5 * np.sum((X[:, None, :] - centres) ** 2, axis=2) / widths**2
            )
            return np.sum(bumps, axis=1) + (X - 0.5) @ slope

        axis = np.linspace(0.0, 1.0, 2001 if dim == 1 else 161)
        grid = np.stack(np.meshgrid(*[axis] * dim, indexing="ij"), -1).reshape(-1, dim)
        # The bound's bump stands at least a quarter above everything inside.
        top_height = 1.25 * float(np.max(interior(grid))) + 0.2

        def raw(X: np.ndarray) -> np.ndarray:
            X = np.atleast_2d(X)
            top = np.exp(-0.5 * np.sum((X - peak_centre) ** 2, axis=1) / peak_width**2)
            return interior(X) + top_height * top

        values = raw(grid)
        floor = float(np.quantile(values, 0.3))
        low, high = floor, float(np.max(values))
        argmax = grid[int(np.argmax(values))]

        def level(X: np.ndarray) -> np.ndarray:
            return (np.maximum(raw(X), floor) - low) / (high - low)

        def expected(X: np.ndarray) -> np.ndarray:
            return expected_reward(level(X), NOISE_WIDTH)

        def observe(x: np.ndarray, noise: np.random.Generator) -> float:
            u = noise.uniform(-NOISE_WIDTH / 2.0, NOISE_WIDTH / 2.0)
            return float(np.clip(level(np.atleast_2d(x))[0] + u, 0.0, 1.0))

        bounds = np.array([[0.0, 1.0]] * dim)
        initial = sobol_design(bounds, n_initial_for(dim), rng)
        best = float(expected(argmax[None, :])[0])
        return Instance(bounds, initial, observe, expected, best, 0.0, 1.0, argmax)

    return make


PROBLEMS: dict[str, Problem] = {
    p.name: p
    for p in [
        Problem(
            "splines1d",
            1,
            1,
            "the paper's random 7th-order spline rewards on [0, 1] (benchmarks.splines)",
            "uniform, width 0.1, clipped to [0, 1] (paper III-A)",
            _splines1d,
        ),
        Problem(
            "branin",
            2,
            2,
            "Branin on [-5, 10] x [0, 15], negated (best -0.397887)",
            "none",
            _analytic(
                2,
                branin,
                np.array([[-5.0, 10.0], [0.0, 15.0]]),
                np.array([math.pi, 2.275]),
                -BRANIN_MIN,
                -BRANIN_MAX,
            ),
        ),
        Problem(
            "hartmann6",
            3,
            6,
            "Hartmann-6 on [0, 1]^6, negated (best 3.32237)",
            "none",
            _analytic(
                3,
                hartmann6,
                np.array([[0.0, 1.0]] * 6),
                HARTMANN6_ARGMIN,
                -HARTMANN6_MIN,
                -HARTMANN6_SUP,
            ),
        ),
        Problem(
            "ackley4",
            4,
            4,
            "Ackley on [-32.768, 32.768]^4, optimum shifted per seed, negated (best 0)",
            "none",
            _ackley4,
        ),
        Problem(
            "levy10",
            5,
            10,
            "Levy on [-10, 10]^10, negated (best 0 at x = 1)",
            "none",
            _analytic(5, levy, np.array([[-10.0, 10.0]] * 10), np.ones(10), 0.0, -LEVY10_MAX),
        ),
        Problem(
            "pd",
            6,
            8,
            "the worker's PD task: 8 gains of a 4-DoF arm in MuJoCo, reward in [0, 1]",
            "the episodes' own (encoder noise)",
            _pd,
        ),
        Problem(
            "boundary1d",
            7,
            1,
            "optimum on the bound of [0, 1], beside plateaus (benchmarks.problems._boundary)",
            "uniform, width 0.1, clipped to [0, 1]",
            _boundary(1, 7),
        ),
        Problem(
            "boundary2d",
            8,
            2,
            "optimum on an edge or corner of [0, 1]^2, beside plateaus",
            "uniform, width 0.1, clipped to [0, 1]",
            _boundary(2, 8),
        ),
    ]
}
