"""Training runs: the run's config (`config`), the recipes (`recipes`), cloning the oracle in
DAgger rounds (`dagger`), running and resuming a run (`run`), Optuna sweeps (`tune`).
"""
