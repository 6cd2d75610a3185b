"""Studies made before the longer widths' cap of a noise-free fit (setting
``noiseless_max_width``, settings version 5) keep the fit they ran with: their resolved settings
get ``"noiseless_max_width": null`` (a fit under the flat noise prior keeps ``max_width``). New
studies get the current default, 1 box length (docs/exploration.md).

Without this, upgrading the server would change the model of every running study between one
ask and the next, since a stored study's missing key takes today's default.

The downgrade drops the key, which the code of revision 0012 does not know (it refuses unknown
settings): a study made with version 5 then keeps the cap ``max_width`` for every fit.

Revision ID: 0013
Revises: 0012
Create Date: 2026-12-18
"""

from __future__ import annotations

from collections.abc import Sequence

from app.migration_tools import drop_key, pin_where_missing

revision: str = "0013"
down_revision: str | None = "0012"
branch_labels: str | Sequence[str] | None = None
depends_on: str | Sequence[str] | None = None

NOISELESS_MAX_WIDTH = "noiseless_max_width"


def upgrade() -> None:
    pin_where_missing(NOISELESS_MAX_WIDTH, None)


def downgrade() -> None:
    drop_key(NOISELESS_MAX_WIDTH)
