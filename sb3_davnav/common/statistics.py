"""95 % confidence intervals of the navigation metrics.

* :func:`wilson_interval`: a success rate (SR, a proportion) over episodes, the Wilson score
  interval (it stays inside [0, 1] and is not empty at 0/n or n/n, unlike the normal one).
* :func:`bootstrap_interval`: the mean of a per-episode metric (SPL, SNA, DSPL, DSNA), the
  percentile bootstrap of :func:`scipy.stats.bootstrap`, seeded.
* :func:`seed_bootstrap_interval`: the mean over seeds of a per-episode metric when a run has
  several seeds (the benchmark): a two-stage bootstrap, seeds resampled, then each drawn
  seed's episodes resampled, so both the seed-to-seed and the episode-to-episode spread are
  in it. With one seed it is the bootstrap over that seed's episodes.
* :func:`paired_difference`: the verdicts' statistic, the difference of two agents on the same
  episodes over sound-class folds (:class:`FoldTable`, one per fold) with a bootstrap that
  resamples folds, then scenes, then episodes within a scene (one episode draw shared by both
  agents and every seed of a fold), and the seeds; an interval that holds 0 is "cannot tell
  apart". With ``b`` left out it is the interval of one agent's mean by the same draws.
* :func:`correlation`: Pearson's r of paired figures (validation against test).
* :func:`metric_interval`: the interval the tables print for a metric (Wilson for SR over one
  seed's episodes, a bootstrap otherwise).

rliable (the field's library) was not used: it needs ``arch`` (with statsmodels), seaborn and
absl-py, and its stratified bootstrap resamples runs within tasks, not episodes within seeds.
All intervals are fractions (0-1) like the metrics; ``(nan, nan)`` without episodes.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass
from typing import NamedTuple

import numpy as np

__all__ = [
    "CONFIDENCE",
    "RESAMPLES",
    "Difference",
    "FoldTable",
    "bootstrap_interval",
    "correlation",
    "difference_interval",
    "format_interval",
    "hierarchical_draws",
    "metric_interval",
    "paired_difference",
    "paired_difference_interval",
    "seed_bootstrap_interval",
    "seed_bootstrap_means",
    "wilson_interval",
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


# ---------------------------------------------------------------------------- folds, scenes, episodes
@dataclass(frozen=True)
class FoldTable:
    """One fold's per-episode values of a metric, for :func:`paired_difference`.

    :param a: the values of the side judged, ``(seeds, episodes)``: row k is one training
        seed, column i one episode
    :param scenes: the scene of each episode, ``(episodes,)`` (any hashable labels)
    :param b: the side it is judged against on the same episodes (the same columns), ``(seeds,
        episodes)``, its seeds its own; None: the interval of ``a``'s mean alone
    :param paired_seeds: whether ``a``'s seed k and ``b``'s seed k are one training (a
        fine-tuned policy and its start): then they are resampled together
    """

    a: np.ndarray
    scenes: np.ndarray
    b: np.ndarray | None = None
    paired_seeds: bool = False

    def __post_init__(self) -> None:
        a = np.atleast_2d(np.asarray(self.a, dtype=float))
        scenes = np.asarray(self.scenes)
        object.__setattr__(self, "a", a)
        object.__setattr__(self, "scenes", scenes)
        if a.shape[1] == 0 or scenes.shape != (a.shape[1],):
            raise ValueError(f"a fold needs episodes and one scene per episode, got values {a.shape} and scenes "
                             f"{scenes.shape}")
        if self.b is not None:
            b = np.atleast_2d(np.asarray(self.b, dtype=float))
            if b.shape[1] != a.shape[1]:
                raise ValueError(f"both sides of a fold must hold the same episodes, got {a.shape[1]} and "
                                 f"{b.shape[1]}")
            if self.paired_seeds and b.shape[0] != a.shape[0]:
                raise ValueError(f"paired_seeds needs as many seeds on both sides, got {a.shape[0]} and {b.shape[0]}")
            object.__setattr__(self, "b", b)

    @property
    def estimate(self) -> float:
        """The fold's figure: the mean over seeds of each seed's mean over the episodes (minus
        ``b``'s)."""
        value = float(self.a.mean())
        return value - float(self.b.mean()) if self.b is not None else value

    def draws(self, resamples: int, rng: np.random.Generator) -> np.ndarray:
        """``resamples`` bootstrap draws of :attr:`estimate`: the scenes drawn with
        replacement, then as many episodes within each drawn scene as it has, one draw shared
        by every seed and both sides; then the seeds drawn with replacement."""
        labels, index = np.unique(self.scenes, return_inverse=True)
        count = len(labels)
        scene_draws = rng.multinomial(count, np.full(count, 1.0 / count), size=resamples)  # (R, scenes)
        weights = np.zeros((resamples, self.scenes.size))
        for scene in range(count):
            members = np.flatnonzero(index == scene)
            weights[:, members] = rng.multinomial(scene_draws[:, scene] * members.size,
                                                  np.full(members.size, 1.0 / members.size))
        weights /= weights.sum(axis=1, keepdims=True)

        def side(values: np.ndarray, picks: np.ndarray | None) -> tuple[np.ndarray, np.ndarray]:
            means = weights @ values.T  # (R, seeds): each seed's mean on the drawn episodes
            k = values.shape[0]
            if picks is None:
                picks = rng.integers(k, size=(resamples, k)) if k > 1 else np.zeros((resamples, 1), dtype=int)
            return np.take_along_axis(means, picks, axis=1).mean(axis=1), picks

        mean_a, picks = side(self.a, None)
        if self.b is None:
            return mean_a
        mean_b, _ = side(self.b, picks if self.paired_seeds else None)
        return mean_a - mean_b


class Difference(NamedTuple):
    """What :func:`paired_difference` found.

    :param mean: the mean over folds of each fold's figure (a fraction, as the metrics)
    :param interval: its ``confidence`` interval (percentile bootstrap)
    :param folds: how many folds it is made of
    :param seeds: how many (fold, seed) units (of the side judged)
    :param scenes: how many (fold, scene) units
    :param episodes: how many (fold, episode) units each side played
    """

    mean: float
    interval: tuple[float, float]
    folds: int
    seeds: int
    scenes: int
    episodes: int

    @property
    def holds_zero(self) -> bool:
        """Whether the interval holds 0: the two sides cannot be told apart."""
        return bool(self.interval[0] <= 0.0 <= self.interval[1])

    @property
    def sign(self) -> int:
        """+1 when the whole interval lies above 0, -1 below, 0 when it holds 0 (or is unknown)."""
        low, high = self.interval
        return 1 if low > 0 else -1 if high < 0 else 0


def hierarchical_draws(folds: Sequence[FoldTable], resamples: int = RESAMPLES, seed: int = 0) -> np.ndarray:
    """``resamples`` bootstrap draws of the mean over ``folds`` of their figures: the folds
    drawn with replacement (each drawn fold with a draw of its own), then within a fold its
    scenes, the episodes within each scene and its seeds (:meth:`FoldTable.draws`)."""
    if not folds:
        return np.full(resamples, np.nan)
    rng = np.random.default_rng(seed)
    count = len(folds)
    if count == 1:
        return folds[0].draws(resamples, rng)
    picks = rng.integers(count, size=(resamples, count))
    total = np.zeros(resamples)
    for slot in range(count):
        for index, fold in enumerate(folds):
            chosen = picks[:, slot] == index
            if chosen.any():
                total[chosen] += fold.draws(int(chosen.sum()), rng)
    return total / count


def paired_difference(
    folds: Sequence[FoldTable], confidence: float = CONFIDENCE, resamples: int = RESAMPLES, seed: int = 0
) -> Difference:
    """The difference of two agents on the same episodes (each fold's ``a`` minus its ``b``;
    with ``b`` None, ``a``'s mean alone) and its interval from :func:`hierarchical_draws`:
    folds, then scenes, then episodes within a scene, one episode draw shared by both sides
    and every seed of a fold, and the seeds. What the tables' verdicts read: an interval that
    holds 0 means the two cannot be told apart (:attr:`Difference.holds_zero`).

    :param folds: one :class:`FoldTable` per fold (sound-class fold; a plan without folds has one)
    :param confidence: the interval's coverage (0.95)
    :param resamples: bootstrap replicates
    :param seed: the bootstrap's seed: the same tables give the same interval
    """
    if not folds:
        return Difference(float("nan"), _NAN, 0, 0, 0, 0)
    mean = float(np.mean([fold.estimate for fold in folds]))
    draws = hierarchical_draws(folds, resamples, seed)
    return Difference(
        mean,
        _percentile_interval(draws, confidence),
        len(folds),
        sum(fold.a.shape[0] for fold in folds),
        sum(len(np.unique(fold.scenes)) for fold in folds),
        sum(fold.a.shape[1] for fold in folds),
    )


def correlation(xs: Sequence[float], ys: Sequence[float]) -> tuple[float, int]:
    """Pearson's correlation of paired values and how many pairs it is over (NaN pairs
    left out); NaN with fewer than three pairs or a constant side."""
    x, y = np.asarray(xs, dtype=float), np.asarray(ys, dtype=float)
    keep = np.isfinite(x) & np.isfinite(y)
    x, y = x[keep], y[keep]
    if x.size < 3 or np.ptp(x) == 0 or np.ptp(y) == 0:
        return float("nan"), int(x.size)
    return float(np.corrcoef(x, y)[0, 1]), int(x.size)
