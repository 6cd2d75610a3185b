"""Settings of the optimizer: one frozen dataclass, its JSON form and the named presets."""

from __future__ import annotations

import math
import warnings
from collections.abc import Mapping
from dataclasses import asdict, dataclass, fields, replace
from typing import Any

from ._blas import check_blas_threads
from ._fit import MIN_NOISE
from ._kernels import KERNELS
from ._noise import NOISE_MODELS
from ._warp import WARPINGS

# The version of the defaults (and presets) that Settings() resolves with. A study stores its
# settings resolved at creation, with this number, so a change of defaults never changes a study
# that exists: 1 until the exploration defaults (kappa_growth, face_starts, no_repeats), 2 from
# them, 3 from the reward warp (warping "tail"), 4 from the noise prior chosen by the evidence
# (noise_prior "adaptive"), 5 from the longer widths' cap of a noise-free fit
# (noiseless_max_width), 6 from pending points not asked again (no_pending_repeats); docs:
# exploration.
SETTINGS_VERSION = 6
INITIAL_DESIGNS = ("sobol", "equispaced")
PRIOR_MEANS = ("worst", "mean")
KAPPA_CLOCKS = ("trials", "stagnation")
NOISE_PRIORS = ("adaptive", "lognormal")
# A key that was a setting and is no longer: how many BLAS threads the optimizer computes on is
# a matter of where it runs, not of the method (Optimizer(blas_threads=...), a server's
# MERIT_BLAS_THREADS). Settings.from_dict still takes it, checks it and drops it with a
# DeprecationWarning; an Optimizer given it in a settings dict uses it (moved_blas_threads).
MOVED_BLAS_THREADS = "blas_threads"


