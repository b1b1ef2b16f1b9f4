"""The dependence diagnostic of the Lai null (lbmstats.dependence).

Checked against scipy's own exact tests (fisher_exact, binomtest) as the independent reference, and
on synthetic data whose dependence is known: independent equal policies and heterogeneous
initial conditions (the null holds: flags at most at the level, seeded Monte Carlo), negatively
correlated rollouts, complementary failure modes and discordance above 1/2 (the null fails: the
diagnostic sees it).
"""

from __future__ import annotations

import numpy as np
import pandas as pd
import pytest
from scipy import stats

from lbmstats.compare import compare
from lbmstats.dependence import LEVEL, group_dependence, pair_dependence, pair_dependences


def _pairs(rng, n, p11, p10, p01):
    """n iid pairs with the given joint cell probabilities (p00 = the rest)."""
    u = rng.random(n)
    a = u < p11 + p10
    b = (u < p11) | ((u >= p11 + p10) & (u < p11 + p10 + p01))
    return a, b


@pytest.mark.parametrize("seed", range(40))
def test_pair_tests_equal_scipy_fisher_and_binomtest(seed):
    rng = np.random.default_rng(seed)
    n = int(rng.integers(1, 300))
    w = rng.dirichlet(np.ones(4))
    a, b = _pairs(rng, n, w[0], w[1], w[2])
    d = pair_dependence(a, b)
    table = [[int(np.sum(a & b)), int(np.sum(a & ~b))], [int(np.sum(~a & b)), int(np.sum(~a & ~b))]]
    assert [[d.n11, d.n10], [d.n01, d.n00]] == table and d.n == n
    ref_neg = stats.fisher_exact(table, alternative="less").pvalue
    ref_half = stats.binomtest(d.discordant, n, 0.5, alternative="greater").pvalue
    assert d.p_negative == pytest.approx(ref_neg, rel=1e-10, abs=1e-300)
    assert d.p_above_half == pytest.approx(ref_half, rel=1e-10, abs=1e-300)
    # expected discordance under independence = mean of Fisher's hypergeometric law of n10 + n01
    sa, sb = d.n11 + d.n10, d.n11 + d.n01
    x = np.arange(max(0, sa + sb - n), min(sa, sb) + 1)
    pmf = stats.hypergeom.pmf(x, n, sa, sb)
    assert d.expected_discordant == pytest.approx(float(pmf @ (sa + sb - 2 * x)), rel=1e-9, abs=1e-9)


@pytest.mark.parametrize("table", [[[5, 1500], [1400, 3]], [[900, 100], [100, 900]], [[40, 960], [960, 40]],
                                   [[2500, 2500], [2500, 2500]], [[0, 1], [0, 0]], [[3, 0], [0, 0]]])
def test_large_and_extreme_tables_equal_scipy(table):
    """Tails far below 1e-100 and n up to 10000 (the p-values come from scipy.special, not scipy.stats)."""
    (n11, n10), (n01, n00) = table
    a = np.r_[np.ones(n11 + n10, bool), np.zeros(n01 + n00, bool)]
    b = np.r_[np.ones(n11, bool), np.zeros(n10, bool), np.ones(n01, bool), np.zeros(n00, bool)]
    d = pair_dependence(a, b)
    assert [[d.n11, d.n10], [d.n01, d.n00]] == table
    ref_neg = stats.fisher_exact(table, alternative="less").pvalue
    ref_half = stats.binomtest(n10 + n01, d.n, 0.5, alternative="greater").pvalue
    assert d.p_negative == pytest.approx(ref_neg, rel=1e-9, abs=1e-300)
    assert d.p_above_half == pytest.approx(ref_half, rel=1e-9, abs=1e-300)


