"""What every layer uses, as Stable-Baselines3's ``common``: errors, validation, files
(atomic writes), caching (the bounded LRU), threads, progress, and a synthetic env for
tests and benchmarks."""
