"""COCO's own post-processing of `merit bench bbob`: the runs in COCO's data format, and `cocopp`.

`merit bench bbob --cocopp DIR` hands each optimizer's runs to COCO's tools, so that the suite's
results can be read in the field's usual figures and tables, beside this project's summary.
A run keeps the points it asked (``record["x"]``), and BBOB's functions are deterministic, so
the export evaluates those points again, in order, through `cocoex`'s observed problems (the
observer writes COCO's .info/.dat/.tdat files as it would have during the run) and checks that
every value is the one the run recorded. `cocopp` then reads the folders and writes its HTML
pages and figures; its ECDF over all 24 functions, one panel per dimension, is copied beside
the benchmark's own summary.

Needs the `peers` extra (coco-experiment, cocopp). The COCO data and cocopp's pages are large
(hundreds of files), so they stay in DIR, outside git.
"""

from __future__ import annotations

import contextlib
import io
import shutil
import warnings
from collections.abc import Mapping, Sequence
from pathlib import Path
from typing import Any

import numpy as np

from benchmarks._common import save_figure


class ExportMismatchError(RuntimeError):
    """A recorded point no longer gives the value its run recorded (a changed suite)."""


def export_runs(records: Mapping[str, Sequence[dict[str, Any]]], folder: Path) -> dict[str, Path]:
    """Gives, per optimizer, the folder of its runs in COCO's data format, written under
    folder/exdata/<optimizer> (replaced if present) by evaluating each run's points again
    through an observed `cocoex` problem. Raises ExportMismatchError where a value differs from the
    run's record by more than 1e-9 relative."""
    import cocoex

    folder = Path(folder).resolve()
    folder.mkdir(parents=True, exist_ok=True)
    suite = cocoex.Suite("bbob", "", "")
    level = cocoex.log_level("warning")  # not COCO's "Results will be output to" lines
    written: dict[str, Path] = {}
    try:
        for name, runs in records.items():
            target = folder / "exdata" / name
            if target.exists():
                shutil.rmtree(target)  # COCO would write to name-001 beside it instead
            with contextlib.chdir(folder):  # COCO's observer writes under ./exdata
                observer = cocoex.Observer(
                    "bbob",
                    f"result_folder: {name} algorithm_name: {name} algorithm_info: merit-bench",
                )
                for record in sorted(runs, key=lambda r: (r["dim"], r["function"], r["instance"])):
                    _replay(suite, observer, name, record)
                del observer  # closes its files
            written[name] = target
    finally:
        cocoex.log_level(level)
    return written


def _replay(suite: Any, observer: Any, name: str, record: dict[str, Any]) -> None:
    """Evaluates one run's points again through its problem, observed by observer."""
    problem = suite.get_problem_by_function_dimension_instance(
        int(record["function"]), int(record["dim"]), int(record["instance"])
    )
    try:
        problem.observe_with(observer)
        f_opt = float(record["f_opt"])
        for x, precision in zip(record["x"], record["precision"], strict=True):
            value = float(problem(np.asarray(x, dtype=float)))
            expected = precision + f_opt
            if abs(value - expected) > 1e-9 * max(1.0, abs(expected)):
                raise ExportMismatchError(
                    f"{name} f{record['function']} i{record['instance']} d{record['dim']}: "
                    f"f(x) = {value}, the run recorded {expected}"
                )
    finally:
        problem.free()  # COCO's observer may watch one problem at a time


def import_cocopp() -> Any:
    """Gives the cocopp module, imported without the warnings of its look for COCO's online
    archive (there is no network here); raises ImportError where it is not installed."""
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        import cocopp
        import cocopp.genericsettings
    return cocopp


def run_cocopp(folders: Sequence[Path], out: Path) -> Path:
    """Gives the folder of cocopp's pages for the COCO data folders, written under out (cocopp's
    output, a timestamped folder, replaces what out held). cocopp's log goes to out/cocopp.log."""
    cocopp = import_cocopp()
    out = Path(out).resolve()
    if out.exists():
        shutil.rmtree(out)
    out.mkdir(parents=True)
    cocopp.genericsettings.figure_file_formats = ["svg", "png"]
    cocopp.genericsettings.in_a_hurry = 0  # figures at 300 dpi (its bootstraps keep their size)
    log = io.StringIO()
    with contextlib.redirect_stdout(log), contextlib.redirect_stderr(log):
        cocopp.main(["-o", str(out), *[str(f) for f in folders]])
    (out / "cocopp.log").write_text(log.getvalue())
    pages = [p for p in out.iterdir() if p.is_dir()]
    if len(pages) != 1:
        raise RuntimeError(f"cocopp wrote {len(pages)} folders in {out}; see {out / 'cocopp.log'}")
    return pages[0]


def ecdf_figures(pages: Path) -> dict[int, Path]:
    """Gives cocopp's ECDF over all functions (pprldmany, "noiselessall") per dimension."""
    found: dict[int, Path] = {}
    for path in sorted(pages.glob("pprldmany_*D_noiselessall.png")):
        found[int(path.name.split("_")[1].rstrip("D"))] = path
    return found


def combine(figures: dict[int, Path], path: Path) -> Path:
    """Gives path: cocopp's per-dimension ECDF figures side by side in one PNG."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.image as mpimg
    import matplotlib.pyplot as plt

    dims = sorted(figures)
    fig, axes = plt.subplots(1, len(dims), figsize=(5.5 * len(dims), 4.6), squeeze=False)
    for ax, dim in zip(axes[0], dims, strict=True):
        ax.imshow(mpimg.imread(figures[dim]))
        ax.set_title(f"COCO's cocopp, d = {dim}", fontsize=10)
        ax.axis("off")
    return save_figure(fig, path)
