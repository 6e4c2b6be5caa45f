"""95 % confidence intervals of the navigation metrics.

* :func:`wilson_interval`: a success rate (SR, a proportion) over episodes, the Wilson score
  interval (it stays inside [0, 1] and is not empty at 0/n or n/n, unlike the normal one).
* :func:`bootstrap_interval`: the mean of a per-episode metric (SPL, SNA, DSPL, DSNA), the
  percentile bootstrap of :func:`scipy.stats.bootstrap`, seeded.
* :func:`seed_bootstrap_interval`: the mean over seeds of a per-episode metric when a run has
  several seeds (the benchmark): a two-stage bootstrap, seeds resampled, then each drawn
  seed's episodes resampled, so both the seed-to-seed and the episode-to-episode spread are
  in it. With one seed it is the bootstrap over that seed's episodes.
* :func:`metric_interval`: the interval the tables print for a metric (Wilson for SR over one
  seed's episodes, a bootstrap otherwise).

rliable (the field's library) was not used: it needs ``arch`` (with statsmodels), seaborn and
absl-py, and its stratified bootstrap resamples runs within tasks, not episodes within seeds.
All intervals are fractions (0-1) like the metrics; ``(nan, nan)`` without episodes.
"""

from __future__ import annotations

import math
from collections.abc import Sequence

import numpy as np

__all__ = [
    "CONFIDENCE",
    "RESAMPLES",
    "wilson_interval",
    "bootstrap_interval",
    "seed_bootstrap_interval",
    "seed_bootstrap_means",
    "difference_interval",
    "paired_difference_interval",
    "metric_interval",
    "format_interval",
]

CONFIDENCE = 0.95
RESAMPLES = 2000
_NAN = (float("nan"), float("nan"))


def _z(confidence: float) -> float:
    from scipy.stats import norm

    return float(norm.ppf(0.5 + confidence / 2))


def wilson_interval(successes: float, trials: int, confidence: float = CONFIDENCE) -> tuple[float, float]:
    """The Wilson score interval of ``successes`` out of ``trials`` (e.g. 0/10: [0, 0.278])."""
    if trials <= 0:
        return _NAN
    z = _z(confidence)
    p = successes / trials
    centre = (p + z * z / (2 * trials)) / (1 + z * z / trials)
    half = z / (1 + z * z / trials) * math.sqrt(p * (1 - p) / trials + z * z / (4 * trials * trials))
    low = 0.0 if successes <= 0 else max(0.0, centre - half)
    high = 1.0 if successes >= trials else min(1.0, centre + half)
    return low, high


def bootstrap_interval(
    values: Sequence[float], confidence: float = CONFIDENCE, resamples: int = RESAMPLES, seed: int = 0
) -> tuple[float, float]:
    """The percentile-bootstrap interval of the mean of ``values`` (seeded: the same values
    give the same interval). Constant values give a zero-width interval at that value."""
    data = np.asarray(values, dtype=float)
    if data.size == 0:
        return _NAN
    if data.size == 1 or np.ptp(data) == 0:
        return float(data[0]), float(data[0])
    from scipy.stats import bootstrap

    result = bootstrap(
        (data,), np.mean, confidence_level=confidence, n_resamples=resamples, method="percentile",
        rng=np.random.default_rng(seed), vectorized=True,
    )
    return float(result.confidence_interval.low), float(result.confidence_interval.high)


def seed_bootstrap_means(
    per_seed: Sequence[Sequence[float]], resamples: int = RESAMPLES, seed: int = 0
) -> np.ndarray:
    """``resamples`` bootstrap draws of the mean over seeds of the per-seed means: seeds drawn
    with replacement (when there are several), then each drawn seed's episodes."""
    groups = [np.asarray(g, dtype=float) for g in per_seed if len(g)]
    if not groups:
        return np.full(resamples, np.nan)
    rng = np.random.default_rng(seed)
    k = len(groups)
    picks = rng.integers(k, size=(resamples, k)) if k > 1 else np.zeros((resamples, 1), dtype=int)
    # The mean of each seed's episodes, resampled, for every (draw, seed) pair.
    means = np.empty((resamples, k))
    for index, group in enumerate(groups):
        draws = rng.integers(group.size, size=(resamples, group.size))
        means[:, index] = group[draws].mean(axis=1)
    return np.take_along_axis(means, picks, axis=1).mean(axis=1)


