"""Studies made before the reward warp (setting ``warping``, settings version 3) keep the GP
they ran with: their resolved settings get ``"warping": "none"``. New studies get the current
default, "tail" (a warp of the bad rewards where it explains them clearly better:
docs/exploration.md).

Without this, upgrading the server would change the model of every running study between one
ask and the next, since a stored study's missing key takes today's default.

The downgrade drops the key, which the code of revision 0009 does not know (it refuses unknown
settings): a study made with version 3 then runs unwarped.

Revision ID: 0010
Revises: 0009
Create Date: 2026-12-17
"""

from __future__ import annotations

from collections.abc import Sequence

from app.migration_tools import drop_key, pin_where_missing

revision: str = "0010"
down_revision: str | None = "0009"
branch_labels: str | Sequence[str] | None = None
depends_on: str | Sequence[str] | None = None

WARPING = "warping"


def upgrade() -> None:
    pin_where_missing(WARPING, "none")


def downgrade() -> None:
    drop_key(WARPING)
