"""Free JSON metadata per study (the task and its geometry, for the dashboard), and an index
for the ask's query of a study's pending and complete trials.

Revision ID: 0002
Revises: 0001
Create Date: 2026-12-13
"""

from __future__ import annotations

from collections.abc import Sequence

import sqlalchemy as sa
from alembic import op

revision: str = "0002"
down_revision: str | None = "0001"
branch_labels: str | Sequence[str] | None = None
depends_on: str | Sequence[str] | None = None


def upgrade() -> None:
    # Studies made before this revision get an empty object, so the column can be NOT NULL.
    # A plain ADD COLUMN, not a batch copy: on SQLite with foreign keys on, dropping the old
    # studies table would cascade-delete every trial.
    op.add_column(
        "studies",
        sa.Column("metadata", sa.JSON(), nullable=False, server_default=sa.text("'{}'")),
    )
    op.create_index("ix_trials_study_state", "trials", ["study_id", "state"])


def downgrade() -> None:
    op.drop_index("ix_trials_study_state", table_name="trials")
    op.drop_column("studies", "metadata")
