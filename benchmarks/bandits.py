"""Continuum-armed bandit baselines on [0, 1] behind Merit's ask/tell interface.

Each policy is a small class: `ask()` gives the next point as a numpy array of shape (1,),
`tell(x, reward)` reports the reward of the point just asked. None is told the run's length.

- `UCB1` (Auer, Cesa-Bianchi & Fischer 2002): play every arm once, then the arm with the largest
  mean + c * sqrt(2 ln n / n_j); c = 1 is the published index.
- `UCBC` (Auer, Ortner & Szepesvári 2007): [0, 1] cut into K equal intervals, UCB1 over the
  intervals, a uniform draw inside the chosen one.
- `CAB1` (Kleinberg 2004): UCB1 over the K grid points j / K, j = 1..K, with
  K = ceil(scale * (T / ln T)^(1/3)) for a phase of T trials; the horizon is unknown, so the
  doubling trick restarts it in phases of T0, 2 T0, 4 T0, ... trials, each with a denser grid.
- `Zooming` (Kleinberg, Slivkins & Upfal 2008): phase i lasts 2^i trials and starts afresh.
  Active arm v has confidence radius r(v) = c * sqrt(i / (2 + n(v))) (c = sqrt(8) published)
  in the metric d(x, y) = L |x - y|; while some point of [0, 1] lies in no active arm's ball,
  a point drawn uniformly from the uncovered set is activated; then the active arm with the
  largest mean + 2 r(v) is played.
"""

from __future__ import annotations

import math
from abc import ABC, abstractmethod
from collections.abc import Callable
from dataclasses import dataclass, field
from typing import Any, Protocol

import numpy as np
from numpy.typing import ArrayLike, NDArray


class Policy(Protocol):
    """What the benchmark needs of a method: ask for a point, tell its reward."""

    def ask(self) -> NDArray[np.float64]: ...

    def tell(self, x: ArrayLike, reward: float) -> None: ...


class UCB1:
    """UCB1 over a fixed number of discrete arms; ties go to a random arm of the best."""

    def __init__(self, n_arms: int, rng: np.random.Generator, exploration: float = 1.0) -> None:
        if n_arms < 1:
            raise ValueError(f"UCB1 needs at least one arm, got n_arms={n_arms}")
        if exploration < 0.0:
            raise ValueError(f"exploration must be >= 0, got {exploration}")
        self.rng = rng
        self.exploration = exploration
        self.counts = np.zeros(n_arms, dtype=np.int64)  # (K,)
        self.sums = np.zeros(n_arms)  # (K,)
        # Every arm is played once first, in a random order so no end of [0, 1] is favoured.
        self._first = [int(a) for a in rng.permutation(n_arms)]

    @property
    def n_arms(self) -> int:
        """Give the number of arms."""
        return int(self.counts.size)

    def choose(self) -> int:
        """Give the arm to play next: an unplayed one first, then the largest UCB1 index."""
        if self._first:
            return int(self._first[0])
        n = float(self.counts.sum())
        means = self.sums / self.counts
        index = means + self.exploration * np.sqrt(2.0 * math.log(n) / self.counts)
        best = np.flatnonzero(index >= index.max() - 1e-12)
        return int(self.rng.choice(best))

    def update(self, arm: int, reward: float) -> None:
        """Record a reward for an arm."""
        if arm in self._first:
            self._first.remove(arm)
        self.counts[arm] += 1
        self.sums[arm] += reward


def _as_point(x: ArrayLike) -> float:
    """Give x as a float, for a 1-D point given as a scalar or an array of shape (1,)."""
    arr = np.asarray(x, dtype=float).reshape(-1)
    if arr.size != 1:
        raise ValueError(f"these bandits work on [0, 1]: expected one coordinate, got {arr.size}")
    return float(arr[0])


@dataclass
class _Asked:
    """The point handed out by the last ask and what the policy needs to credit its reward."""

    x: float
    arm: int
    phase: int = 0


