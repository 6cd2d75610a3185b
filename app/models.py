"""The SQLAlchemy 2.0 tables. Alembic's revisions in migrations/ are the only source of the
schema; these classes mirror them for queries (a test checks the two agree)."""

from __future__ import annotations

from datetime import datetime
from typing import Any

from sqlalchemy import (
    JSON,
    Boolean,
    DateTime,
    Float,
    ForeignKey,
    Index,
    Integer,
    String,
    false,
    text,
)
from sqlalchemy.orm import DeclarativeBase, Mapped, mapped_column, relationship

PENDING, COMPLETE, FAILED, EXPIRED = "pending", "complete", "failed", "expired"
# Stored states. `expired` is never stored: it is a pending trial whose lease has run out, so
# every server process agrees on it without a sweeper.
STORED_STATES = (PENDING, COMPLETE, FAILED)


class Base(DeclarativeBase):
    """Base of Merit's tables."""


class Study(Base):
    """A named search: its parameters with bounds, optimizer settings and initial points."""

    __tablename__ = "studies"

    id: Mapped[int] = mapped_column(Integer, primary_key=True)
    name: Mapped[str] = mapped_column(String(100), unique=True, nullable=False)
    parameters: Mapped[list[dict[str, Any]]] = mapped_column(JSON, nullable=False)
    # Resolved at creation: every optimizer key (defaults of `settings_version` filled in), plus
    # the server's `lease_seconds` when the study set one.
    settings: Mapped[dict[str, Any]] = mapped_column(JSON, nullable=False)
    settings_version: Mapped[int] = mapped_column(
        Integer, nullable=False, default=1, server_default=text("1")
    )
    initial_points: Mapped[list[dict[str, float]] | None] = mapped_column(JSON, nullable=True)
    seed: Mapped[int] = mapped_column(Integer, nullable=False, default=0)
    # "maximize" or "minimize" the trials' values (rewards are stored as told).
    direction: Mapped[str] = mapped_column(
        String(8), nullable=False, default="maximize", server_default=text("'maximize'")
    )
    # `metadata` is taken by SQLAlchemy's declarative base, hence the attribute name.
    meta: Mapped[dict[str, Any]] = mapped_column("metadata", JSON, nullable=False, default=dict)
    created_at: Mapped[datetime] = mapped_column(DateTime(), nullable=False)

    trials: Mapped[list[Trial]] = relationship(back_populates="study", lazy="raise")


class Trial(Base):
    """One episode: asked at a point (pending), then told a reward (complete) or failed."""

    __tablename__ = "trials"
    __table_args__ = (
        Index("ix_trials_study_state", "study_id", "state"),
        Index("ux_trials_study_number", "study_id", "number", unique=True),
    )

    id: Mapped[int] = mapped_column(Integer, primary_key=True)
    study_id: Mapped[int] = mapped_column(
        ForeignKey("studies.id", ondelete="CASCADE"), nullable=False, index=True
    )
    # The trial's place in its study: 0, 1, 2 … (set on insert; `id` is unique over the server).
    number: Mapped[int | None] = mapped_column(Integer, nullable=True)
    state: Mapped[str] = mapped_column(String(16), nullable=False)
    params: Mapped[dict[str, float]] = mapped_column(JSON, nullable=False)
    reward: Mapped[float | None] = mapped_column(Float, nullable=True)
    info: Mapped[dict[str, Any] | None] = mapped_column(JSON, nullable=True)
    mean: Mapped[float | None] = mapped_column(Float, nullable=True)
    std: Mapped[float | None] = mapped_column(Float, nullable=True)
    merit: Mapped[float | None] = mapped_column(Float, nullable=True)
    confidence_share: Mapped[float | None] = mapped_column(Float, nullable=True)
    shift: Mapped[float | None] = mapped_column(Float, nullable=True)
    initial: Mapped[bool] = mapped_column(Boolean, nullable=False, default=False)
    worker: Mapped[str | None] = mapped_column(String(200), nullable=True)
    reason: Mapped[str | None] = mapped_column(String(2000), nullable=True)
    # A failed trial whose point was released for another try: the model does not see it.
    released: Mapped[bool] = mapped_column(
        Boolean, nullable=False, default=False, server_default=false()
    )
    asked_at: Mapped[datetime] = mapped_column(DateTime(), nullable=False)
    told_at: Mapped[datetime | None] = mapped_column(DateTime(), nullable=True)
    lease_expires_at: Mapped[datetime | None] = mapped_column(DateTime(), nullable=True)

    study: Mapped[Study] = relationship(back_populates="trials", lazy="raise")

    def public_state(self, now: datetime) -> str:
        """Gives the state a client sees: a pending trial past its lease is `expired`."""
        if (
            self.state == PENDING
            and self.lease_expires_at is not None
            and self.lease_expires_at <= now
        ):
            return EXPIRED
        return self.state
