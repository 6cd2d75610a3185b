"""The dashboard's GUI panel: every handle created once here, updated in place by the app.

Plot titles follow the paper's Fig. 4 so a reader can put the two side by side.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import viser
import viser.uplot as uplot

from dashboard.replay import REPLAY_MODES
from dashboard.views import TABLE_ORDERS, TABLE_STATES

TITLE_RETURN = "A · Return per trial"
TITLE_SHIFT = "B · Shift between trials (width units)"
TITLE_CONFIDENCE = "C · Merit share from confidence (%)"
TITLE_SLICE = "Merit slice through the best trial"
NO_STUDY = "(no study yet)"

# One line beside each plot and term: what it shows and how to read it.
EXPLAIN_RETURN = (
    "Each told trial's return (dots), the best so far (red), and the merit far from every "
    "trial, κσa (dashed): the **merit** M = μ + κσ is the model's optimistic guess of a "
    "point's return, and the search tries the point of highest merit next."
)
EXPLAIN_SHIFT = (
    "How far each trial lies from the one before, in kernel widths: a shift below about 1 "
    "stays on the same hill of the model; 2 widths or more jumps to another region."
)
EXPLAIN_CONFIDENCE = (
    "The **confidence share**: the part of a chosen trial's merit that is κσ (what the model "
    "does not know) rather than μ (what it expects). Above the 50 % line the search explores, "
    "below it exploits. Initial trials are left out: the search did not choose them."
)
EXPLAIN_SLICE = (
    "The model along one parameter through the best trial, the others held there: μ (what it "
    "expects), the μ ± σ band (its uncertainty, the merit's confidence term), the wider, "
    "lighter μ ± √(σ² + σs²) band (where one more trial's return would fall: σs is the noise, "
    "the same everywhere unless the study's noise_model is heteroscedastic), the merit (what "
    "the search climbs), and the complete trials projected onto the line (their other "
    "parameters differ)."
)
EXPLAIN_IMPORTANCE = (
    "**Parameter importance** from the model's kernel widths: 1/width, normalised to 100 %. A "
    "short width means the return changes over a short distance along that parameter, so its "
    "value matters more (automatic relevance determination, in the unit box)."
)
EXPLAIN_REPLAY = (
    "The episode of one trial re-simulated in MuJoCo from its parameters and seed, played at "
    "half speed; the slider scrubs through it."
)
EXPLAIN_TABLE = (
    "#: the trial's number in the study. μ and σ: the model's expected return at the trial and "
    "its uncertainty when the trial was asked; merit: μ + κσ then; shift: its distance from "
    "the trial told before, in kernel widths."
)
EXPLAIN_PARALLEL = (
    "Every complete trial as a line across one vertical axis per parameter, in the study's "
    "units (a log-scale parameter on a log axis, a choice's categories evenly spaced), coloured "
    "by its return on this study's own range (yellow the best); the best trial in red. Lines "
    "that bunch on an axis where the colours are bright show where that parameter is good."
)
EXPLAIN_CONTOUR = (
    "The model over the two parameters chosen, every other parameter held at the best trial "
    "(red star): left μ, the return it expects, right the merit μ + κσ the search climbs; dots "
    "are the complete trials projected onto the plane (their other parameters differ)."
)
NOTHING_YET = "*Nothing yet: this plot fills as trials are told.*"

_BLUE, _RED, _GREEN, _GREY = "#1f77b4", "#d62728", "#2ca02c", "#555555"
_EMPTY = np.zeros(0)
# The merit slice's arrays: x, μ, μ ± σ, μ ± √(σ² + σs²), the merit, the trials.
SLICE_SERIES = 8
# Labels only: values under the cursor would make the legend jump on every mouse move.
_LEGEND = uplot.Legend(live=False)
_ASPECT = 2.6  # width / height: three plots fit the panel of a laptop screen


def _dots(color: str, label: str, size: float = 5.0) -> uplot.Series:
    """Give a series drawn as dots only (an invisible line, always-shown points)."""
    return uplot.Series(
        label=label,
        stroke="rgba(0,0,0,0)",
        points=uplot.Series_Points(show=True, size=size, stroke=color, fill=color, space=0),
    )


def _line(
    color: str, label: str, dash: tuple[float, ...] = (), width: float = 2.0, dots: bool = False
) -> uplot.Series:
    """Give a series drawn as a line, with a dot at each value if ``dots``."""
    points = (
        uplot.Series_Points(show=True, size=4.0, stroke=color, fill=color, space=0)
        if dots
        else uplot.Series_Points(show=False)
    )
    series = uplot.Series(label=label, stroke=color, width=width, points=points)
    if dash:
        series["dash"] = dash
    return series


def slice_scales(y_range: tuple[float, float]) -> dict[str, uplot.Scale]:
    """Give the slice plot's scales: plain x, and y fixed to ``y_range`` (see MeritSlice)."""
    return {"x": uplot.Scale(time=False), "y": uplot.Scale(range=y_range)}


