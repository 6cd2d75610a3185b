"""Merit inside the tools people already run: an Optuna sampler (`app.integrations.optuna`)
and a Ray Tune searcher (`app.integrations.ray`), each an optional extra."""