@dataclass(frozen=True)
class Settings:
    """Hyperparameters and search options; ``None`` for amplitude/noise/widths means "fit".

    Units: ``amplitude`` (σa) and ``noise`` (σs) are in reward units when ``standardize`` is
    false (the paper: prior mean zero, returns in [0, 1]) and in units of the told rewards'
    standard deviation when it is true. ``widths`` are the kernel's length scales ℓ in the unit
    box (W = diag(ℓ⁻²)); fitted ones stay at most ``max_width`` box lengths, by default
    ``default_max_width(d)`` = min(1, √(d/6)) (20 in the paper presets); a fit that finds the
    rewards noise-free (``noise_prior`` "adaptive" kept the flat prior) may take widths up to
    the larger of that and ``noiseless_max_width`` (1 box length; None: no more). ``max_step`` (m)
    is in widths. A fitted ``noise`` stays at least ``min_noise`` times the root-mean-square of
    the targets in model units: a floor for the arithmetic (1e-5), low enough that a
    deterministic reward is not blurred, so the data decide the noise. ``prior_mean`` says
    where the standardised GP's prior mean sits: at the lowest told reward ("worst":
    pessimistic, as the paper's zero is the worst return, so untried regions attract only by
    σ) or at their mean ("mean").

    Beyond the paper, the defaults keep unexplored regions competitive (docs: exploration):
    κ grows slowly with the told trials (``kappa_growth``, GP-UCB's growing β_t), the mode
    search also starts on the box's faces beside the best trial (``face_starts``), and a told
    point is not asked again once repeats have shown the rewards are deterministic
    (``no_repeats``), nor a pending one while it runs (``no_pending_repeats``: parallel workers
    get different points). The paper presets turn these off. ``kappa_clock`` "stagnation" counts
    that growth from the last told trial that raised the best posterior mean, not from the
    design's end. ``kappa_stall`` (off by default) grows κ further while the search stalls on
    one mode where the box could still be covered. ``warping`` "tail" (with ``standardize``)
    fits the GP both to the rewards and to a Yeo-Johnson warp of those below their mean, and
    keeps the warp where it explains them clearly better, so a cost whose range spans orders
    of magnitude is modelled where it matters (near the best trials); "power" warps all of
    them; "none" models the rewards as told. ``noise_prior`` "adaptive" fits σs under its
    log-normal prior and under a flat one, and keeps the flat fit where it explains the
    rewards clearly better (a simulator without noise); "lognormal" always keeps the first.
    ``noise_model`` "heteroscedastic" gives σs a value per point, σs(x), from a second GP on
    the log of the residuals' spread (``_noise``), where "homoscedastic" has one σs for the box.
    """

    preset: str | None = None
    amplitude: float | None = None
    noise: float | None = None
    widths: float | tuple[float, ...] | None = None
    max_step: float = 0.5
    kappa: float = 1.0
    kappa_growth: float = 2.0  # κ grows as κ √(1 + g log(N / n0)) (Optimizer.kappa); 0: fixed
    kappa_clock: str = "trials"  # what drives κ's growth: N, or "stagnation" (Optimizer.kappa)
    kappa_stall: float = 0.0  # κ grows while the search stalls on one mode (Optimizer.kappa)
    face_starts: bool = True  # mode-search starts on the box's faces beside the best trial
    no_repeats: bool = True  # never ask a told point again once repeats gave the same reward
    no_pending_repeats: bool = True  # never ask a pending point (asked, not told) again
    n_initial: int | None = None  # None: 4 in 1-D, else min(10, 2d + 2) Sobol points
    initial_design: str = "sobol"
    standardize: bool = True
    prior_mean: str = "worst"  # with standardize: the lowest told reward, or "mean"
    warping: str = "tail"  # warp bad rewards where that explains them better (_warp.py)
    noise_prior: str = "adaptive"  # σs's log-normal prior, or a flat one where rewards look exact
    noise_model: str = "homoscedastic"  # one σs, or σs(x) from a second GP (_noise.py)
    kernel: str = "matern52"  # Matérn 5/2, or the paper's "gaussian" (see _kernels.py)
    max_width: float | None = None  # fitted widths ≤ this (box lengths); None: default_max_width
    noiseless_max_width: float | None = 1.0  # the cap of a fit finding the rewards noise-free
    min_noise: float = MIN_NOISE  # fitted σs ≥ this × the targets' rms (model units): 1e-5
    expansions: int = 6  # step doublings per Eq. 2 step (0: the paper's step exactly)
    merge_radius: float = 0.01  # a start this close (widths) behind another stops (0: never)
    max_starts: int = 32  # every stored point up to this many, then the best by merit
    extra_starts: int = 8  # random starts added to the stored points
    max_iterations: int = 100
    tolerance: float = 1e-4  # smallest step that counts, in widths
    fit_start: int = 3  # fewest told trials for a marginal-likelihood fit
    refit_growth: float | None = 0.1  # refit when N grew by this fraction (None: fit once)
    fit_max_points: int = 256  # a fit uses at most this many trials (a seeded subset)
    fit_restarts: int = 2  # random restarts of L-BFGS-B beside the default start
    max_exact: int = 2000  # the GP conditions on every told trial up to this many (_subset.py)
    search_seconds: float = 10.0  # an ask's mode search stops here with the best so far
    fit_seconds: float = 30.0  # a hyperparameter fit keeps the best of its restarts so far

    def __post_init__(self) -> None:
        _check(self)

    @classmethod
    def from_dict(cls, data: Mapping[str, Any] | None) -> Settings:
        """Gives the Settings of a JSON dict: the preset's values first, then the other keys."""
        if data is None:
            return cls()
        if not isinstance(data, Mapping):
            raise ValueError(f"settings must be a JSON object, got {type(data).__name__}")
        if MOVED_BLAS_THREADS in data:
            check_blas_threads(data[MOVED_BLAS_THREADS], f"setting {MOVED_BLAS_THREADS!r}")
            warnings.warn(
                f"setting {MOVED_BLAS_THREADS!r} is no longer a setting of the method: pass "
                "Optimizer(..., blas_threads=N) (a server: MERIT_BLAS_THREADS or merit serve "
                "--blas-threads); a settings dict given to an Optimizer still sets it, for now",
                DeprecationWarning,
                stacklevel=3,
            )
            data = {k: v for k, v in data.items() if k != MOVED_BLAS_THREADS}
        known = {f.name for f in fields(cls)}
        unknown = sorted(set(data) - known)
        if unknown:
            raise ValueError(
                f"unknown setting(s) {unknown}: the known settings are {sorted(known)}"
            )
        preset = data.get("preset")
        if preset is None:
            base = cls()
        elif not isinstance(preset, str) or preset not in PRESETS:
            raise ValueError(f"unknown preset {preset!r}: choose one of {sorted(PRESETS)}")
        else:
            base = PRESETS[preset]
        values = {k: v for k, v in data.items() if k != "preset"}
        if isinstance(values.get("widths"), list):
            values["widths"] = tuple(values["widths"])
        try:
            return replace(base, preset=preset, **values)
        except TypeError as exc:
            raise ValueError(f"invalid settings {dict(data)}: {exc}") from exc

    @classmethod
    def coerce(cls, settings: Settings | Mapping[str, Any] | None) -> Settings:
        """Gives Settings from a Settings, a JSON dict or None (the defaults)."""
        if isinstance(settings, Settings):
            return settings
        return cls.from_dict(settings)

    def to_dict(self) -> dict[str, Any]:
        """Gives the JSON form; ``Settings.from_dict(s.to_dict()) == s``."""
        out = asdict(self)
        if isinstance(self.widths, tuple):
            out["widths"] = list(self.widths)
        return out


