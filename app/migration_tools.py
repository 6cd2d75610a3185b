"""What the Alembic revisions that change data, not the schema, share (migrations/versions/0003
on): one pass over the studies that rewrites the settings a rule changes.

The revisions pin the old default of a setting on the studies made before the default changed
(upgrade) and take the pin out again (downgrade); each gives only its rule, most of them the
common one (`pin_where_missing`, `drop_key`). Keep this stable: revisions that ran long ago
call it.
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


def pin_where_missing(key: str, value: Any) -> None:
    """Gives `key` the value `value` in the settings of every study that does not name it: the
    old default a study made before the change ran with (an upgrade)."""

    def pin(settings: dict[str, Any]) -> bool:
        if key in settings:
            return False
        settings[key] = value
        return True

    rewrite_study_settings(pin)


def drop_key(key: str) -> None:
    """Takes `key` out of the settings of every study that holds it, whatever its value (a
    downgrade to code that does not know the setting and would refuse it)."""

    def drop(settings: dict[str, Any]) -> bool:
        if key not in settings:
            return False
        del settings[key]
        return True

    rewrite_study_settings(drop)