@dataclass
class Page:
    """The panel's handles."""

    status: viser.GuiMarkdownHandle
    study: viser.GuiDropdownHandle[str]
    summary: viser.GuiMarkdownHandle
    returns: viser.GuiUplotHandle
    shifts: viser.GuiUplotHandle
    confidence: viser.GuiUplotHandle
    slice_parameter: viser.GuiDropdownHandle[str]
    merit_slice: viser.GuiUplotHandle
    table_state: viser.GuiDropdownHandle[str]
    table_order: viser.GuiDropdownHandle[str]
    table_page: viser.GuiNumberHandle[int]
    table_pages: viser.GuiMarkdownHandle
    download: viser.GuiButtonHandle
    recent: viser.GuiMarkdownHandle  # the trial table's page
    # The 3-D view: the colour legend and the episode replay's controls.
    legend: viser.GuiHtmlHandle
    replay_note: viser.GuiMarkdownHandle
    replay_mode: viser.GuiDropdownHandle[str]
    replay_number: viser.GuiNumberHandle[int]
    replay_play: viser.GuiButtonHandle
    replay_time: viser.GuiSliderHandle[float]
    replay_readout: viser.GuiMarkdownHandle
    # Words beside the plots, which say "nothing yet" while a plot has no data.
    returns_note: viser.GuiMarkdownHandle
    shifts_note: viser.GuiMarkdownHandle
    confidence_note: viser.GuiMarkdownHandle
    slice_note: viser.GuiMarkdownHandle
    importance: viser.GuiMarkdownHandle
    # Images drawn by matplotlib (dashboard/plots.py): parallel coordinates and the contour.
    parallel: viser.GuiImageHandle
    parallel_note: viser.GuiMarkdownHandle
    contour_x: viser.GuiDropdownHandle[str]
    contour_y: viser.GuiDropdownHandle[str]
    contour: viser.GuiImageHandle
    contour_note: viser.GuiMarkdownHandle


_BLANK = np.full((8, 8, 3), 255, dtype=np.uint8)  # an image handle's content before a plot