class _AskTell(ABC):
    """Shared ask/tell bookkeeping: one outstanding point at a time, told back in order."""

    def __init__(self) -> None:
        self._asked: _Asked | None = None
        self.t = 0  # trials told so far

    def ask(self) -> NDArray[np.float64]:
        """Give the next point to try, shape (1,)."""
        if self._asked is None:
            self._asked = self._propose()
        return np.array([self._asked.x])

    def tell(self, x: ArrayLike, reward: float) -> None:
        """Record the reward of the point just asked."""
        if self._asked is None:
            raise RuntimeError("tell() without ask(): ask for a point, run it, then tell it")
        xv = _as_point(x)
        if abs(xv - self._asked.x) > 1e-12:
            raise ValueError(f"told x={xv}, but the point asked was x={self._asked.x}")
        if not math.isfinite(reward):
            raise ValueError(f"reward must be finite, got {reward}")
        asked, self._asked = self._asked, None
        self._credit(asked, float(reward))
        self.t += 1

    @abstractmethod
    def _propose(self) -> _Asked:
        """Give the next point and the arm it belongs to."""

    @abstractmethod
    def _credit(self, asked: _Asked, reward: float) -> None:
        """Record the reward of an asked point with its arm."""


class UCBC(_AskTell):
    """UCBC: UCB1 over K equal intervals of [0, 1], a uniform draw inside the chosen one."""

    def __init__(
        self, rng: np.random.Generator, intervals: int = 10, exploration: float = 1.0
    ) -> None:
        super().__init__()
        self.rng = rng
        self.intervals = intervals
        self.ucb = UCB1(intervals, rng, exploration)

    def _propose(self) -> _Asked:
        arm = self.ucb.choose()
        x = (arm + self.rng.uniform()) / self.intervals
        return _Asked(x=float(x), arm=arm)

    def _credit(self, asked: _Asked, reward: float) -> None:
        self.ucb.update(asked.arm, reward)


def cab1_arms(phase_length: int, scale: float) -> int:
    """Give CAB1's grid size for a phase of T trials: ceil(scale * (T / ln T)^(1/3)), >= 1."""
    t = max(phase_length, 3)  # ln T must be positive and the ratio sensible
    return max(1, math.ceil(scale * (t / math.log(t)) ** (1.0 / 3.0)))


class CAB1(_AskTell):
    """CAB1 with the doubling trick: phase p has 2^p * T0 trials and UCB1 on a fresh grid."""

    def __init__(
        self,
        rng: np.random.Generator,
        first_phase: int = 16,
        scale: float = 1.0,
        exploration: float = 1.0,
    ) -> None:
        super().__init__()
        if first_phase < 1:
            raise ValueError(f"first_phase must be >= 1 trial, got {first_phase}")
        self.rng = rng
        self.first_phase = first_phase
        self.scale = scale
        self.exploration = exploration
        self.phase = -1
        self.phase_end = 0  # trials told when the current phase ends
        self.ucb: UCB1 = UCB1(1, rng, exploration)
        self._start_phase()

    def _start_phase(self) -> None:
        self.phase += 1
        length = self.first_phase * 2**self.phase
        self.phase_end += length
        self.ucb = UCB1(cab1_arms(length, self.scale), self.rng, self.exploration)

    @property
    def grid(self) -> NDArray[np.float64]:
        """Give the current phase's arms: j / K for j = 1..K (Kleinberg's grid)."""
        k = self.ucb.n_arms
        return np.arange(1, k + 1) / k

    def _propose(self) -> _Asked:
        if self.t >= self.phase_end:
            self._start_phase()
        arm = self.ucb.choose()
        return _Asked(x=float(self.grid[arm]), arm=arm, phase=self.phase)

    def _credit(self, asked: _Asked, reward: float) -> None:
        self.ucb.update(asked.arm, reward)


@dataclass
class _ZoomArms:
    """The active arms of one Zooming phase."""

    x: list[float] = field(default_factory=list)
    counts: list[int] = field(default_factory=list)
    sums: list[float] = field(default_factory=list)


def uncovered_intervals(
    centres: NDArray[np.float64], radii: NDArray[np.float64]
) -> list[tuple[float, float]]:
    """Give the parts of [0, 1] outside every interval [c - r, c + r], as (low, high) pairs."""
    if centres.size == 0:
        return [(0.0, 1.0)]
    order = np.argsort(centres - radii)
    lo = (centres - radii)[order]  # (n,) sorted left ends
    hi = (centres + radii)[order]  # (n,)
    # reach[k]: everything in [0, reach[k]] is covered by the balls before the k-th.
    reach = np.maximum(0.0, np.concatenate([[0.0], np.maximum.accumulate(hi)[:-1]]))
    starts = np.append(reach[lo > reach], max(0.0, float(hi.max())))
    ends = np.append(lo[lo > reach], 1.0)
    starts, ends = np.minimum(starts, 1.0), np.minimum(ends, 1.0)
    return [(float(a), float(b)) for a, b in zip(starts, ends, strict=True) if b > a]


