"""What the Alembic revisions that change data, not the schema, share (migrations/versions/0003
on): one pass over the studies that rewrites the settings a rule changes.

The revisions pin the old default of a setting on the studies made before the default changed
(upgrade) and take the pin out again (downgrade); each gives only its rule. Keep this stable:
revisions that ran long ago call it.
"""

from __future__ import annotations

from collections.abc import Callable
from typing import Any

import sqlalchemy as sa
from alembic import op

# The two columns the rewrite needs, as a lightweight table: the revisions must not depend on
# today's ORM models, which describe the head schema.
_studies = sa.table("studies", sa.column("id", sa.Integer), sa.column("settings", sa.JSON))


def rewrite_study_settings(change: Callable[[dict[str, Any]], bool]) -> None:
    """Calls change(settings) on a copy of every study's settings (a dict, {} for none) and
    stores the copy where change says it changed it (returns True)."""
    connection = op.get_bind()
    rows = connection.execute(sa.select(_studies.c.id, _studies.c.settings)).all()
    for study_id, stored in rows:
        settings = dict(stored or {})
        if change(settings):
            connection.execute(
                sa.update(_studies).where(_studies.c.id == study_id).values(settings=settings)
            )
