"""Paired comparisons of two evaluated agents on the same episodes: the report's verdicts
(which model beats which, what improving on the cloned agent bought, the sound folds) and
``sb3-davnav compare`` use this one function, so that all print the same statistics: the
results' episodes as :class:`~sb3_davnav.common.statistics.FoldTable` s and
:func:`sb3_davnav.common.statistics.paired_difference` over them (folds, then scenes, then
episodes within a scene, one episode draw shared by both agents and every seed)."""

from __future__ import annotations

from collections.abc import Mapping
from typing import Any, NamedTuple

import numpy as np

from sb3_davnav.common.statistics import FoldTable
from sb3_davnav.common.statistics import paired_difference as _difference
from sb3_davnav.evaluation.evaluate import EvaluationResult

__all__ = ["METRIC_NAMES", "PairedDifference", "fold_table", "over_folds", "paired_difference"]

METRIC_NAMES = {"success": "SR", "spl": "SPL", "sna": "SNA", "dspl": "DSPL", "dsna": "DSNA"}


class PairedDifference(NamedTuple):
    """mean(a) - mean(b) of a metric on the episodes both played.

    :param mean: the mean over folds of each fold's mean over seeds of the judged side's mean
        minus the other's (a fraction)
    :param interval: its paired 95 % interval (folds, scenes, episodes within a scene and seeds
        resampled; :func:`sb3_davnav.common.statistics.paired_difference`)
    :param pairs: how many (seed, episode) pairs of the judged side it is made of
    :param folds: its sound-class folds
    :param seeds: its (fold, seed) units of the judged side
    :param scenes: its (fold, scene) units
    :param episodes: its (fold, episode) units
    """

    mean: float
    interval: tuple[float, float]
    pairs: int
    folds: int = 1
    seeds: int = 1
    scenes: int = 0
    episodes: int = 0

    @property
    def sign(self) -> int:
        """+1 when the interval lies above 0, -1 below, 0 when it holds 0: cannot tell apart."""
        low, high = self.interval
        return 1 if low > 0 else -1 if high < 0 else 0


def _by_seed(result: EvaluationResult, key: str) -> dict[int, dict[int, float]]:
    groups = result.seed_records or {0: result.records}
    return {seed: {int(r["episode_id"]): float(r[key]) for r in recs} for seed, recs in groups.items()}


def fold_table(a: EvaluationResult, b: EvaluationResult | None, key: str) -> FoldTable | None:
    """The episodes both results played (every seed of each) as one fold's table of ``key``,
    each episode with its scene (``scene_index``); None when they share none. The seeds of the
    two are resampled together when they are the same seeds (a fine-tuned run and its start,
    DAgger and the cloning it is judged against: seed k of one grew from seed k of the other);
    a result without seeds (``seed_records`` empty: an agent evaluated once) is one seed.

    :param a: the result judged (its records need ``episode_id``, ``scene_index`` and ``key``)
    :param b: the result it is judged against, on the same condition and sound fold; None for
        ``a``'s mean alone
    :param key: the metric (``success``, ``spl``, ``dspl``...)
    """
    first = _by_seed(a, key)
    second = _by_seed(b, key) if b is not None else {}
    common = set.intersection(*(set(v) for v in [*first.values(), *second.values()]))
    if not common:
        return None
    episodes = sorted(common)
    scene_of = {int(r["episode_id"]): r.get("scene_index", int(r["episode_id"]))
                for r in [*a.records, *(b.records if b is not None else [])]}
    values_a = np.array([[first[s][e] for e in episodes] for s in sorted(first)])
    if b is None:
        return FoldTable(values_a, np.array([scene_of[e] for e in episodes]))
    values_b = np.array([[second[s][e] for e in episodes] for s in sorted(second)])
    paired = bool(a.seed_records and b.seed_records and sorted(first) == sorted(second))
    return FoldTable(values_a, np.array([scene_of[e] for e in episodes]), values_b, paired_seeds=paired)


def over_folds(pairs: Mapping[Any, tuple[EvaluationResult, EvaluationResult | None]], key: str,
               seed: int = 0) -> PairedDifference | None:
    """The paired difference of ``key`` over sound-class folds: ``pairs`` maps each fold to the
    two results of that fold (the second None: the first's mean alone); folds whose results
    share no episode are left out; None when none is left.

    :param pairs: fold -> (the result judged, the result it is judged against or None)
    :param key: the metric
    :param seed: the bootstrap's seed
    """
    tables = [t for fold in sorted(pairs, key=str) if (t := fold_table(*pairs[fold], key)) is not None]
    if not tables:
        return None
    found = _difference(tables, seed=seed)
    return PairedDifference(found.mean, found.interval, sum(t.a.size for t in tables), found.folds, found.seeds,
                            found.scenes, found.episodes)


def paired_difference(a: EvaluationResult, b: EvaluationResult, key: str) -> PairedDifference | None:
    """mean(a) - mean(b) of ``key`` on the episodes both played, with its paired interval
    (:func:`fold_table`: one fold, scenes, episodes within a scene and seeds resampled); None
    when they share none.

    :param a: the result judged (its records need ``episode_id``, ``scene_index`` and ``key``)
    :param b: the result it is judged against, on the same condition
    :param key: the metric (``success``, ``spl``, ``dspl``...)
    """
    return over_folds({0: (a, b)}, key)
