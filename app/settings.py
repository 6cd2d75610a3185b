"""The server's settings: one object built from flags or `MERIT_*` environment variables."""

from __future__ import annotations

from pydantic import Field, field_validator
from pydantic_settings import BaseSettings, SettingsConfigDict

DEFAULT_DB = "sqlite:///merit.db"
DEFAULT_LEASE_SECONDS = 900.0
# The longest lease, a server's or a study's (about 3 years): a lease ends at a date, and one of
# 1e12 seconds lay past the year 9999, which no date can hold (every ask failed).
MAX_LEASE_SECONDS = 1e8
# Model processes per server process: a study whose settings make each ask cost seconds holds
# one of them, and the other studies are served by the others.
DEFAULT_MODEL_PROCESSES = 2
# BLAS threads each optimizer computes on: its matrices are small, and on a busy server more
# threads mostly spin (a 200 × 200 Cholesky: 0.4 ms on one thread, 8-90 ms on two under load).
DEFAULT_BLAS_THREADS = 1
MAX_BLAS_THREADS = 64  # as app.optimizer's BlasThreads allows (not imported: it loads scipy)


class ServerSettings(BaseSettings):
    """Gives what one server process needs: where the data lives, who may call, lease length.

    Read from `MERIT_DB`, `MERIT_TOKEN`, `MERIT_LEASE_SECONDS` and the other fields' `MERIT_*`
    variables when not passed in, so that `uvicorn --workers N` can build the same app in every
    worker process from the environment.
    """

    model_config = SettingsConfigDict(env_prefix="MERIT_", extra="ignore")

    db: str = Field(default=DEFAULT_DB, description="SQLAlchemy database URL")
    token: str | None = Field(
        default=None, description="bearer token required on every endpoint but /v1/health"
    )
    lease_seconds: float = Field(
        default=DEFAULT_LEASE_SECONDS,
        gt=0,
        le=MAX_LEASE_SECONDS,
        allow_inf_nan=False,
        description="how long an asked trial stays pending without a heartbeat",
    )

    model_process: bool = Field(
        default=True,
        description=(
            "run the Gaussian-process work in a child process, so tells never wait for the GIL "
            "behind a mode search (off: in the request's thread, as tests do)"
        ),
    )

    model_processes: int = Field(
        default=DEFAULT_MODEL_PROCESSES,
        ge=1,
        le=64,
        description=(
            "model processes per server process: a study whose settings make each ask cost "
            "seconds holds one of them while the others serve the other studies"
        ),
    )

    blas_threads: int = Field(
        default=DEFAULT_BLAS_THREADS,
        ge=1,
        le=MAX_BLAS_THREADS,
        description=(
            "BLAS threads each study's optimizer computes on (its matrices are small: more "
            "threads mostly spin on a busy server)"
        ),
    )

    freeze_gc: bool = Field(
        default=True,
        description=(
            "move what start-up made out of the garbage collector's sight (gc.freeze), so a "
            "full collection under load pauses every thread for milliseconds, not tens of them "
            "(off in tests, where many apps come and go in one process)"
        ),
    )

    supervisor_pid: int | None = Field(
        default=None,
        description=(
            "the process id of `merit serve --workers N`, set by it for its worker processes, "
            "which stop once it is gone"
        ),
    )

    @field_validator("token")
    @classmethod
    def _empty_token_means_none(cls, value: str | None) -> str | None:
        # docker-compose passes MERIT_TOKEN="" when the user set none: that means "no auth".
        return value or None
