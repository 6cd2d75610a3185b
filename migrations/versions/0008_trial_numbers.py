"""Every trial has a number, its place in its study (0, 1, 2 … like Optuna's
``trial.number``), beside the id that is unique over the server. The trials made before this
revision are numbered in the order of their ids, per study.

Revision ID: 0008
Revises: 0007
Create Date: 2026-12-17
"""

from __future__ import annotations

from collections.abc import Sequence

import sqlalchemy as sa
from alembic import op

revision: str = "0008"
down_revision: str | None = "0007"
branch_labels: str | Sequence[str] | None = None
depends_on: str | Sequence[str] | None = None

_trials = sa.table(
    "trials",
    sa.column("id", sa.Integer),
    sa.column("study_id", sa.Integer),
    sa.column("number", sa.Integer),
)


def upgrade() -> None:
    # Nullable in the schema (a plain ADD COLUMN; a batch copy of trials is not needed), always
    # set by the code.
    op.add_column("trials", sa.Column("number", sa.Integer(), nullable=True))
    connection = op.get_bind()
    rows = connection.execute(
        sa.select(_trials.c.id, _trials.c.study_id).order_by(_trials.c.study_id, _trials.c.id)
    ).all()
    counts: dict[int, int] = {}
    for trial_id, study_id in rows:
        number = counts.get(study_id, 0)
        counts[study_id] = number + 1
        connection.execute(sa.update(_trials).where(_trials.c.id == trial_id).values(number=number))
    op.create_index("ux_trials_study_number", "trials", ["study_id", "number"], unique=True)


def downgrade() -> None:
    op.drop_index("ux_trials_study_number", table_name="trials")
    op.drop_column("trials", "number")
