"""Every study stores its resolved settings (every key filled in) and the version of the
defaults it was resolved with, so a later change of defaults never changes a running study and
needs no data migration, and ``GET /v1/studies/{name}`` shows what a study really uses.

The studies made before this revision are resolved with the defaults they ran with, version 1,
written out below as they were (not imported: a later release changes the code's defaults, and
this revision must keep giving the same answer). A study's own keys win over its preset's, and
its preset's over the defaults; ``lease_seconds`` (the server's key) is kept as it was.

The downgrade keeps what differs from the version-1 resolution of the study's preset (and the
preset's name): the same settings, written the short way the code of revision 0005 reads,
less the keys that code does not know (NEW_KEYS, and any key added later).

Revision ID: 0006
Revises: 0005
Create Date: 2026-12-17
"""

from __future__ import annotations

from collections.abc import Sequence
from typing import Any

import sqlalchemy as sa
from alembic import op

from app.migration_tools import rewrite_study_settings

revision: str = "0006"
down_revision: str | None = "0005"
branch_labels: str | Sequence[str] | None = None
depends_on: str | Sequence[str] | None = None

LEASE = "lease_seconds"
# Keys the code of revision 0005 does not know: the downgrade drops them (a study made with the
# defaults of version 2 then runs with the switches of version 1).
NEW_KEYS = ("kappa_growth", "face_starts", "no_repeats")
VERSION_1: dict[str, Any] = {
    "preset": None,
    "amplitude": None,
    "noise": None,
    "widths": None,
    "max_step": 0.5,
    "kappa": 1.0,
    "kappa_growth": 0.0,
    "face_starts": False,
    "no_repeats": False,
    "n_initial": None,
    "initial_design": "sobol",
    "standardize": True,
    "prior_mean": "worst",
    "kernel": "matern52",
    "max_width": None,
    "min_noise": 1e-05,
    "expansions": 6,
    "merge_radius": 0.01,
    "max_starts": 32,
    "extra_starts": 8,
    "max_iterations": 100,
    "tolerance": 0.0001,
    "fit_start": 3,
    "refit_growth": 0.1,
    "fit_max_points": 256,
    "fit_restarts": 2,
    "blas_threads": 1,
    "max_exact": 2000,
}
# What each preset of version 1 set beside the defaults.
PRESETS_1: dict[str, dict[str, Any]] = {
    "default": {},
    "paper-1d": {
        "amplitude": 0.5,
        "noise": 0.05,
        "widths": 0.1,
        "n_initial": 4,
        "initial_design": "equispaced",
        "standardize": False,
        "kernel": "gaussian",
        "expansions": 0,
        "merge_radius": 0.0,
    },
    "pd": {
        "amplitude": 0.7071067811865476,
        "standardize": False,
        "kernel": "gaussian",
        "max_width": 20.0,
        "merge_radius": 0.0,
    },
    "grasp": {
        "amplitude": 0.6,
        "noise": 0.1,
        "standardize": False,
        "kernel": "gaussian",
        "max_width": 20.0,
        "merge_radius": 0.0,
        "fit_start": 25,
        "refit_growth": None,
    },
    "quick": {
        "amplitude": 0.5,
        "noise": 0.05,
        "widths": 0.2,
        "expansions": 0,
        "max_starts": 4,
        "extra_starts": 2,
        "max_iterations": 20,
    },
}


def _base(preset: Any) -> dict[str, Any]:
    return {**VERSION_1, **PRESETS_1.get(preset, {}), "preset": preset}


def _resolve(settings: dict[str, Any]) -> bool:
    given = dict(settings)
    settings.clear()
    settings.update({**_base(given.get("preset")), **given})
    return settings != given


def _shorten(settings: dict[str, Any]) -> bool:
    full = dict(settings)
    base = _base(full.get("preset"))
    settings.clear()
    settings.update(
        {
            k: v
            for k, v in full.items()
            # Keys the code of revision 0005 does not know (NEW_KEYS, and keys later versions
            # add with a neutral default) are dropped: that code refuses unknown settings.
            if k == LEASE or (k in base and k not in NEW_KEYS and base[k] != v)
        }
    )
    if full.get("preset") is not None:
        settings["preset"] = full["preset"]
    return settings != full


def upgrade() -> None:
    # A plain ADD COLUMN (as in 0002): a batch copy of studies would cascade-delete trials.
    op.add_column(
        "studies",
        sa.Column("settings_version", sa.Integer(), nullable=False, server_default=sa.text("1")),
    )
    rewrite_study_settings(_resolve)


def downgrade() -> None:
    rewrite_study_settings(_shorten)
    op.drop_column("studies", "settings_version")
