"""Studies made before pending points were kept from being asked again (setting
``no_pending_repeats``, settings version 6) keep the batches they had: their resolved settings
get ``"no_pending_repeats": false`` (a mode on a pending point may be asked while it runs). New
studies get the current default, true (docs/exploration.md).

Without this, upgrading the server would change the asks of every running study between one
ask and the next, since a stored study's missing key takes today's default.

The downgrade drops the key, which the code of revision 0013 does not know (it refuses unknown
settings): a study made with version 6 then lets a pending point be asked again.

Revision ID: 0014
Revises: 0013
Create Date: 2026-12-18
"""

from __future__ import annotations

from collections.abc import Sequence

from app.migration_tools import drop_key, pin_where_missing

revision: str = "0014"
down_revision: str | None = "0013"
branch_labels: str | Sequence[str] | None = None
depends_on: str | Sequence[str] | None = None

NO_PENDING_REPEATS = "no_pending_repeats"


def upgrade() -> None:
    pin_where_missing(NO_PENDING_REPEATS, False)


def downgrade() -> None:
    drop_key(NO_PENDING_REPEATS)