def seed_bootstrap_interval(
    per_seed: Sequence[Sequence[float]], confidence: float = CONFIDENCE, resamples: int = RESAMPLES, seed: int = 0
) -> tuple[float, float]:
    """The interval of the mean over seeds (see :func:`seed_bootstrap_means`)."""
    return _percentile_interval(seed_bootstrap_means(per_seed, resamples, seed), confidence)


def _percentile_interval(draws: np.ndarray, confidence: float) -> tuple[float, float]:
    """The central ``confidence`` share of bootstrap ``draws``; ``(nan, nan)`` when a draw is not finite."""
    if not np.isfinite(draws).all():
        return _NAN
    tail = 100 * (1 - confidence) / 2
    low, high = np.percentile(draws, [tail, 100 - tail])
    return float(low), float(high)


def metric_interval(
    key: str, per_seed: Sequence[Sequence[float]], confidence: float = CONFIDENCE
) -> tuple[float, float]:
    """The interval of metric ``key`` (``success``, ``spl``...) from per-seed per-episode
    values: Wilson for SR with one seed, the bootstrap over episodes for a path metric with
    one seed, the two-stage bootstrap over seeds and episodes with several."""
    groups = [list(g) for g in per_seed if len(g)]
    if not groups:
        return _NAN
    if len(groups) == 1:
        values = groups[0]
        if key == "success":
            return wilson_interval(float(np.sum(values)), len(values), confidence)
        return bootstrap_interval(values, confidence)
    return seed_bootstrap_interval(groups, confidence)


def format_interval(value: float, interval: tuple[float, float] | None = None) -> str:
    """``74.0 [61.9, 84.0]``: a fraction and its interval in percent (``-`` when unknown)."""
    if not np.isfinite(value):
        return "-"
    text = f"{100.0 * value:.1f}"
    if interval is not None and all(np.isfinite(interval)):
        text += f" [{100.0 * interval[0]:.1f}, {100.0 * interval[1]:.1f}]"
    return text


def difference_interval(
    a_per_seed: Sequence[Sequence[float]],
    b_per_seed: Sequence[Sequence[float]],
    confidence: float = CONFIDENCE,
    resamples: int = RESAMPLES,
    seed: int = 0,
) -> tuple[float, float]:
    """The interval of mean(a) - mean(b), each a mean over seeds of per-episode values,
    bootstrapped apart (two samples: a heard and an unheard split, say)."""
    a = seed_bootstrap_means(a_per_seed, resamples, seed)
    b = seed_bootstrap_means(b_per_seed, resamples, seed + 1)
    return _percentile_interval(a - b, confidence)


def paired_difference_interval(
    a_per_seed: Sequence[Sequence[float]],
    b_per_seed: Sequence[Sequence[float]],
    confidence: float = CONFIDENCE,
    resamples: int = RESAMPLES,
    seed: int = 0,
) -> tuple[float, float]:
    """The interval of mean(a) - mean(b) where ``a`` and ``b`` are the same episodes of the
    same seeds (a model and its fine-tuned self, say: group k of each is seed k, episode i
    of each the same episode): the two-stage bootstrap of the per-episode differences, so
    that what the episodes share (an easy one is easy for both) cancels."""
    if len(a_per_seed) != len(b_per_seed) or any(len(x) != len(y) for x, y in zip(a_per_seed, b_per_seed)):
        raise ValueError("paired_difference_interval needs the same seeds and episodes on both sides")
    differences = [np.asarray(x, dtype=float) - np.asarray(y, dtype=float) for x, y in zip(a_per_seed, b_per_seed)]
    return seed_bootstrap_interval(differences, confidence, resamples, seed)
