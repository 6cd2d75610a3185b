"""Studies made before the Matérn kernel became the default keep the Gaussian kernel they ran
with: their settings get ``"kernel": "gaussian"`` unless they name a kernel already.

Without this, upgrading the server would change the model of every running study that uses
the defaults between one ask and the next. New studies get the current default.

Revision ID: 0003
Revises: 0002
Create Date: 2026-12-14
"""

from __future__ import annotations

from collections.abc import Sequence
from typing import Any

from app.migration_tools import rewrite_study_settings

revision: str = "0003"
down_revision: str | None = "0002"
branch_labels: str | Sequence[str] | None = None
depends_on: str | Sequence[str] | None = None

KERNEL = "kernel"
PINNED = "gaussian"


def _pin(settings: dict[str, Any]) -> bool:
    if KERNEL in settings:
        return False
    settings[KERNEL] = PINNED
    return True


def _unpin(settings: dict[str, Any]) -> bool:
    if settings.get(KERNEL) != PINNED:
        return False
    del settings[KERNEL]  # revision 0002's code knows no kernel setting
    return True


def upgrade() -> None:
    rewrite_study_settings(_pin)


def downgrade() -> None:
    # A study made after the upgrade with "matern52" keeps it: the older code will refuse its
    # settings rather than silently run it with another kernel.
    rewrite_study_settings(_unpin)
