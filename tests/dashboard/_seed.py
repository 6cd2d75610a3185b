"""Seed a real server with a grasp study: the worker's demonstrations plus a few mode-search asks.

Rewards come from a smooth synthetic function of the pose (no MuJoCo episode, to keep the tests
fast): best at a grasp on the blade's edge, as the paper found (Sec. III-C).
"""

from __future__ import annotations

from typing import Any

import numpy as np

from app.client import MeritClient
from sim_worker.tasks import get_task

# A grasp at the blade's edge (object frame: m and rad) and how fast the reward falls off.
GOOD_GRASP = np.array([0.075, 0.0, 0.0, 0.0, 0.0, 0.0])
FALL_OFF = np.array([0.05, 0.03, 0.06, 1.2, 0.6, 1.0])
STUDY = "grasp"


def synthetic_reward(params: dict[str, float], names: list[str], rng: np.random.Generator) -> float:
    """Give a reward in [0, 1]: a Gaussian bump at GOOD_GRASP plus a little noise."""
    x = np.array([params[n] for n in names])
    bump = float(np.exp(-0.5 * np.sum(((x - GOOD_GRASP) / FALL_OFF) ** 2)))
    return float(np.clip(0.05 + 0.9 * bump + rng.uniform(-0.05, 0.05), 0.0, 1.0))


def seed_grasp_study(client: MeritClient, asks: int, rng: np.random.Generator) -> int:
    """Create the grasp study, tell its demonstrations and ``asks`` chosen trials; give how many."""
    task = get_task("grasp")
    names = [p["name"] for p in task.parameters]
    # Fixed widths: a marginal-likelihood fit would make each ask slower without changing the page.
    settings = {**task.settings, "widths": 0.3}
    client.create_study(STUDY, task.parameters, settings=settings, metadata=task.metadata)
    demonstrations = task.initial_points(rng)
    for params in demonstrations:
        client.add_trial(STUDY, params, synthetic_reward(params, names, rng))
    for _ in range(asks):
        tell_one(client, rng)
    return len(demonstrations) + asks


def tell_one(client: MeritClient, rng: np.random.Generator) -> None:
    """Ask the server for a grasp and tell it the synthetic reward."""
    names = [p["name"] for p in get_task("grasp").parameters]
    answer = client.ask(STUDY, worker="test")
    client.tell(STUDY, answer["trial_id"], synthetic_reward(answer["params"], names, rng))


def store_told_trials(db_url: str, study: str, rows: list[tuple[dict[str, Any], float]]) -> None:
    """Store complete trials (params, reward) in the study at once, in one transaction of the
    server's own store: thousands in a second, where as many `POST …/trials` take minutes on
    a loaded machine (each its own commit). Numbered in order after the study's last trial."""
    from app.db import Database
    from app.models import COMPLETE, Trial
    from app.service import rules, store

    database = Database(db_url)
    try:
        with database.session(write=True) as session:
            record = store.study_by_name(session, study, lock=True)
            specs = store.parameters(record)
            number = store.next_number(session, record.id)
            now = store.utc_now()
            for offset, (params, reward) in enumerate(rows):
                x = rules.point_vector(record, params, "params")
                session.add(
                    Trial(
                        study_id=record.id,
                        number=number + offset,
                        state=COMPLETE,
                        params=store.point_values(specs, x),
                        reward=reward,
                        initial=False,
                        asked_at=now,
                        told_at=now,
                    )
                )
    finally:
        database.engine.dispose()
