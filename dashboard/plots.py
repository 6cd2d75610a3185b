"""Plots uPlot cannot draw, rendered by matplotlib to RGB images for viser's `add_image`.

The parallel-coordinates plot (one vertical axis per parameter, a line per trial) and the
contours of μ and of the merit over two parameters. Pure functions from the views of views.py
to (H, W, 3) uint8 arrays; each builds its own `Figure` on the Agg canvas (no pyplot, so no
global state shared between threads). `Painter` runs them in a process of its own: Agg holds
the GIL while it draws (about 3 s for 10,000 lines), which would stall the page's thread.
"""

from __future__ import annotations

import math
import multiprocessing
import os
import threading
from collections.abc import Callable
from concurrent.futures import ProcessPoolExecutor
from concurrent.futures.process import BrokenProcessPool
from typing import Any

import numpy as np
from matplotlib.axes import Axes
from matplotlib.backends.backend_agg import FigureCanvasAgg
from matplotlib.cm import ScalarMappable
from matplotlib.collections import LineCollection
from matplotlib.colors import Normalize
from matplotlib.figure import Figure

from dashboard.geometry import reward_colors
from dashboard.views import Axis, Contour, ParallelCoordinates

# The panel shows an image about 380 px wide: drawn 4.8 in wide at 160 dpi (768 px), its 7-8
# pt text is about 8 px high there, and stays sharp on a high-density screen.
DPI = 160
WIDTH_IN = 4.8
_BEST = "#d62728"
PAINTER_NICE = 10  # added to the painter process's niceness


def _pixels(figure: Figure) -> np.ndarray:
    """Give the figure's pixels as an (H, W, 3) uint8 array."""
    canvas = FigureCanvasAgg(figure)
    canvas.draw()
    return np.asarray(canvas.buffer_rgba())[..., :3].copy()


def _colorbar(
    figure: Figure, ax: Axes, scale: tuple[float, float], minimize: bool, label: str
) -> None:
    """Add the colour bar of the trials' colours (geometry.reward_colors): viridis over the
    study's own range, yellow at the best end (a cost's lowest)."""
    low, high = scale
    if high <= low:
        low, high = low - 0.5, high + 0.5
    mappable = ScalarMappable(Normalize(low, high), "viridis_r" if minimize else "viridis")
    figure.colorbar(mappable, ax=ax, label=label, fraction=0.04, pad=0.02)


def axis_ticks(axis: Axis, count: int = 5) -> tuple[np.ndarray, list[str]]:
    """Give an axis's ticks as shares of it (0 at low, 1 at high) and their labels in the
    user's units: the categories of a choice, powers of ten (or the ends) on a log axis."""
    if axis.scale == "choice":
        if len(axis.choices) == 1:
            return np.array([0.5]), [str(axis.choices[0])]
        return axis.unit(list(axis.choices)), [str(c) for c in axis.choices]
    if axis.scale == "log":
        low, high = math.log10(axis.low), math.log10(axis.high)
        powers = np.arange(math.ceil(low - 1e-9), math.floor(high + 1e-9) + 1)
        values = 10.0**powers if len(powers) >= 2 else np.geomspace(axis.low, axis.high, 3)
    else:
        values = np.linspace(axis.low, axis.high, count)
    if axis.integer:
        values = np.unique(np.rint(values))
    return axis.unit(list(values)), [f"{v:.3g}" for v in values]


def parallel_image(view: ParallelCoordinates, minimize: bool = False) -> np.ndarray:
    """Draw the parallel-coordinates plot: a vertical axis per parameter (ticks in the user's
    units), a line per complete trial coloured by its return on the study's own range, the
    best drawn last (on top)."""
    d = len(view.axes)
    figure = Figure(figsize=(WIDTH_IN, 3.4), dpi=DPI)
    ax = figure.add_subplot()
    word = "cost" if minimize else "return"
    if d == 0 or len(view.reward) == 0 or view.scale is None:
        ax.text(0.5, 0.5, "nothing yet: no complete trial", ha="center", va="center")
        ax.set_axis_off()
        return _pixels(figure)
    colors = reward_colors(view.reward, view.scale, minimize) / 255.0  # (c, 3)
    # The worst first, so the best lines are drawn over the others.
    order = np.argsort(-view.reward if minimize else view.reward, kind="stable")
    xs = np.arange(d, dtype=float)
    segments = [np.column_stack([xs, row]) for row in view.unit[order]]  # c × (d, 2)
    alpha = float(np.clip(12.0 / math.sqrt(len(order)), 0.15, 0.9))
    ax.add_collection(LineCollection(segments, colors=colors[order], linewidths=1.0, alpha=alpha))
    best = order[-1]
    ax.plot(xs, view.unit[best], color=_BEST, linewidth=2.2, label="best trial")
    for i, axis in enumerate(view.axes):
        ax.axvline(i, color="#333333", linewidth=1.0)
        ticks, labels = axis_ticks(axis)
        for tick, text in zip(ticks, labels, strict=True):
            ax.plot([i - 0.04, i], [tick, tick], color="#333333", linewidth=1.0)
            ax.text(i - 0.06, tick, text, ha="right", va="center", fontsize=7)
    ax.set_xlim(-0.5, d - 0.6)
    ax.set_ylim(-0.05, 1.05)
    ax.set_xticks(xs, [a.label for a in view.axes], rotation=30 if d > 5 else 0, fontsize=8)
    ax.set_yticks([])
    for side in ("left", "right", "top"):
        ax.spines[side].set_visible(False)
    ax.legend(loc="upper right", fontsize=7, framealpha=0.8)
    ax.set_title(f"{len(order)} complete trials, coloured by {word}", fontsize=9)
    _colorbar(figure, ax, view.scale, minimize, word)
    figure.tight_layout()
    return _pixels(figure)


