"""What every layer uses, as Stable-Baselines3's ``common``: errors, validation, files
(atomic writes, bounded reads), caching (the bounded LRU), threads, progress, statistics
(the metrics' confidence intervals), and a synthetic env for tests and benchmarks."""