def test_degenerate_tables():
    d = pair_dependence(np.ones(10, bool), np.ones(10, bool))  # all concordant successes
    assert d.discordant == 0 and d.p_negative == 1.0 and d.p_above_half == 1.0
    d = pair_dependence(np.r_[np.ones(10, bool)], np.zeros(10, bool))  # all discordant one way
    assert d.p_above_half == pytest.approx(0.5 ** 10)
    assert d.p_negative == pytest.approx(stats.fisher_exact([[0, 10], [0, 0]], alternative="less").pvalue)
    assert pair_dependences([]) == []
    with pytest.raises(ValueError):
        pair_dependence(np.ones(3, bool), np.ones(4, bool))


def test_group_holm_equals_statsmodels_and_scipy():
    from statsmodels.stats.multitest import multipletests

    rng = np.random.default_rng(7)
    checks = {}
    for i, cell in enumerate([(0.25, 0.25, 0.25), (0.1, 0.4, 0.4), (0.3, 0.2, 0.2)]):
        checks[(f"A{i}", f"B{i}")] = pair_dependence(*_pairs(rng, 150, *cell))
    g = group_dependence(checks)
    raw = [p for c in checks.values() for p in (c.p_negative, c.p_above_half)]
    reject, adj, _, _ = multipletests(raw, alpha=LEVEL, method="holm")
    # Holm by hand: sorted p_(j) * (2m - j + 1), running max, capped at 1
    order = np.argsort(raw)
    by_hand = np.minimum(1, np.maximum.accumulate(np.sort(raw) * (len(raw) - np.arange(len(raw)))))
    assert np.allclose(np.asarray(adj)[order], by_hand)
    got = [p for k in checks for p in g.p_adjusted[k]]
    assert np.allclose(got, adj)
    assert g.contradicts_null == bool(reject.any())
    assert ("A1", "B1", "negative dependence") in g.flags  # 80 % discordant: strongly negative
    assert "--null discordant" in g.message()


def _flag_rate(rng, reps, n, make):
    flagged = 0
    for _ in range(reps):
        a, b = make(rng, n)
        g = group_dependence({("A", "B"): pair_dependence(a, b)})
        flagged += g.contradicts_null
    return flagged / reps


def test_null_holds_flags_at_most_the_level():
    """Equal policies, independent rollouts given the initial condition: the flag rate is <= LEVEL.

    Three null cases, 2,000 seeded groups each: p = 1/2 on every condition (the worst case of
    discordance, 1/2), and success varying over initial conditions (Beta(0.5, 0.5) and a
    two-point 0.1 / 0.9 mix), where outcomes are positively associated and both tests are
    conservative. Tolerance: 4 binomial standard errors above LEVEL.
    """
    rng = np.random.default_rng(2026)
    reps, n = 2000, 200
    tol = 4 * np.sqrt(LEVEL * (1 - LEVEL) / reps)

    def homogeneous(rng, n):
        return rng.random(n) < 0.5, rng.random(n) < 0.5

    def beta_ic(rng, n):
        p = rng.beta(0.5, 0.5, n)
        return rng.random(n) < p, rng.random(n) < p

    def two_point(rng, n):
        p = np.where(rng.random(n) < 0.5, 0.1, 0.9)
        return rng.random(n) < p, rng.random(n) < p

    rates = {f.__name__: _flag_rate(rng, reps, n, f) for f in (homogeneous, beta_ic, two_point)}
    for name, rate in rates.items():
        assert rate <= LEVEL + tol, (name, rate)
    # heterogeneous conditions make the check strongly conservative
    assert rates["two_point"] < 0.01 and rates["beta_ic"] < 0.01


def test_violations_are_detected():
    """The null fails: the diagnostic flags it in most groups at n = 200 pairs (seeded)."""
    rng = np.random.default_rng(11)
    reps, n = 500, 200

    def negative(rng, n):  # p = 1/2, within-pair correlation -0.5: discordant w.p. 3/4
        return _pairs(rng, n, 0.125, 0.375, 0.375)

    def complementary(rng, n):  # A 0.8 / B 0.2 on half the conditions, the reverse on the other
        first = rng.random(n) < 0.5
        pa, pb = np.where(first, 0.8, 0.2), np.where(first, 0.2, 0.8)
        return rng.random(n) < pa, rng.random(n) < pb

    assert _flag_rate(rng, reps, n, negative) > 0.95
    assert _flag_rate(rng, reps, n, complementary) > 0.95  # discordant w.p. 0.68, negative association


