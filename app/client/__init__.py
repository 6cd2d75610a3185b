"""The Python client of Merit's REST API: the one the worker, the dashboard, the benchmarks and
scripts use (`pip install merit` gives it without the server). It imports nothing of the
server: it reaches it over HTTP only.

Its methods give the decoded JSON; the models (`Trial`, `Study`, …) type it where a program
keeps it (`Trial.model_validate(answer)`). `tasks` holds what the robot tasks tell the
dashboard through a study's metadata, as data.
"""

from app.client._client import MeritAPIError, MeritClient, ServerUnreachableError
from app.client._models import (
    Counts,
    Model,
    Parameter,
    Prediction,
    Recommendation,
    Study,
    Trial,
    Value,
)

__all__ = [
    "Counts",
    "MeritAPIError",
    "MeritClient",
    "Model",
    "Parameter",
    "Prediction",
    "Recommendation",
    "ServerUnreachableError",
    "Study",
    "Trial",
    "Value",
]