def moved_blas_threads(settings: object) -> tuple[bool, int | None]:
    """Gives (whether the settings dict holds the deprecated ``blas_threads``, its value)."""
    if isinstance(settings, Mapping) and MOVED_BLAS_THREADS in settings:
        return True, check_blas_threads(
            settings[MOVED_BLAS_THREADS], f"setting {MOVED_BLAS_THREADS!r}"
        )
    return False, None


def default_max_width(dim: int) -> float:
    """Gives the fitted widths' default cap in box lengths: min(1, √(d/6)).

    √(d/6) is the root-mean-square distance between two uniform points of the unit box
    (E‖x - y‖² = d/6): a width beyond it says the reward barely changes between two typical
    trials, which a few trials cannot tell from a feature they missed. One box length caps it
    from d = 6 on, so μ does not extrapolate trends far past the data (docs: benchmarks, peers).
    """
    return min(1.0, math.sqrt(dim / 6.0))


def _number(name: str, value: Any, *, positive: bool = True, allow_none: bool = False) -> None:
    if value is None and allow_none:
        return
    if isinstance(value, bool) or not isinstance(value, int | float) or not math.isfinite(value):
        raise ValueError(f"setting {name!r} must be a finite number, got {value!r}")
    if positive and value <= 0:
        raise ValueError(f"setting {name!r} must be > 0, got {value!r}")


# The largest value of each setting whose cost grows with it, so that no study's settings can
# hold the server for minutes or fill its memory: an ask's work is about max_starts + extra_starts
# climbs of max_iterations steps of up to 2^expansions trial points each, a fit (fit_restarts + 1)
# L-BFGS-B runs on fit_max_points trials, and the GP's memory grows as max_exact².
LIMITS: dict[str, int] = {
    "n_initial": 1000,
    "expansions": 12,
    "max_starts": 256,
    "extra_starts": 256,
    "max_iterations": 1000,
    "fit_start": 1000,
    "fit_max_points": 2048,
    "fit_restarts": 16,
    "max_exact": 5000,
}


# The longest deadline a study may set for one ask's search or one fit.
MAX_SECONDS = 600.0