def contour_image(view: Contour) -> np.ndarray:
    """Draw μ (top) and the merit μ + κσ (below) over the two parameters, the trials
    projected onto the plane as dots and the best trial (where the others are held) as a
    red star."""
    figure = Figure(figsize=(WIDTH_IN, 6.0), dpi=DPI)
    panels = figure.subplots(2, 1, sharex=True)
    categorical = "choice" in (view.x_axis.scale, view.y_axis.scale)
    for ax, values, title in ((panels[0], view.mean, "μ"), (panels[1], view.merit, "merit")):
        finite = values[np.isfinite(values)]
        if finite.size == 0:
            ax.text(0.5, 0.5, "no prediction", ha="center", va="center", transform=ax.transAxes)
        else:
            levels = np.linspace(finite.min(), finite.max(), 15)
            if levels[-1] <= levels[0]:
                levels = np.linspace(levels[0] - 0.5, levels[0] + 0.5, 15)
            if categorical:
                # A choice's categories have no order to draw contours across: one cell each.
                filled = ax.pcolormesh(view.x, view.y, values, shading="nearest", cmap="viridis",
                                       vmin=levels[0], vmax=levels[-1])  # fmt: skip
            else:
                filled = ax.contourf(view.x, view.y, values, levels=levels, cmap="viridis")
            figure.colorbar(filled, ax=ax, fraction=0.05, pad=0.02)
        if len(view.tried):
            ax.scatter(view.tried[:, 0], view.tried[:, 1], s=4, c="white", edgecolors="black",
                       linewidths=0.4, label="trials")  # fmt: skip
        if view.best is not None:
            ax.scatter([view.best[0]], [view.best[1]], s=160, marker="*", c=_BEST, zorder=5,
                       edgecolors="white", linewidths=0.6, label="best")  # fmt: skip
        for axis, positions, scale, limits, ticks in (
            (view.x_axis, view.x, ax.set_xscale, ax.set_xlim, ax.set_xticks),
            (view.y_axis, view.y, ax.set_yscale, ax.set_ylim, ax.set_yticks),
        ):
            if axis.scale == "choice":
                limits(positions[0] - 0.5, positions[-1] + 0.5)
                ticks(positions, [str(c) for c in axis.choices])
                continue
            if axis.scale == "log":
                scale("log")
            limits(positions[0], positions[-1])
        ax.set_ylabel(view.y_axis.label, fontsize=8)
        ax.set_title(title, fontsize=9)
        ax.tick_params(labelsize=7)
    panels[1].set_xlabel(view.x_axis.label, fontsize=8)
    figure.tight_layout()
    return _pixels(figure)


class Painter:
    """Draws with the functions above in one process of its own, started at the first drawing
    (spawned: the dashboard's threads make forking unsafe) and again if it died, at a lower
    priority (PAINTER_NICE): a picture a few seconds late matters less than the page's pace."""

    def __init__(self) -> None:
        self._lock = threading.Lock()
        self._pool: ProcessPoolExecutor | None = None

    def draw(self, plot: Callable[..., np.ndarray], *args: Any) -> np.ndarray:
        """Give `plot(*args)`, drawn in the painter's process (the caller waits, without the
        GIL); raises what the drawing raised."""
        with self._lock:
            if self._pool is None:
                self._pool = ProcessPoolExecutor(
                    max_workers=1,
                    mp_context=multiprocessing.get_context("spawn"),
                    initializer=os.nice,
                    initargs=(PAINTER_NICE,),
                )
            pool = self._pool
        try:
            return pool.submit(plot, *args).result()
        except BrokenProcessPool:
            with self._lock:
                if self._pool is pool:
                    self._pool = None  # the next drawing starts another
            raise

    def close(self) -> None:
        """End the painter's process (after the drawing under way)."""
        with self._lock:
            pool, self._pool = self._pool, None
        if pool is not None:
            pool.shutdown(wait=True, cancel_futures=True)
