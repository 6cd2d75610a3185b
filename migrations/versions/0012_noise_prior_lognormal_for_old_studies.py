"""Studies made before the noise prior chosen by the evidence (setting ``noise_prior``,
settings version 4) keep the fit they ran with: their resolved settings get
``"noise_prior": "lognormal"``. New studies get the current default, "adaptive" (a flat prior
on σs where the rewards look noise-free: docs/exploration.md).

Without this, upgrading the server would change the model of every running study between one
ask and the next, since a stored study's missing key takes today's default.

The downgrade drops the key, which the code of revision 0011 does not know (it refuses unknown
settings): a study made with version 4 then keeps the log-normal prior.

Revision ID: 0012
Revises: 0011
Create Date: 2026-12-17
"""

from __future__ import annotations

from collections.abc import Sequence

from app.migration_tools import drop_key, pin_where_missing

revision: str = "0012"
down_revision: str | None = "0011"
branch_labels: str | Sequence[str] | None = None
depends_on: str | Sequence[str] | None = None

NOISE_PRIOR = "noise_prior"


def upgrade() -> None:
    pin_where_missing(NOISE_PRIOR, "lognormal")


def downgrade() -> None:
    drop_key(NOISE_PRIOR)