def _integer(name: str, value: Any, minimum: int, *, allow_none: bool = False) -> None:
    if value is None and allow_none:
        return
    largest = LIMITS.get(name)
    if (
        isinstance(value, bool)
        or not isinstance(value, int)
        or value < minimum
        or (largest is not None and value > largest)
    ):
        within = f"between {minimum} and {largest}" if largest is not None else f">= {minimum}"
        raise ValueError(f"setting {name!r} must be an integer {within}, got {value!r}")


def _check(s: Settings) -> None:
    """Raises a ValueError naming the first bad value of s."""
    _number("amplitude", s.amplitude, allow_none=True)
    _number("noise", s.noise, allow_none=True)
    if isinstance(s.widths, tuple):
        if not s.widths:
            raise ValueError("setting 'widths' must be a number or a non-empty list of numbers")
        for w in s.widths:
            _number("widths", w)
    else:
        _number("widths", s.widths, allow_none=True)
    _number("max_step", s.max_step)
    _number("kappa", s.kappa, positive=False)
    if s.kappa < 0:
        raise ValueError(f"setting 'kappa' must be >= 0, got {s.kappa!r}")
    _number("kappa_growth", s.kappa_growth, positive=False)
    if s.kappa_growth < 0:
        raise ValueError(f"setting 'kappa_growth' must be >= 0, got {s.kappa_growth!r}")
    if s.kappa_clock not in KAPPA_CLOCKS:
        raise ValueError(
            f"setting 'kappa_clock' must be one of {KAPPA_CLOCKS}, got {s.kappa_clock!r}"
        )
    _number("kappa_stall", s.kappa_stall, positive=False)
    if s.kappa_stall < 0:
        raise ValueError(f"setting 'kappa_stall' must be >= 0, got {s.kappa_stall!r}")
    if not isinstance(s.face_starts, bool):
        raise ValueError(f"setting 'face_starts' must be true or false, got {s.face_starts!r}")
    for name in ("no_repeats", "no_pending_repeats"):
        if not isinstance(getattr(s, name), bool):
            raise ValueError(f"setting {name!r} must be true or false, got {getattr(s, name)!r}")
    _integer("n_initial", s.n_initial, 0, allow_none=True)
    if s.initial_design not in INITIAL_DESIGNS:
        raise ValueError(
            f"setting 'initial_design' must be one of {INITIAL_DESIGNS}, got {s.initial_design!r}"
        )
    if s.prior_mean not in PRIOR_MEANS:
        raise ValueError(f"setting 'prior_mean' must be one of {PRIOR_MEANS}, got {s.prior_mean!r}")
    if s.warping not in WARPINGS:
        raise ValueError(f"setting 'warping' must be one of {WARPINGS}, got {s.warping!r}")
    if s.noise_prior not in NOISE_PRIORS:
        raise ValueError(
            f"setting 'noise_prior' must be one of {NOISE_PRIORS}, got {s.noise_prior!r}"
        )
    if s.noise_model not in NOISE_MODELS:
        raise ValueError(
            f"setting 'noise_model' must be one of {NOISE_MODELS}, got {s.noise_model!r}"
        )
    if s.kernel not in KERNELS:
        raise ValueError(f"setting 'kernel' must be one of {KERNELS}, got {s.kernel!r}")
    _number("max_width", s.max_width, allow_none=True)
    if s.max_width is not None and s.max_width < 0.05:
        raise ValueError(f"setting 'max_width' must be >= 0.05 box lengths, got {s.max_width!r}")
    _number("noiseless_max_width", s.noiseless_max_width, allow_none=True)
    if s.noiseless_max_width is not None and s.noiseless_max_width < 0.05:
        raise ValueError(
            "setting 'noiseless_max_width' must be >= 0.05 box lengths, got "
            f"{s.noiseless_max_width!r}"
        )
    _number("min_noise", s.min_noise)
    if s.min_noise > 1.0:
        raise ValueError(f"setting 'min_noise' must be <= 1, got {s.min_noise!r}")
    if not isinstance(s.standardize, bool):
        raise ValueError(f"setting 'standardize' must be true or false, got {s.standardize!r}")
    _integer("expansions", s.expansions, 0)
    _number("merge_radius", s.merge_radius, positive=False)
    if s.merge_radius < 0:
        raise ValueError(f"setting 'merge_radius' must be >= 0, got {s.merge_radius!r}")
    _integer("max_starts", s.max_starts, 1)
    _integer("extra_starts", s.extra_starts, 0)
    _integer("max_iterations", s.max_iterations, 1)
    _number("tolerance", s.tolerance)
    if s.tolerance < 1e-12:
        raise ValueError(f"setting 'tolerance' must be >= 1e-12 widths, got {s.tolerance!r}")
    _integer("fit_start", s.fit_start, 2)
    _number("refit_growth", s.refit_growth, allow_none=True)
    _integer("fit_max_points", s.fit_max_points, 2)
    _integer("fit_restarts", s.fit_restarts, 0)
    _integer("max_exact", s.max_exact, 4)
    for name in ("search_seconds", "fit_seconds"):
        value = getattr(s, name)
        _number(name, value)
        if value > MAX_SECONDS:
            raise ValueError(f"setting {name!r} must be at most {MAX_SECONDS:g} s, got {value!r}")