def _subtract(gaps: list[tuple[float, float]], lo: float, hi: float) -> list[tuple[float, float]]:
    """Give the intervals `gaps` minus the interval [lo, hi]."""
    out = []
    for a, b in gaps:
        if lo > a:
            out.append((a, min(b, lo)))
        if hi < b:
            out.append((max(a, hi), b))
    return [(a, b) for a, b in out if b > a]


class Zooming(_AskTell):
    """The Zooming algorithm with phases of 2^i trials, i = first_phase, first_phase + 1, ..."""

    def __init__(
        self,
        rng: np.random.Generator,
        lipschitz: float = 1.0,
        radius: float = math.sqrt(8.0),
        first_phase: int = 1,
    ) -> None:
        super().__init__()
        if lipschitz <= 0.0 or radius <= 0.0 or first_phase < 1:
            raise ValueError(
                f"need lipschitz > 0, radius > 0 and first_phase >= 1, got "
                f"{lipschitz}, {radius}, {first_phase}"
            )
        self.rng = rng
        self.lipschitz = lipschitz
        self.radius = radius
        self.phase = first_phase - 1
        self.phase_end = 0
        self.arms = _ZoomArms()
        self._start_phase()

    def _start_phase(self) -> None:
        self.phase += 1
        self.phase_end += 2**self.phase
        self.arms = _ZoomArms()

    def radii(self) -> NDArray[np.float64]:
        """Give each active arm's confidence radius in x units: c sqrt(i / (2 + n)) / L."""
        n = np.asarray(self.arms.counts, dtype=float)
        return self.radius * np.sqrt(self.phase / (2.0 + n)) / self.lipschitz

    def _activate_until_covered(self) -> None:
        # Activation rule: no point of [0, 1] may stay outside every confidence ball. A new arm
        # only adds its own ball, so the uncovered set is updated, not recomputed.
        gaps = uncovered_intervals(np.asarray(self.arms.x), self.radii())
        new_radius = self.radius * math.sqrt(self.phase / 2.0) / self.lipschitz  # n(v) = 0
        while gaps:
            lengths = np.array([b - a for a, b in gaps])
            g = int(self.rng.choice(len(gaps), p=lengths / lengths.sum()))
            x = float(self.rng.uniform(*gaps[g]))
            self.arms.x.append(x)
            self.arms.counts.append(0)
            self.arms.sums.append(0.0)
            gaps = _subtract(gaps, x - new_radius, x + new_radius)

    def _propose(self) -> _Asked:
        if self.t >= self.phase_end:
            self._start_phase()
        self._activate_until_covered()
        n = np.asarray(self.arms.counts, dtype=float)
        means = np.divide(np.asarray(self.arms.sums), n, out=np.zeros_like(n), where=n > 0)
        # Selection rule: the index uses the radius in the metric, i.e. before dividing by L.
        index = means + 2.0 * self.radii() * self.lipschitz
        best = np.flatnonzero(index >= index.max() - 1e-12)
        arm = int(self.rng.choice(best))
        return _Asked(x=self.arms.x[arm], arm=arm, phase=self.phase)

    def _credit(self, asked: _Asked, reward: float) -> None:
        self.arms.counts[asked.arm] += 1
        self.arms.sums[asked.arm] += reward


BASELINES: dict[str, Callable[..., _AskTell]] = {"UCBC": UCBC, "CAB1": CAB1, "Zooming": Zooming}


def make_baseline(name: str, rng: np.random.Generator, params: dict[str, Any]) -> _AskTell:
    """Give a fresh baseline policy by name with the given parameters."""
    try:
        cls = BASELINES[name]
    except KeyError:
        raise ValueError(f"unknown baseline {name!r}; choose one of {sorted(BASELINES)}") from None
    return cls(rng, **params)
