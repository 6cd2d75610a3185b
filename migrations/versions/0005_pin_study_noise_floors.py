"""Studies made before the fitted noise's floor became 1e-5 of the targets' root-mean-square
keep the floor of 1e-3 they ran with: their settings get ``"min_noise": 0.001`` unless they name
one. (Where the noise is fixed, as in the paper-1d, grasp and quick presets, the floor is
unused; the pin is harmless there and keeps the rule simple.)

Without this, upgrading the server would refit the model of every running study whose rewards
are nearly deterministic between one ask and the next. New studies get the current default.

Revision ID: 0005
Revises: 0004
Create Date: 2026-12-14
"""

from __future__ import annotations

from collections.abc import Sequence

from app.migration_tools import drop_key, pin_where_missing

revision: str = "0005"
down_revision: str | None = "0004"
branch_labels: str | Sequence[str] | None = None
depends_on: str | Sequence[str] | None = None

MIN_NOISE = "min_noise"
PINNED = 1e-3


def upgrade() -> None:
    pin_where_missing(MIN_NOISE, PINNED)


def downgrade() -> None:
    # Revision 0004's optimizer has no such setting (it would refuse the key) and its floor is
    # fixed at 1e-3: the pin goes, and so does any other floor, which it cannot honour.
    drop_key(MIN_NOISE)
