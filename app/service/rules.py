"""The domain rules of the HTTP contract that are not queries: points inside their bounds, the
lease, the settings a new study stores, and what a tell may change."""

from __future__ import annotations

import math
from datetime import datetime
from typing import Any

from app.errors import ConflictError, InvalidError
from app.model_cache import build_optimizer
from app.models import COMPLETE, FAILED, Study, Trial
from app.schemas import StudyCreate
from app.service import store
from app.service.store import LEASE_SETTING
from app.settings import MAX_LEASE_SECONDS


def point_vector(study: Study, point: dict[str, Any], what: str = "the point") -> list[float]:
    """Gives the point as the optimizer's coordinates in parameter order (a choice's index into
    its choices); InvalidError says what is wrong."""
    parameters = store.parameters(study)
    names = [p.name for p in parameters]
    unknown = sorted(set(point) - set(names))
    if unknown:
        raise InvalidError(
            f"{what} names unknown parameters {', '.join(unknown)}; study {study.name!r} has "
            f"{', '.join(names)}"
        )
    missing = [n for n in names if n not in point]
    if missing:
        raise InvalidError(f"{what} lacks parameters {', '.join(missing)}; give a value for each")
    try:
        return [p.coordinate(point[p.name], what) for p in parameters]
    except ValueError as error:
        raise InvalidError(str(error)) from None


def lease_seconds(settings: dict[str, Any], default: float) -> float:
    """Gives the study's lease length: its own setting, else the server's."""
    return float(settings.get(LEASE_SETTING, default))


def check_new_study(body: StudyCreate) -> None:
    """Raises InvalidError unless the optimizer accepts the settings and initial points."""
    lease = body.settings.get(LEASE_SETTING)
    if lease is not None and (
        isinstance(lease, bool)
        or not isinstance(lease, int | float)
        or not math.isfinite(lease)
        or not 0 < lease <= MAX_LEASE_SECONDS
    ):
        raise InvalidError(
            f"settings.{LEASE_SETTING} must be a number of seconds above 0 and at most "
            f"{MAX_LEASE_SECONDS:g} (about 3 years), got {lease!r}"
        )
    probe = store.study_row(body)
    probe.id = 0
    for index, point in enumerate(body.initial_points or []):
        point_vector(probe, point, f"initial_points[{index}]")
    try:
        build_optimizer(store.view(probe))
    except ValueError as error:
        raise InvalidError(f"the optimizer rejects these settings: {error}") from error


def resolved_settings(settings: dict[str, Any]) -> tuple[dict[str, Any], int]:
    """Gives the settings a new study stores, every optimizer key filled in from today's
    defaults and its preset (the server's lease as given), and the defaults' version."""
    from app.optimizer import SETTINGS_VERSION, Settings

    full = Settings.from_dict(store.optimizer_settings(settings)).to_dict()
    if LEASE_SETTING in settings:
        full[LEASE_SETTING] = settings[LEASE_SETTING]
    return full, SETTINGS_VERSION


def apply_tell(
    trial: Trial, name: str, reward: float, info: dict[str, Any] | None, now: datetime
) -> bool:
    """Tells the (locked) trial its reward; False when it holds that tell already (a retried
    tell). ConflictError, changing nothing, when it was told another or it failed."""
    if trial.state == COMPLETE:
        if trial.reward == reward and (trial.info or {}) == (info or {}):
            return False
        raise ConflictError(
            f"trial {trial.id} of study {name!r} was already told reward {trial.reward}"
            f"{'' if trial.reward != reward else ' with other info'}; a trial is told "
            "once: ask for a new trial to run it again"
        )
    if trial.state == FAILED:
        raise ConflictError(
            f"trial {trial.id} of study {name!r} was marked failed"
            f"{f' ({trial.reason})' if trial.reason else ''}; store the result as a new "
            f"trial with POST /v1/studies/{name}/trials"
        )
    trial.state, trial.reward, trial.info, trial.told_at = COMPLETE, reward, info, now
    return True
