"""Paired comparisons of two evaluated agents on the same episodes: the report's section on
what improving on the cloned agent bought and ``sb3-davnav compare`` use this one function,
so that both print the same statistics."""

from __future__ import annotations

from typing import NamedTuple

import numpy as np

from sb3_davnav.common.statistics import paired_difference_interval
from sb3_davnav.evaluation.evaluate import EvaluationResult

__all__ = ["METRIC_NAMES", "PairedDifference", "paired_difference"]

METRIC_NAMES = {"success": "SR", "spl": "SPL", "sna": "SNA", "dspl": "DSPL", "dsna": "DSNA"}


class PairedDifference(NamedTuple):
    """mean(a) - mean(b) of a metric on the episodes both played.

    :param mean: the mean over seeds of each seed's mean difference (a fraction)
    :param interval: its paired 95 % interval (seeds and episodes resampled together)
    :param pairs: how many (seed, episode) pairs it is made of
    """

    mean: float
    interval: tuple[float, float]
    pairs: int


def _by_seed(result: EvaluationResult, key: str) -> dict[int, dict[int, float]]:
    groups = result.seed_records or {0: result.records}
    return {seed: {int(r["episode_id"]): float(r[key]) for r in recs} for seed, recs in groups.items()}


def paired_difference(a: EvaluationResult, b: EvaluationResult, key: str) -> PairedDifference | None:
    """mean(a) - mean(b) of ``key`` on the (seed, episode) pairs both played, with its paired
    interval; None when they share none. Seeds pair with the same seed; a result of one
    evaluation without seeds (``seed_records`` empty: an agent evaluated once) pairs with
    every seed of the other, episode by episode.

    :param a: the result judged (its records need ``episode_id`` and ``key``)
    :param b: the result it is judged against, on the same condition
    :param key: the metric (``success``, ``spl``, ``dspl``...)
    """
    first, second = _by_seed(a, key), _by_seed(b, key)
    if not a.seed_records and b.seed_records:
        first = {seed: first[0] for seed in second}
    elif not b.seed_records and a.seed_records:
        second = {seed: second[0] for seed in first}
    xs, ys = [], []
    for seed in sorted(set(first) & set(second)):
        episodes = sorted(set(first[seed]) & set(second[seed]))
        if episodes:
            xs.append([first[seed][e] for e in episodes])
            ys.append([second[seed][e] for e in episodes])
    if not xs:
        return None
    mean = float(np.mean([np.mean(x) - np.mean(y) for x, y in zip(xs, ys)]))
    return PairedDifference(mean, paired_difference_interval(xs, ys), sum(len(x) for x in xs))