def test_weak_negative_dependence_is_named_by_its_reason():
    # 0.2 / 0.8 success with strong negative dependence: discordance stays below 1/2, only Fisher sees it
    rng = np.random.default_rng(3)
    a, b = _pairs(rng, 400, 0.0, 0.2, 0.3)  # never both succeed
    g = group_dependence({("A", "B"): pair_dependence(a, b)})
    assert g.flags == (("A", "B", "negative dependence"),)


def _table(a, b, task="T"):
    n = len(a)
    return pd.DataFrame({"policy": ["A"] * n + ["B"] * n, "task": task, "trial": list(range(n)) * 2,
                         "success": np.r_[a, b]})


def test_compare_reports_diagnostic_per_pair_and_group():
    rng = np.random.default_rng(5)
    a, b = _pairs(rng, 300, 0.1, 0.4, 0.4)  # discordant w.p. 0.8, equal success
    res = compare(_table(a, b), metric="success")
    g = res.results[0]
    p = g.pairs[0]
    assert p.dependence == pair_dependence(a, b)
    assert g.dependence.contradicts_null and res.flagged_groups == [g]
    d = res.to_dict()
    assert d["results"][0]["dependence"]["contradicts_independent_null"] is True
    assert d["results"][0]["pairs"][0]["dependence"]["table"] == [[p.dependence.n11, p.dependence.n10],
                                                                 [p.dependence.n01, p.dependence.n00]]
    assert d["assumptions"]["dependence_check"]["groups_contradicting_independent_null"] == 1
    from lbmstats.report import to_table_text

    text = to_table_text(res, width=400)
    warn = [ln for ln in text.splitlines() if ln.strip().startswith("warning: the data contradict")]
    assert len(warn) == 1 and "--null discordant" in warn[0]
    # under the robust null the same data get a note, not the advice to switch
    text = to_table_text(compare(_table(a, b), metric="success", null="discordant"), width=400)
    assert "use --null discordant" not in text and "holds under any dependence" in text


def test_compare_no_diagnostic_for_batch_tests_and_task_completion():
    rng = np.random.default_rng(1)
    a, b = _pairs(rng, 50, 0.25, 0.25, 0.25)
    res = compare(_table(a, b), metric="success", test="barnard")
    assert res.results[0].dependence is None and res.results[0].pairs[0].dependence is None
    assert "dependence" not in res.to_dict()["results"][0]


def test_different_policies_with_independent_rollouts_are_not_flagged():
    """0.9 against 0.3, independent: discordance 0.66 > 1/2 is the difference, not dependence.

    The binomial test rejects, but the pair is decided, so only Fisher's test could flag it."""
    rng = np.random.default_rng(8)
    a, b = rng.random(200) < 0.9, rng.random(200) < 0.3
    res = compare(_table(a, b), metric="success")
    g = res.results[0]
    assert g.pairs[0].separated and g.pairs[0].dependence.p_above_half < 0.001
    assert not g.dependence.contradicts_null
    undecided = group_dependence({("A", "B"): pair_dependence(a, b)})  # had the test not decided it
    assert undecided.flags == (("A", "B", "discordance above 1/2"),)


def test_holm_adjust_equals_statsmodels_with_ties():
    from statsmodels.stats.multitest import multipletests

    from lbmstats.dependence import holm_adjust

    rng = np.random.default_rng(12)
    for _ in range(200):
        p = rng.random(int(rng.integers(1, 30))) ** 3
        if rng.random() < 0.3:
            p[: len(p) // 2] = p[0]  # ties
        assert np.allclose(holm_adjust(p), multipletests(p, alpha=0.05, method="holm")[1])
