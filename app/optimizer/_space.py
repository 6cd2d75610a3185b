"""The parameter space: validated bounds and the map to and from the unit box.

Notation: d parameters, n points. ``low`` and ``high`` are (d,); points are (n, d) in
original units, ``U`` the same points in the unit box [0, 1]^d.
"""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np
from numpy.typing import ArrayLike, NDArray

# Points this far outside the box (in unit-box units) are still accepted and clipped: it is
# the round-off of a value that was scaled to original units and back.
BOUNDS_TOLERANCE = 1e-9


class ParameterSpace:
    """A box of d continuous parameters, each between a finite low and a larger high."""

    def __init__(self, bounds: Sequence[tuple[float, float]] | ArrayLike) -> None:
        try:
            b = np.asarray(bounds, dtype=float)
        except (TypeError, ValueError) as exc:
            raise ValueError(
                f"bounds must be a sequence of (low, high) pairs of numbers: {exc}"
            ) from exc
        if b.ndim != 2 or b.shape[1] != 2 or b.shape[0] == 0:
            raise ValueError(
                "bounds must be a non-empty sequence of (low, high) pairs, "
                f"got an array of shape {b.shape}"
            )
        if not np.all(np.isfinite(b)):
            bad = int(np.flatnonzero(~np.all(np.isfinite(b), axis=1))[0])
            raise ValueError(f"bounds of parameter {bad} are not finite: {tuple(b[bad])}")
        inverted = np.flatnonzero(b[:, 0] >= b[:, 1])
        if inverted.size:
            i = int(inverted[0])
            raise ValueError(
                f"parameter {i} has low >= high ({b[i, 0]} >= {b[i, 1]}): "
                "give each parameter a range with low < high"
            )
        self.low: NDArray[np.float64] = b[:, 0].copy()
        self.high: NDArray[np.float64] = b[:, 1].copy()

    @property
    def dim(self) -> int:
        """Gives the number of parameters d."""
        return int(self.low.shape[0])

    @property
    def bounds(self) -> list[tuple[float, float]]:
        """Gives the bounds as a list of (low, high) floats."""
        return [(float(lo), float(hi)) for lo, hi in zip(self.low, self.high, strict=True)]

    def to_unit(self, X: NDArray[np.float64]) -> NDArray[np.float64]:
        """Gives points scaled from original units to the unit box (no checks)."""
        return (X - self.low) / (self.high - self.low)

    def from_unit(self, U: NDArray[np.float64]) -> NDArray[np.float64]:
        """Gives unit-box points in original units, exactly inside the bounds."""
        return np.clip(self.low + U * (self.high - self.low), self.low, self.high)

    def validate(self, X: ArrayLike, what: str = "x") -> NDArray[np.float64]:
        """Gives points (n, d) in the unit box, or a ValueError saying what is wrong.

        Accepts one point of shape (d,) or many of shape (n, d) in original units.
        """
        try:
            arr = np.asarray(X, dtype=float)
        except (TypeError, ValueError) as exc:
            raise ValueError(f"{what} must be numbers: {exc}") from exc
        if arr.ndim == 1:
            arr = arr[None, :]
        if arr.ndim != 2 or arr.shape[1] != self.dim:
            raise ValueError(
                f"{what} must have shape (d,) or (n, d) with d = {self.dim} parameters, "
                f"got shape {np.shape(X)}"
            )
        if not np.all(np.isfinite(arr)):
            raise ValueError(f"{what} contains NaN or infinite values: {arr.tolist()}")
        U = self.to_unit(arr)
        outside = np.any((U < -BOUNDS_TOLERANCE) | (U > 1.0 + BOUNDS_TOLERANCE), axis=1)
        if np.any(outside):
            i = int(np.flatnonzero(outside)[0])
            raise ValueError(
                f"{what} {arr[i].tolist()} is outside the bounds {self.bounds}: "
                "every parameter must lie within its [low, high]"
            )
        return np.clip(U, 0.0, 1.0)  # (n, d)
