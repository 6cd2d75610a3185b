"""A Tune run of the PD task's episodes with MeritSearch, as a script the Ray tests start in a
child process (so it can be interrupted for real): ``python -m tests.integrations._tune_pd
STORAGE start|restore TRIALS [INTERRUPT_AFTER]``. With INTERRUPT_AFTER the driver sends
itself SIGINT once that many trials have completed, as a user's Ctrl-C would. Prints one JSON
line: the completed trials' configs and rewards."""

from __future__ import annotations

import json
import os
import signal
import sys

import numpy as np


def trainable(config: dict) -> None:
    from ray import tune

    from sim_worker.tasks import get_task

    episode = get_task("pd").run_episode(config, np.random.default_rng(0))
    tune.report({"reward": episode.reward})


def main(storage: str, mode: str, trials: int, interrupt_after: int | None = None) -> None:
    # A process started in the background inherits SIGINT ignored; Tune's graceful stop on
    # SIGINT (save the searcher and the trials, then exit) is what the test interrupts with.
    signal.signal(signal.SIGINT, signal.default_int_handler)
    import ray
    from ray import tune

    from app.integrations.ray import MeritSearch
    from sim_worker.tasks import get_task

    ray.init(num_cpus=2, include_dashboard=False, log_to_driver=False)
    run = tune.with_resources(trainable, {"cpu": 1})

    # The callback is saved with the run and comes back on restore: it interrupts only while
    # its flag file is there, and removes it when it fires.
    flag = os.path.join(storage, "interrupt-after")
    if interrupt_after is not None:
        with open(flag, "w") as f:
            f.write(str(interrupt_after))

    class Interrupt(tune.Callback):
        def __init__(self, flag: str) -> None:
            self.flag = flag
            self.completed = 0

        def on_trial_complete(self, iteration: int, trials: list, trial: object, **info: object):
            self.completed += 1
            if os.path.exists(self.flag):
                with open(self.flag) as f:
                    after = int(f.read())
                if self.completed >= after:
                    os.remove(self.flag)
                    os.kill(os.getpid(), signal.SIGINT)

    path = os.path.join(storage, "pd")
    if mode == "start":
        space = {p["name"]: tune.uniform(p["low"], p["high"]) for p in get_task("pd").parameters}
        tuner = tune.Tuner(
            run,
            param_space=space,
            tune_config=tune.TuneConfig(
                search_alg=MeritSearch(seed=0),
                metric="reward",
                mode="max",
                num_samples=trials,
                max_concurrent_trials=2,
                reuse_actors=True,
            ),
            run_config=tune.RunConfig(
                storage_path=storage, name="pd", verbose=0, callbacks=[Interrupt(flag)]
            ),
        )
    else:
        tuner = tune.Tuner.restore(path, run, resume_unfinished=True, resume_errored=True)
    results = tuner.fit()
    done = [
        {"config": r.config, "reward": r.metrics["reward"]}
        for r in results
        if r.metrics and "reward" in r.metrics
    ]
    print(json.dumps({"trials": len(results), "done": done}), flush=True)
    ray.shutdown()


if __name__ == "__main__":
    main(sys.argv[1], sys.argv[2], int(sys.argv[3]), *(int(a) for a in sys.argv[4:5]))
