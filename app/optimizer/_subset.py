"""The subset of told trials the GP conditions on past ``max_exact`` of them (subset of data).

Notation: N told trials, unit-box points ``U`` (N, d), rewards ``r`` (N,), widths ℓ (d,);
K = ``size`` < N kept trials.

An exact GP costs O(N³) time and O(N²) memory per suggestion; past a few thousand trials the
optimizer conditions on K of them instead (the paper's "subset of the data"). The mode search
climbs the merit near the best points, so the subset keeps, in this order:

1. the top K/4 trials by reward (the stored points the search starts from, Alg. 1);
2. the K/4 trials nearest the incumbent (the best reward) in width units, so that μ and σ are
   those of the exact GP where the next trial will most likely be;
3. a uniform seeded sample of the rest, so that σ stays small wherever trials were made (a
   dropped region would look unexplored and attract the search). Uniform rather than greedy
   farthest-point: it follows the density of the trials, which the exact posterior reflects.

The choice is a deterministic function of (U, r, ℓ, size, rng): replaying the same tells with
the same seed rebuilds the same model.
"""

from __future__ import annotations

import numpy as np
from numpy.typing import NDArray


def select_subset(
    U: NDArray[np.float64],
    r: NDArray[np.float64],
    widths: NDArray[np.float64],
    size: int,
    rng: np.random.Generator,
) -> NDArray[np.intp]:
    """Gives the sorted indices (size,) of the trials to condition on (all when N <= size)."""
    n = r.shape[0]
    if n <= size:
        return np.arange(n)
    chosen = np.zeros(n, dtype=bool)
    by_reward = np.argsort(-r, kind="stable")  # best first; ties keep the told order
    chosen[by_reward[: size // 4]] = True
    incumbent = U[by_reward[0]]
    dist2 = (((U - incumbent) / widths) ** 2).sum(1)  # (N,) squared distance in widths
    nearest = np.argsort(dist2, kind="stable")
    nearest = nearest[~chosen[nearest]][: size // 4]
    chosen[nearest] = True
    rest = np.flatnonzero(~chosen)
    chosen[rng.choice(rest, size - int(chosen.sum()), replace=False)] = True
    return np.flatnonzero(chosen)
