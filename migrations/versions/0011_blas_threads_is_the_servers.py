"""``blas_threads`` is no longer a study setting: how many BLAS threads an optimizer computes on
is a matter of where it runs, not of the method, and the server sets it for every study
(``MERIT_BLAS_THREADS``, ``merit serve --blas-threads``; 1 by default, as the setting was). The
upgrade takes the key out of every study's stored settings; a study that had set another value
(rare) now runs on the server's. The models do not change: BLAS threads change no result.

The downgrade puts back ``"blas_threads": 1``, the default the code of revision 0010 resolves
a study with, so that its stored settings are complete again.

Revision ID: 0011
Revises: 0010
Create Date: 2026-12-18
"""

from __future__ import annotations

from collections.abc import Sequence
from typing import Any

from app.migration_tools import rewrite_study_settings

revision: str = "0011"
down_revision: str | None = "0010"
branch_labels: str | Sequence[str] | None = None
depends_on: str | Sequence[str] | None = None

BLAS_THREADS = "blas_threads"
OLD_DEFAULT = 1


def _drop(settings: dict[str, Any]) -> bool:
    if BLAS_THREADS not in settings:
        return False
    del settings[BLAS_THREADS]
    return True


def _restore(settings: dict[str, Any]) -> bool:
    if BLAS_THREADS in settings:
        return False
    settings[BLAS_THREADS] = OLD_DEFAULT
    return True


def upgrade() -> None:
    rewrite_study_settings(_drop)


def downgrade() -> None:
    rewrite_study_settings(_restore)