def build_page(gui: viser.GuiApi, server_url: str) -> Page:
    """Give the panel, built once on `gui` (a browser tab's `client.gui`, or the server's, which
    every tab sees): status, study selector, summary, plots A-C, slice, table."""
    gui.configure_theme(control_width="large", show_share_button=False)
    gui.set_panel_label("Merit")
    status = gui.add_markdown(f"REST server {server_url}: waiting for the first answer")
    study = gui.add_dropdown("Study", [NO_STUDY], initial_value=NO_STUDY)
    with gui.add_folder("3-D view: episode replay"):
        replay_note = gui.add_markdown("No study selected.")
        replay_mode = gui.add_dropdown("Replay", REPLAY_MODES, initial_value="best")
        replay_number = gui.add_number("Trial number", initial_value=0, min=0, step=1)
        replay_play = gui.add_button("Pause")
        replay_time = gui.add_slider("Time (s)", min=0.0, max=1.5, step=0.02, initial_value=0.0)
        replay_readout = gui.add_markdown("")
        gui.add_markdown(EXPLAIN_REPLAY)
        legend = gui.add_html("")
    with gui.add_folder("Summary"):
        summary = gui.add_markdown("No study selected.")
    trial_axis = uplot.Axis(label="trial")
    # uPlot reads x as UNIX time unless told otherwise.
    x_plain = uplot.Scale(time=False)
    tabs = gui.add_tab_group()
    with tabs.add_tab("Fig. 4: exploration"):
        returns = gui.add_uplot(
            data=(_EMPTY, _EMPTY, _EMPTY, _EMPTY),
            series=(
                uplot.Series(label="trial"),
                _dots(_BLUE, "return"),
                _line(_RED, "best so far"),
                _line("#000000", "merit at ∞", dash=(6, 4), width=1.5),
            ),
            title=TITLE_RETURN,
            scales={"x": x_plain},
            axes=(trial_axis, uplot.Axis(label="return")),
            legend=_LEGEND,
            aspect=_ASPECT,
        )
        returns_note = gui.add_markdown(EXPLAIN_RETURN)
        shifts = gui.add_uplot(
            data=(_EMPTY, _EMPTY),
            series=(uplot.Series(label="trial"), _line(_GREEN, "shift", width=1.5, dots=True)),
            title=TITLE_SHIFT,
            scales={"x": x_plain},
            axes=(trial_axis, uplot.Axis(label="shift")),
            legend=_LEGEND,
            aspect=_ASPECT,
        )
        shifts_note = gui.add_markdown(EXPLAIN_SHIFT)
        confidence = gui.add_uplot(
            data=(_EMPTY, _EMPTY, _EMPTY),
            series=(
                uplot.Series(label="trial"),
                _line(_BLUE, "confidence share %", width=1.5, dots=True),
                _line("#000000", "50 %", dash=(6, 4), width=1.5),
            ),
            title=TITLE_CONFIDENCE,
            scales={"x": x_plain, "y": uplot.Scale(range=(0.0, 100.0))},
            axes=(trial_axis, uplot.Axis(label="%")),
            legend=_LEGEND,
            aspect=_ASPECT,
        )
        confidence_note = gui.add_markdown(EXPLAIN_CONFIDENCE)
    with tabs.add_tab("Merit slice"):
        slice_parameter = gui.add_dropdown("Parameter", [NO_STUDY], initial_value=NO_STUDY)
        merit_slice = gui.add_uplot(
            data=(_EMPTY,) * SLICE_SERIES,
            series=(
                uplot.Series(label="value"),
                _line(_BLUE, "μ"),
                _line(_BLUE, "μ + σ", dash=(4, 4), width=1.0),
                _line(_BLUE, "μ − σ", dash=(4, 4), width=1.0),
                _line(_GREY, "μ + √(σ² + σs²)", dash=(2, 4), width=1.0),
                _line(_GREY, "μ − √(σ² + σs²)", dash=(2, 4), width=1.0),
                _line(_GREEN, "merit"),
                _dots(_GREY, "trials", size=4.0),
            ),
            bands=(
                uplot.Band(series=(2, 3), fill="rgba(31,119,180,0.12)"),
                uplot.Band(series=(4, 5), fill="rgba(127,127,127,0.08)"),
            ),
            title=TITLE_SLICE,
            scales=slice_scales((0.0, 1.0)),
            legend=_LEGEND,
            axes=(uplot.Axis(label="parameter"), uplot.Axis(label="return")),
            aspect=1.6,
        )
        slice_note = gui.add_markdown(EXPLAIN_SLICE)
    with tabs.add_tab("Importance"):
        importance = gui.add_markdown(EXPLAIN_IMPORTANCE)
    with tabs.add_tab("Parallel coordinates"):
        parallel_note = gui.add_markdown(f"{EXPLAIN_PARALLEL}\n\n{NOTHING_YET}")
        parallel = gui.add_image(_BLANK, label=None, format="png")
    with tabs.add_tab("Contour"):
        contour_x = gui.add_dropdown("Across", [NO_STUDY], initial_value=NO_STUDY)
        contour_y = gui.add_dropdown("Up", [NO_STUDY], initial_value=NO_STUDY)
        contour_note = gui.add_markdown(f"{EXPLAIN_CONTOUR}\n\n{NOTHING_YET}")
        contour = gui.add_image(_BLANK, label=None, format="png")
    with tabs.add_tab("Trials"):
        table_state = gui.add_dropdown("Show", TABLE_STATES, initial_value="all")
        table_order = gui.add_dropdown("Order", TABLE_ORDERS, initial_value="newest first")
        table_page = gui.add_number("Page", initial_value=1, min=1, step=1)
        table_pages = gui.add_markdown("")
        download = gui.add_button("Download these trials (CSV)")
        gui.add_markdown(EXPLAIN_TABLE)
        recent = gui.add_markdown("No trials yet.")
    return Page(
        status,
        study,
        summary,
        returns,
        shifts,
        confidence,
        slice_parameter,
        merit_slice,
        table_state,
        table_order,
        table_page,
        table_pages,
        download,
        recent,
        legend,
        replay_note,
        replay_mode,
        replay_number,
        replay_play,
        replay_time,
        replay_readout,
        returns_note,
        shifts_note,
        confidence_note,
        slice_note,
        importance,
        parallel,
        parallel_note,
        contour_x,
        contour_y,
        contour,
        contour_note,
    )
