"""paired_difference: folds, then scenes, then episodes within a scene, on hand-made tables."""

import numpy as np
import pytest

from sb3_davnav.common.statistics import FoldTable, correlation, paired_difference

SCENES = np.repeat(np.arange(5), 20)  # 5 scenes x 20 episodes, as a fold's test set


def width(difference):
    return difference.interval[1] - difference.interval[0]


def test_a_known_constant_shift_is_recovered_exactly_when_the_seeds_are_one_training():
    rng = np.random.default_rng(1)
    b = rng.random((3, 100))
    found = paired_difference([FoldTable(b + 0.1, SCENES, b, paired_seeds=True)])
    assert found.mean == pytest.approx(0.1) and found.interval == pytest.approx((0.1, 0.1))
    assert found.sign == 1 and not found.holds_zero
    # Other trainings on each side: the shift is inside the interval, which now has a width.
    other = paired_difference([FoldTable(rng.random((3, 100)) + 0.1, SCENES, b)])
    assert other.interval[0] < 0.1 + 0.05 and other.interval[1] > 0.1 - 0.05 and width(other) > 0


def test_a_difference_all_in_one_scene_widens_the_interval_against_the_flat_bootstrap():
    rng = np.random.default_rng(2)
    b = (rng.random((1, 100)) < 0.5).astype(float)
    a = b.copy()
    a[0, :20] = 1.0  # a wins only in scene 0
    nested = paired_difference([FoldTable(a, SCENES, b)])
    flat = paired_difference([FoldTable(a, np.arange(100), b)])  # every episode its own scene
    assert nested.mean == flat.mean
    assert flat.interval[0] > 0  # the flat bootstrap would call it a win...
    assert nested.holds_zero and width(nested) > 2 * width(flat)  # ...one scene's win is not
    assert (nested.folds, nested.seeds, nested.scenes, nested.episodes) == (1, 1, 5, 100)


def test_folds_are_resampled_so_a_fold_to_fold_spread_widens_the_interval():
    rng = np.random.default_rng(3)
    b = [(rng.random((1, 100)) < 0.5).astype(float) for _ in range(5)]
    # The same episodes' wins and losses in every fold, shifted by a fold of its own.
    shifts = [-0.2, -0.1, 0.1, 0.3, 0.4]
    folds = [FoldTable(np.clip(x + s, 0, 1), SCENES, x) for x, s in zip(b, shifts)]
    found = paired_difference(folds)
    pooled = paired_difference([FoldTable(np.hstack([f.a for f in folds]), np.arange(500),
                                          np.hstack([f.b for f in folds]))])
    assert found.mean == pytest.approx(pooled.mean)
    assert width(found) > width(pooled)
    assert (found.folds, found.seeds, found.scenes, found.episodes) == (5, 5, 25, 500)


def test_the_interval_is_seeded_and_one_side_alone_gives_its_mean():
    rng = np.random.default_rng(4)
    a, b = rng.random((2, 100)), rng.random((2, 100))
    first = paired_difference([FoldTable(a, SCENES, b)], seed=7)
    assert paired_difference([FoldTable(a, SCENES, b)], seed=7) == first
    alone = paired_difference([FoldTable(a, SCENES)])
    assert alone.mean == pytest.approx(a.mean()) and alone.interval[0] < a.mean() < alone.interval[1]


def test_tables_that_do_not_pair_are_refused():
    with pytest.raises(ValueError, match="same episodes"):
        FoldTable(np.zeros((1, 10)), np.arange(10), np.zeros((1, 9)))
    with pytest.raises(ValueError, match="one scene per episode"):
        FoldTable(np.zeros((1, 10)), np.arange(9))
    with pytest.raises(ValueError, match="as many seeds"):
        FoldTable(np.zeros((2, 10)), np.arange(10), np.zeros((1, 10)), paired_seeds=True)


def test_correlation_reports_its_pairs():
    r, n = correlation([0.1, 0.2, 0.3, float("nan")], [0.2, 0.4, 0.6, 0.1])
    assert r == pytest.approx(1.0) and n == 3
    assert np.isnan(correlation([0.1, 0.2], [0.3, 0.4])[0])
