"""A failed trial's point is known to the model unless the failure released it for another try
(`POST .../fail {"retry": true}`): the column says which. Trials failed before this revision
are kept as they were run, released (the model never saw them), so no running study changes.

Revision ID: 0007
Revises: 0006
Create Date: 2026-12-17
"""

from __future__ import annotations

from collections.abc import Sequence

import sqlalchemy as sa
from alembic import op

revision: str = "0007"
down_revision: str | None = "0006"
branch_labels: str | Sequence[str] | None = None
depends_on: str | Sequence[str] | None = None


def upgrade() -> None:
    # A plain ADD COLUMN (as in 0002): a batch copy of trials is not needed for a new column.
    op.add_column(
        "trials",
        sa.Column("released", sa.Boolean(), nullable=False, server_default=sa.false()),
    )
    op.execute("UPDATE trials SET released = true WHERE state = 'failed'")


def downgrade() -> None:
    op.drop_column("trials", "released")
