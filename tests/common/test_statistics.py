"""The confidence intervals (sb3_davnav.common.statistics) on hand-made data with known answers."""

from __future__ import annotations

import numpy as np
import pytest

from sb3_davnav.common.statistics import (
    bootstrap_interval,
    difference_interval,
    format_interval,
    metric_interval,
    paired_difference_interval,
    seed_bootstrap_interval,
    wilson_interval,
)


@pytest.mark.parametrize(
    "successes, trials, low, high",
    [
        # The Wilson score interval at 95 %: 0/10, 5/10, 10/10 as textbooks tabulate them, and
        # Newcombe's examples (Statistics in Medicine 17, 1998, table I, method 3).
        (0, 10, 0.0, 0.2775),
        (5, 10, 0.2366, 0.7634),
        (10, 10, 0.7225, 1.0),
        (81, 263, 0.2553, 0.3662),
        (15, 148, 0.0624, 0.1605),
        (0, 20, 0.0, 0.1611),
        (1, 29, 0.0061, 0.1718),
    ],
)
def test_wilson_interval_has_the_textbook_values(successes, trials, low, high):
    found = wilson_interval(successes, trials)
    assert found == pytest.approx((low, high), abs=1e-4)


def test_wilson_interval_narrows_with_more_episodes_and_has_none_without():
    assert np.diff(wilson_interval(50, 100)) < np.diff(wilson_interval(5, 10))
    assert all(np.isnan(wilson_interval(0, 0)))


def test_a_bootstrap_of_constant_values_has_zero_width():
    assert bootstrap_interval([0.4] * 30) == (0.4, 0.4)
    assert seed_bootstrap_interval([[0.4] * 30, [0.4] * 10]) == pytest.approx((0.4, 0.4))


def test_the_bootstraps_are_deterministic_under_a_seed_and_hold_the_mean():
    values = np.random.default_rng(5).random(80)
    first, again = bootstrap_interval(values), bootstrap_interval(values)
    assert first == again and first[0] < values.mean() < first[1]
    assert bootstrap_interval(values, seed=1) != first
    groups = [values[:40], values[40:] + 0.2]
    assert seed_bootstrap_interval(groups) == seed_bootstrap_interval(groups)
    # One seed: the two-stage bootstrap is the bootstrap over that seed's episodes.
    assert seed_bootstrap_interval([values]) == pytest.approx(first)


def test_the_interval_over_seeds_holds_the_spread_between_seeds():
    # Within each seed no spread at all; between seeds 0.2 against 0.8: the interval spans them.
    low, high = seed_bootstrap_interval([[0.2] * 50, [0.8] * 50, [0.5] * 50])
    assert low == pytest.approx(0.2) and high == pytest.approx(0.8)
    assert low < 0.5 < high


def test_metric_interval_picks_wilson_for_one_seeds_sr_and_the_bootstrap_otherwise():
    assert metric_interval("success", [[1] * 5 + [0] * 5]) == pytest.approx((0.2366, 0.7634), abs=1e-4)
    assert metric_interval("spl", [[0.5] * 10]) == (0.5, 0.5)
    assert metric_interval("success", [[1] * 5, [0] * 5]) == pytest.approx((0.0, 1.0))
    assert all(np.isnan(metric_interval("spl", [[]])))


def test_format_interval_reads_as_percent():
    assert format_interval(0.74, (0.619, 0.84)) == "74.0 [61.9, 84.0]"
    assert format_interval(0.74) == "74.0"
    assert format_interval(float("nan"), (0.1, 0.2)) == "-"


def test_the_interval_of_a_difference():
    # Constant samples: the difference has no width; two clearly apart: the interval excludes 0.
    assert difference_interval([[0.9] * 20], [[0.4] * 20]) == pytest.approx((0.5, 0.5))
    low, high = difference_interval([[1] * 36 + [0] * 4] * 3, [[1] * 8 + [0] * 32] * 3)
    assert 0.5 < low < 0.7 < high < 0.9
    assert difference_interval([[1, 0]], [[0, 1]]) == difference_interval([[1, 0]], [[0, 1]])


def test_a_paired_difference_cancels_what_the_episodes_share():
    # Episode difficulty varies a lot, but b is a everywhere plus 0.1: the paired interval is
    # exactly 0.1 wide at nothing, the unpaired one wide.
    rng = np.random.default_rng(0)
    a = [list(rng.uniform(0, 0.8, 50)) for _ in range(3)]
    b = [[x + 0.1 for x in seed] for seed in a]
    assert paired_difference_interval(b, a) == pytest.approx((0.1, 0.1))
    low, high = difference_interval(b, a)
    assert low < 0.05 and high > 0.15
    with pytest.raises(ValueError, match="same seeds and episodes"):
        paired_difference_interval([[1, 0]], [[1, 0, 1]])
