"""`GET /v1/settings`: every study setting with its type, default, bounds and meaning, and the
presets, from the optimizer's `Settings` and the reference table of docs/settings.md."""

from __future__ import annotations

import typing
from dataclasses import fields
from typing import Any

from app.optimizer import PRESETS, SETTINGS_VERSION, Settings
from app.schemas import SettingKey, SettingsReference

# Generated from docs/settings.md's table and kept equal to it by tests/docs (the meaning
# of each key in plain text: GET /v1/settings).
SETTING_NOTES: dict[str, tuple[str, str]] = {
    "preset": (
        "a name below",
        "take the preset's values first, then the other keys",
    ),
    "amplitude": (
        "> 0, or null",
        "σa, the GP's signal standard deviation; in units of the rewards' standard deviation when standardize, else reward units; null: fitted",
    ),
    "noise": (
        "> 0, or null",
        "σs, the observation noise, same units; null: fitted",
    ),
    "widths": (
        "> 0 (a number, or a list of d numbers), or null",
        "the kernel's length scales ℓ in the unit box (W = diag(ℓ⁻²)); null: fitted",
    ),
    "max_step": (
        "> 0",
        "m, the largest Eq. 2 step, in widths",
    ),
    "kappa": (
        "≥ 0",
        "κ in the merit M = μ + κσ: more explores more (the starting κ when kappa_growth > 0)",
    ),
    "kappa_growth": (
        "≥ 0",
        "g: κ in use is κ √(1 + g log(N / n0)) after N told trials on a design of n0 (at least 1), so σ counts for more the longer a search runs and an unexplored region wins in the end (GP-UCB's growing β_t); 0: κ fixed, as in the paper (exploration)",
    ),
    "kappa_clock": (
        '"trials", "stagnation"',
        'what κ\'s growth counts: the told trials N (κ √(1 + g log(N / n0))), or "stagnation": S, the told trials since the last one that raised the best posterior mean at the told points by more than the noise σs (κ √(1 + g log(max(1, S / n0))): the trials clock restarted at each progress, so κ stays at its setting while the search makes progress and for n0 trials after). Measured, off by default: about as good as "trials" on BBOB and the boundary problems, not better (exploration)',
    ),
    "kappa_stall": (
        "≥ 0",
        "g_s: κ grows further while the search stays on one mode, by √(1 + g_s max(0, m − 5) / 5) with m the trailing trials within one width of the last one that did not beat the best reward by more than the noise σs; only while the box could be covered (no more corners 2^d, nor cells of one width ∏ 1/ℓ, than told trials) and some corner, face centre or probe point still has σ above 0.3 σa. Off by default: it finds optima on a bound in noisy 1-D and 2-D tasks and costs BBOB's precision (exploration)",
    ),
    "face_starts": (
        "true, false",
        "the mode search also starts on the 2d faces of the box beside the best trial and at its nearest corner, since optima on a bound are common in robot tasks",
    ),
    "no_repeats": (
        "true, false",
        "once repeats have shown the rewards are deterministic (a point told twice gave the same reward), a mode on a told point is replaced by the best point that is none (other modes, rings around it); noisy rewards may still be asked again where the merit says so",
    ),
    "no_pending_repeats": (
        "true, false",
        "a mode on a pending point (asked, not yet told; a batch's earlier picks included) is replaced by the best point that is none (other modes, rings around it), so parallel workers run different points: the pending point's reward is on its way",
    ),
    "n_initial": (
        "integer 0…1000, or null",
        "size of the initial design; null: 4 in 1-D, else min(10, 2d + 2)",
    ),
    "initial_design": (
        '"sobol", "equispaced"',
        "scrambled-Sobol points (seeded), or equispaced cell midpoints",
    ),
    "standardize": (
        "true, false",
        "model the rewards in units of their standard deviation (false: reward units and prior mean 0, the paper's)",
    ),
    "prior_mean": (
        '"worst", "mean"',
        "with standardize: the prior mean at the lowest told reward (pessimistic: untried regions attract only by σ) or at their mean (explores more; for a task whose initial trials all return about the same, see peers)",
    ),
    "warping": (
        '"tail", "power", "none"',
        'with standardize: each fit fits the GP both to the rewards and to a warp of them, and keeps the warp only where it raises the evidence p(rewards) by more than 0.35 nats per trial, so a cost whose range spans orders of magnitude is modelled near its best trials; μ, σ and the merit are reported in reward units. "tail": the Yeo-Johnson transform of the rewards below their mean (λ in [1, 2], from the identity to a logarithm), the good ones as told; "power": of all of them (λ in [0, 2]); "none": the rewards as told (exploration)',
    ),
    "noise_prior": (
        '"adaptive", "lognormal"',
        "with σs fitted: each fit fits σs under its log-normal prior (log σs² ~ N(−4, 1) relative to the signal: σs about 0.14 of its size, within a factor of 3) and again under a flat one, and keeps the flat fit where the rewards look noise-free: it explains them better by more than 0.2 nats per trial, its σs is at most a tenth of the other's, and no two points share a reward exactly (clipped rewards do). Otherwise the prior blurs a simulator's differences below a seventh of the rewards' spread, and the search cannot refine its best trials. \"lognormal\": always the first fit (exploration)",
    ),
    "noise_model": (
        '"homoscedastic", "heteroscedastic"',
        "one σs for the whole box, or \"heteroscedastic\": σs(x), a noise level per point from a second GP with a non-zero mean (the fit's log σs²) on the log of the first GP's residuals, iterated three times as in Kersting et al. (2007)'s most-likely heteroscedastic GP; each fit then refits σa and the widths under it. The merit's σ is that of the GP whose trial at x has noise σs(x), so a trial in a noisy region counts for less and a clean one for more; predict reports σs at each point. Measured, off by default: better where the noise varies over the box in 4-D, not in 1-D (exploration)",
    ),
    "kernel": (
        '"matern52", "gaussian"',
        "the Matérn 5/2 kernel, or the paper's Gaussian one",
    ),
    "max_width": (
        "≥ 0.05, or null",
        "fitted widths stay at most this many box lengths; null: min(1, √(d/6)), the RMS distance between two random points of the box (Optimizer.max_width gives the cap in use)",
    ),
    "noiseless_max_width": (
        "≥ 0.05, or null",
        'a fit that finds the rewards noise-free (noise_prior "adaptive" kept the flat prior) may take widths up to the larger of this and max_width, box lengths; null: max_width. Exact rewards can show a long width along a valley that noisy ones cannot; measured better on BBOB in 2-D (exploration)',
    ),
    "min_noise": (
        "> 0 and ≤ 1",
        "a fitted σs stays at least this times the root-mean-square of the targets in model units: a floor for the arithmetic, so a deterministic reward is not blurred",
    ),
    "expansions": (
        "integer 0…12",
        "an accepted step is doubled up to this many times while that raises M (0: the paper's step exactly)",
    ),
    "merge_radius": (
        "≥ 0",
        "a start that comes this close (in widths) to a start of higher merit stops there (0: every start climbs to its end, as in Alg. 1)",
    ),
    "max_starts": (
        "integer 1…256",
        "the mode search starts from every told point up to this many, then from the best by merit",
    ),
    "extra_starts": (
        "integer 0…256",
        "random starts added to the told points",
    ),
    "max_iterations": (
        "integer 1…1000",
        "steps per start at most",
    ),
    "tolerance": (
        "≥ 1e-12",
        "the smallest step that counts, in widths: a start whose step is smaller has converged",
    ),
    "fit_start": (
        "integer 2…1000",
        "the fewest told trials for a marginal-likelihood fit",
    ),
    "refit_growth": (
        "> 0, or null",
        "refit after every tell up to 32 trials, then when N has grown by this fraction; null: fit once",
    ),
    "fit_max_points": (
        "integer 2…2048",
        "a fit uses at most this many trials (a seeded subset)",
    ),
    "fit_restarts": (
        "integer 0…16",
        "random restarts of L-BFGS-B beside the default start",
    ),
    "max_exact": (
        "integer 4…5000",
        "the GP conditions on every told trial up to this many, then on a deterministic subset (latency)",
    ),
    "search_seconds": (
        "> 0, at most 600",
        "an ask's mode search stops at this deadline with the best mode found so far (the search is anytime: every step raised the merit); the suggestion then says complete: false",
    ),
    "fit_seconds": (
        "> 0, at most 600",
        "a hyperparameter fit stops at this deadline with the best of its restarts so far (such a fit is not cached, so a later ask may fit again)",
    ),
    "lease_seconds": (
        "> 0",
        "how long an asked trial of this study stays pending without a heartbeat",
    ),
}


def _type(annotation: Any) -> str:
    text = str(annotation).replace("typing.", "")
    return {"float | tuple[float, ...] | None": "number, list of numbers or null"}.get(text, text)


def reference() -> SettingsReference:
    """Gives every key of a study's settings and the presets' values."""
    defaults = Settings()
    hints = typing.get_type_hints(Settings)
    keys = [
        SettingKey(
            name=f.name,
            type=_type(hints[f.name]),
            default=getattr(defaults, f.name),
            bounds=SETTING_NOTES[f.name][0],
            meaning=SETTING_NOTES[f.name][1],
        )
        for f in fields(Settings)
    ]
    keys.append(
        SettingKey(
            name="lease_seconds",
            type="float | None",
            default=None,
            bounds=SETTING_NOTES["lease_seconds"][0],
            meaning=SETTING_NOTES["lease_seconds"][1] + " (null: the server's --lease-seconds)",
        )
    )
    base = defaults.to_dict()
    presets = {
        name: {k: v for k, v in preset.to_dict().items() if k != "preset" and base[k] != v}
        for name, preset in PRESETS.items()
    }
    return SettingsReference(version=SETTINGS_VERSION, keys=keys, presets=presets)
