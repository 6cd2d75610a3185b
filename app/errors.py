"""The service's domain errors; each becomes a JSON answer `{"detail": message}`."""

from __future__ import annotations


class MeritError(Exception):
    """A request that cannot be served, with a message saying what to do instead."""

    status_code = 400

    def __init__(self, message: str) -> None:
        super().__init__(message)
        self.message = message


class NotFoundError(MeritError):
    """An unknown study or trial (404)."""

    status_code = 404


class ConflictError(MeritError):
    """A request that contradicts stored data: a taken name, a second tell (409)."""

    status_code = 409


class InvalidError(MeritError):
    """Input that is well-formed JSON but not acceptable: NaN, out of bounds, bad settings (422)."""

    status_code = 422
