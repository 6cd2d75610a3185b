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

import sqlalchemy as sa
from alembic import op

revision: str = "0003"
down_revision: str | None = "0002"
branch_labels: str | Sequence[str] | None = None
depends_on: str | Sequence[str] | None = None

KERNEL = "kernel"
PINNED = "gaussian"

_studies = sa.table("studies", sa.column("id", sa.Integer), sa.column("settings", sa.JSON))


def _rewrite(change: str) -> None:
    connection = op.get_bind()
    rows = connection.execute(sa.select(_studies.c.id, _studies.c.settings)).all()
    for study_id, settings in rows:
        settings = dict(settings or {})
        if change == "pin" and KERNEL not in settings:
            settings[KERNEL] = PINNED
        elif change == "unpin" and settings.get(KERNEL) == PINNED:
            del settings[KERNEL]  # revision 0002's code knows no kernel setting
        else:
            continue
        connection.execute(
            sa.update(_studies).where(_studies.c.id == study_id).values(settings=settings)
        )


def upgrade() -> None:
    _rewrite("pin")


def downgrade() -> None:
    # A study made after the upgrade with "matern52" keeps it: the older code will refuse its
    # settings rather than silently run it with another kernel.
    _rewrite("unpin")
