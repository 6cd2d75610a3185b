"""A study maximises or minimises its trials' values (`direction`); the studies made before
this revision maximise, as every study did.

Revision ID: 0009
Revises: 0008
Create Date: 2026-12-17
"""

from __future__ import annotations

from collections.abc import Sequence

import sqlalchemy as sa
from alembic import op

revision: str = "0009"
down_revision: str | None = "0008"
branch_labels: str | Sequence[str] | None = None
depends_on: str | Sequence[str] | None = None


def upgrade() -> None:
    # A plain ADD COLUMN (as in 0002): a batch copy of studies would cascade-delete trials.
    op.add_column(
        "studies",
        sa.Column("direction", sa.String(8), nullable=False, server_default=sa.text("'maximize'")),
    )


def downgrade() -> None:
    op.drop_column("studies", "direction")
