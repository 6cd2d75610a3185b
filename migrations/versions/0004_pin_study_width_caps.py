"""Studies made before the fitted widths' cap became min(1, √(d/6)) box lengths keep the cap of
one box length they ran with: their settings get ``"max_width": 1.0`` unless they name a cap,
or a preset that sets its own (``pd`` and ``grasp``: 20).

Without this, upgrading the server would refit the model of every running study in fewer than
six parameters that uses the defaults between one ask and the next. New studies get the
current default.

Revision ID: 0004
Revises: 0003
Create Date: 2026-12-14
"""

from __future__ import annotations

from collections.abc import Sequence
from typing import Any

from app.migration_tools import rewrite_study_settings

revision: str = "0004"
down_revision: str | None = "0003"
branch_labels: str | Sequence[str] | None = None
depends_on: str | Sequence[str] | None = None

MAX_WIDTH = "max_width"
PINNED = 1.0
# The presets of revision 0003 that leave the cap to the default (pd and grasp set 20).
DEFAULT_CAP_PRESETS = (None, "default", "paper-1d", "quick")


def _pin(settings: dict[str, Any]) -> bool:
    if MAX_WIDTH in settings or settings.get("preset") not in DEFAULT_CAP_PRESETS:
        return False
    settings[MAX_WIDTH] = PINNED
    return True


def _unpin(settings: dict[str, Any]) -> bool:
    if settings.get(MAX_WIDTH) != PINNED:
        return False
    del settings[MAX_WIDTH]  # revision 0003's default is one box length: the same model
    return True


def upgrade() -> None:
    rewrite_study_settings(_pin)


def downgrade() -> None:
    rewrite_study_settings(_unpin)