# The paper's search exactly: κ fixed, starts at the stored points (and random ones) only, and
# a told point may be asked again; the defaults add to it (see Settings).
_PAPER_SEARCH: dict[str, Any] = {
    "kappa_growth": 0.0,
    "kappa_stall": 0.0,
    "face_starts": False,
    "no_repeats": False,
    "no_pending_repeats": False,
    "warping": "none",
    "noise_prior": "lognormal",
}

PRESETS: dict[str, Settings] = {
    # Robust defaults for problems nobody tuned: standardised rewards with a pessimistic prior
    # mean (the worst told reward), everything fitted, widths at most one box length, κ growing
    # with the trials, starts on the faces, no repeats of deterministic rewards.
    "default": Settings(preset="default"),
    # Sec. III-A exactly: zero prior mean, W⁻¹ = 0.01 (ℓ = 0.1), fixed σa and σs, 4
    # equispaced initial points, the plain Eq. 2 step.
    "paper-1d": Settings(
        preset="paper-1d",
        **_PAPER_SEARCH,
        kernel="gaussian",
        amplitude=0.5,
        noise=0.05,
        widths=0.1,
        standardize=False,
        n_initial=4,
        initial_design="equispaced",
        expansions=0,
        merge_radius=0.0,
    ),
    # Sec. III-B: σa² = 0.5 on returns in [0, 1]; widths and noise by marginal likelihood.
    # Every start climbs to its end in the paper presets (merge_radius 0), as in Alg. 1.
    "pd": Settings(
        preset="pd",
        **_PAPER_SEARCH,
        kernel="gaussian",
        amplitude=math.sqrt(0.5),
        standardize=False,
        max_width=20.0,
        merge_radius=0.0,
    ),
    # Sec. III-C: widths fitted once on the demonstrations (the first 25 trials); σa, σs fixed.
    "grasp": Settings(
        preset="grasp",
        **_PAPER_SEARCH,
        kernel="gaussian",
        amplitude=0.6,
        noise=0.1,
        standardize=False,
        fit_start=25,
        refit_growth=None,
        max_width=20.0,
        merge_radius=0.0,
    ),
    # For load tests and service benchmarks, which measure the service, not the model: fixed
    # hyperparameters and a short mode search, so an ask costs milliseconds, not a fit.
    "quick": Settings(
        preset="quick",
        **_PAPER_SEARCH,
        amplitude=0.5,
        noise=0.05,
        widths=0.2,
        max_starts=4,
        extra_starts=2,
        max_iterations=20,
        expansions=0,
    ),
}
