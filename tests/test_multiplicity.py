"""The one home of the Bonferroni rule (lbmstats.multiplicity), checked against statsmodels."""

import numpy as np
import pytest
from statsmodels.stats.multitest import multipletests

from lbmstats.multiplicity import bonferroni_level, bonferroni_pair_level, n_pairs


def test_n_pairs_counts_the_unordered_pairs():
    from itertools import combinations

    for k in range(1, 12):
        assert n_pairs(k) == len(list(combinations(range(k), 2)))


def test_bonferroni_level_is_the_statsmodels_rejection_threshold():
    rng = np.random.default_rng(11)
    alpha = 0.05
    for m in (1, 3, 6, 10, 45):
        level = bonferroni_level(alpha, m)
        for _ in range(50):  # m p-values on both sides of the level, some exactly at it (rejected)
            p = rng.uniform(0, 3 * level, m)
            p[rng.random(m) < 0.2] = level
            reject, _, _, alpha_bonf = multipletests(p, alpha=alpha, method="bonferroni")
            assert alpha_bonf == pytest.approx(level, rel=1e-15)
            np.testing.assert_array_equal(reject, p <= level)


def test_pair_level_is_alpha_over_k_choose_2_bit_for_bit():
    from lbmstats.session.plan import bonferroni_alpha

    for k in range(2, 15):
        for alpha in (0.05, 0.1, 0.01, 1 / 3):
            old = alpha / (k * (k - 1) / 2)  # the formula the session plan used before
            assert bonferroni_pair_level(alpha, k) == old
            assert bonferroni_alpha(alpha, k) == old
