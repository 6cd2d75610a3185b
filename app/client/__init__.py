"""The Python client of Merit's REST API: the one the worker, the dashboard, the benchmarks and
scripts use (`pip install merit` gives it without the server). It imports nothing of the
server: it reaches it over HTTP only.

Its methods give the decoded JSON; `app.client.models` (pydantic, imported only by who uses
it, so the client alone stays light) types it where a program keeps it
(`Trial.model_validate(answer)`). `tasks` holds what the robot tasks tell the dashboard through
a study's metadata, as data.
"""

from app.client._client import MeritAPIError, MeritClient, ServerUnreachableError

__all__ = ["MeritAPIError", "MeritClient", "ServerUnreachableError"]
