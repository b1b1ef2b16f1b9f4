"""Beta and Dirichlet-mean posteriors: exact checks against scipy, brute force, seeded simulation."""

from __future__ import annotations

import math
from fractions import Fraction

import numpy as np
import pytest
from scipy import stats
from statsmodels.stats.proportion import proportion_confint

from lbmstats.posteriors import (
    DEFAULT_TC_PRIOR,
    TC_PRIORS,
    BetaPosterior,
    DirichletMeanPosterior,
    dirichlet_mean_intervals,
    snap_to_support,
    tc_prior_concentration,
    tc_support,
)


def _scipy_mass(post: BetaPosterior, lo: float, hi: float) -> float:
    """Posterior mass of [lo, hi] by scipy.stats.beta (independent of our cdf)."""
    return float(stats.beta.cdf(hi, post.a, post.b) - stats.beta.cdf(lo, post.a, post.b))


CASES = [(0, 50), (50, 50), (25, 50), (3, 10), (1, 1), (0, 1), (7, 200), (199, 200), (0, 0), (480, 1000)]
LEVELS = [0.5, 0.8, 0.95, 0.99]


# ==========================================================================================
# BetaPosterior
# ==========================================================================================


def test_parameters_and_moments_match_scipy():
    for s, n in CASES:
        for prior in [(1.0, 1.0), (0.5, 0.5), (2.0, 5.0)]:
            post = BetaPosterior(s, n, prior=prior)
            assert (post.a, post.b) == (prior[0] + s, prior[1] + n - s)
            ref = stats.beta(prior[0] + s, prior[1] + n - s)
            assert post.mean == pytest.approx(ref.mean(), rel=1e-14)
            assert post.var == pytest.approx(ref.var(), rel=1e-12)


def test_uniform_prior_is_rule_of_succession():
    post = BetaPosterior(3, 10)
    assert post.mean == pytest.approx(4 / 12, rel=1e-15)


def test_equal_tailed_interval_matches_scipy_and_has_exact_mass():
    for s, n in CASES:
        post = BetaPosterior(s, n)
        for lv in LEVELS:
            lo, hi = post.interval(lv)
            ref_lo, ref_hi = stats.beta.interval(lv, s + 1, n - s + 1)
            assert lo == pytest.approx(ref_lo, abs=1e-14) and hi == pytest.approx(ref_hi, abs=1e-14)
            assert _scipy_mass(post, lo, hi) == pytest.approx(lv, abs=1e-12)
            assert post.cdf(lo) == pytest.approx((1 - lv) / 2, abs=1e-12)


def test_jeffreys_equal_tailed_matches_statsmodels():
    # statsmodels' Jeffreys interval is the equal-tailed Beta(s+1/2, n-s+1/2) interval
    for s, n in [(3, 10), (25, 50), (7, 200), (480, 1000)]:
        lo, hi = BetaPosterior(s, n, prior=(0.5, 0.5)).interval(0.95)
        ref = proportion_confint(s, n, alpha=0.05, method="jeffreys")
        assert lo == pytest.approx(ref[0], abs=1e-12) and hi == pytest.approx(ref[1], abs=1e-12)


def _brute_force_shortest(post: BetaPosterior, lv: float, n_grid: int = 50_001) -> tuple[float, float, float]:
    """Shortest interval [ppf(t), ppf(t + lv)] over a fine grid of lower tail masses t."""
    t = np.linspace(0.0, 1.0 - lv, n_grid)
    lo = post.ppf(t)
    hi = post.ppf(np.minimum(t + lv, 1.0))
    w = hi - lo
    k = int(np.argmin(w))
    return float(lo[k]), float(hi[k]), float(w[k])


@pytest.mark.parametrize("s, n", [(3, 10), (25, 50), (7, 200), (1, 1), (199, 200), (480, 1000), (0, 50), (50, 50)])
@pytest.mark.parametrize("lv", [0.8, 0.95])
def test_hdi_is_shortest_interval_against_brute_force(s, n, lv):
    post = BetaPosterior(s, n)
    lo, hi = post.interval(lv, kind="hdi")
    # exact mass
    assert _scipy_mass(post, lo, hi) == pytest.approx(lv, abs=1e-10)
    b_lo, b_hi, b_w = _brute_force_shortest(post, lv)
    # never longer than anything on the grid (up to root-finding precision) ...
    assert hi - lo <= b_w + 1e-10
    # ... and the grid optimum is within its resolution of ours (width is flat near the optimum,
    # so endpoints are compared loosely and widths tightly)
    assert hi - lo == pytest.approx(b_w, abs=1e-8)
    assert lo == pytest.approx(b_lo, abs=2e-4) and hi == pytest.approx(b_hi, abs=2e-4)
    # not longer than the equal-tailed interval
    et_lo, et_hi = post.interval(lv)
    assert hi - lo <= et_hi - et_lo + 1e-12
    if post.a > 1 and post.b > 1:
        # interior HDI: equal density at both ends
        assert post.density(lo) == pytest.approx(post.density(hi), rel=1e-6)


def test_hdi_random_parameters_against_brute_force():
    # seeded random Beta(a, b) with a, b on both sides of 1 and random levels
    # (non-integer parameters make the inverse incomplete beta slow: 12 cases, 5001-point grid;
    # "never longer than any grid interval" holds at any grid resolution)
    rng = np.random.default_rng(42)
    for _ in range(12):
        post = BetaPosterior(0, 0, prior=(float(rng.uniform(0.6, 40)), float(rng.uniform(0.6, 40))))
        lv = float(rng.uniform(0.5, 0.99))
        lo, hi = post.interval(lv, kind="hdi")
        assert _scipy_mass(post, lo, hi) == pytest.approx(lv, abs=1e-10)
        assert hi - lo <= _brute_force_shortest(post, lv, n_grid=5001)[2] + 1e-10, (post, lv)
        if post.a > 1 and post.b > 1:
            assert post.density(lo) == pytest.approx(post.density(hi), rel=1e-6)
        else:
            assert lo == 0.0 or hi == 1.0


def test_hdi_boundary_cases_touch_0_or_1_exactly():
    lv = 0.95
    # 0/50: Beta(1, 51), cdf 1 - (1 - x)^51, so the HDI is [0, 1 - (1 - lv)^(1/51)]
    lo, hi = BetaPosterior(0, 50).interval(lv, kind="hdi")
    assert lo == 0.0 and hi == pytest.approx(1 - (1 - lv) ** (1 / 51), rel=1e-12)
    # 50/50: Beta(51, 1), cdf x^51
    lo, hi = BetaPosterior(50, 50).interval(lv, kind="hdi")
    assert hi == 1.0 and lo == pytest.approx((1 - lv) ** (1 / 51), rel=1e-12)
    # flat posterior (no data): every interval of length lv is shortest; the central one is returned
    assert BetaPosterior(0, 0).interval(lv, kind="hdi") == pytest.approx(((1 - lv) / 2, (1 + lv) / 2))
    # decreasing density with a < 1 (Jeffreys prior, 0 successes)
    post = BetaPosterior(0, 20, prior=(0.5, 0.5))
    lo, hi = post.interval(lv, kind="hdi")
    assert lo == 0.0 and post.cdf(hi) == pytest.approx(lv, abs=1e-12)
    # U-shaped Beta(0.5, 0.5): the HDR is two pieces; we return the shortest single interval,
    # which touches an end and is no longer than any grid interval
    post = BetaPosterior(0, 0, prior=(0.5, 0.5))
    lo, hi = post.interval(0.5, kind="hdi")
    assert (lo == 0.0 or hi == 1.0) and _scipy_mass(post, lo, hi) == pytest.approx(0.5, abs=1e-12)
    assert hi - lo <= _brute_force_shortest(post, 0.5)[2] + 1e-12


def test_mode():
    assert BetaPosterior(3, 10).mode == pytest.approx(3 / 10)
    assert BetaPosterior(0, 10).mode == 0.0
    assert BetaPosterior(10, 10).mode == 1.0
    assert BetaPosterior(0, 0).mode is None


def test_density_is_analytic_pdf():
    grid = np.linspace(0, 1, 1001)
    for s, n in CASES:
        post = BetaPosterior(s, n)
        np.testing.assert_allclose(post.density(grid), stats.beta.pdf(grid, s + 1, n - s + 1), rtol=1e-13)
    fine = np.linspace(0, 1, 200_001)  # trapezoid error is far below 1e-5 at this resolution
    for s, n in CASES:
        assert np.trapezoid(BetaPosterior(s, n).density(fine), fine) == pytest.approx(1.0, abs=1e-5)
    assert BetaPosterior(3, 10).density(np.array([-0.1, 1.1])).tolist() == [0.0, 0.0]
    assert BetaPosterior(3, 10).density(np.zeros((2, 3))).shape == (2, 3)


def test_cdf_ppf_match_scipy_and_invert():
    post = BetaPosterior(7, 20)
    q = np.linspace(0.01, 0.99, 50)
    np.testing.assert_allclose(post.cdf(post.ppf(q)), q, atol=1e-12)
    ref = stats.beta(8, 14)
    x = np.array([-0.5, 0.0, 0.1, 0.35, 0.9, 1.0, 1.5])
    np.testing.assert_allclose(post.cdf(x), ref.cdf(x), rtol=1e-14, atol=0)
    qq = np.array([0.0, 1e-9, 0.3, 0.999, 1.0])
    np.testing.assert_allclose(post.ppf(qq), ref.ppf(qq), rtol=1e-14, atol=0)
    assert np.isnan(post.ppf(1.5)) and isinstance(post.cdf(0.2), float)
    assert post.dist.mean() == pytest.approx(post.mean)


def test_rvs_seeded_and_distributed_as_posterior():
    post = BetaPosterior(12, 40)
    a = post.rvs(50_000, seed=3)
    np.testing.assert_array_equal(a, post.rvs(50_000, seed=3))
    assert not np.array_equal(a, post.rvs(50_000, seed=4))
    # mean within 5 standard errors; KS test against the exact posterior at a fixed seed
    assert abs(a.mean() - post.mean) < 5 * math.sqrt(post.var / a.size)
    assert stats.kstest(a, stats.beta(post.a, post.b).cdf).pvalue > 1e-3


def test_from_outcomes():
    assert BetaPosterior.from_outcomes([True, False, True, True]) == BetaPosterior(3, 4)
    assert BetaPosterior.from_outcomes(np.array([1, 0, 0])) == BetaPosterior(1, 3)
    assert BetaPosterior.from_outcomes(np.array([1.0, 0.0])) == BetaPosterior(1, 2)
    assert BetaPosterior.from_outcomes([]) == BetaPosterior(0, 0)
    assert BetaPosterior.from_outcomes([1, 1], prior=(0.5, 0.5)).a == 2.5


@pytest.mark.parametrize("outcomes, match", [
    ([1, 0, 2], "index 2 is 2"),
    ([0.5], "index 0 is 0.5"),
    ([1, float("nan")], "index 1"),
    (["yes", 1], "index 0 is 'yes'"),
    (np.zeros((2, 2)), "one-dimensional"),
])
def test_from_outcomes_rejects_non_binary(outcomes, match):
    with pytest.raises(ValueError, match=match):
        BetaPosterior.from_outcomes(outcomes)


@pytest.mark.parametrize("args, kwargs, match", [
    ((5, 3), {}, "cannot exceed"),
    ((-1, 3), {}, "non-negative integer"),
    ((1.5, 3), {}, "non-negative integer"),
    ((True, 3), {}, "non-negative integer"),
    ((1, 3), {"prior": (0.0, 1.0)}, "positive"),
    ((1, 3), {"prior": (1.0, float("inf"))}, "positive"),
    ((1, 3), {"prior": 1.0}, "pair"),
])
def test_bad_construction(args, kwargs, match):
    with pytest.raises(ValueError, match=match):
        BetaPosterior(*args, **kwargs)


def test_bad_interval_arguments():
    post = BetaPosterior(3, 10)
    for lv in (0.0, 1.0, 1.5, -0.1, "x"):
        with pytest.raises(ValueError, match="level"):
            post.interval(lv)
    with pytest.raises(ValueError, match="kind"):
        post.interval(0.9, kind="central")
    with pytest.raises(ValueError, match="seed"):
        post.rvs(10, seed=-1)


@pytest.mark.parametrize("kind", ["equal-tailed", "hdi"])
@pytest.mark.parametrize("prior, n", [((1.0, 1.0), 20), ((2.0, 5.0), 8)])
def test_bayesian_calibration_by_simulation(kind, prior, n):
    """p ~ prior, data ~ Binomial(n, p): a level-L credible interval covers p with probability
    exactly L (averaged over the prior).  4000 seeded replicates: the standard error of the
    coverage frequency is sqrt(.95 * .05 / 4000) = 0.0034; tolerance 0.014 is about 4 SE."""
    rng = np.random.default_rng(2025)
    reps, lv = 4000, 0.95
    p = rng.beta(*prior, size=reps)
    k = rng.binomial(n, p)
    # one interval per attainable count (n + 1 of them), then look up
    table = np.array([BetaPosterior(s, n, prior=prior).interval(lv, kind=kind) for s in range(n + 1)])
    lo, hi = table[k, 0], table[k, 1]
    coverage = np.mean((lo <= p) & (p <= hi))
    assert abs(coverage - lv) < 0.014, coverage


def test_frequentist_coverage_is_not_guaranteed_but_exactly_computable():
    """For fixed p the coverage of the equal-tailed interval is a binomial sum.  It is not
    guaranteed: for p below the s = 0 lower end (about 0.0012 at n = 20) the interval never covers.
    A seeded simulation at p = 0.3 agrees with the exact sum (SE <= 0.0036, tolerance 0.015)."""
    n = 20
    ints = np.array([BetaPosterior(s, n).interval(0.95) for s in range(n + 1)])

    def exact_coverage(p: float) -> float:
        covers = (ints[:, 0] <= p) & (p <= ints[:, 1])
        return float(stats.binom.pmf(np.arange(n + 1), n, p) @ covers)

    assert exact_coverage(ints[0, 0] / 2) < 0.05
    assert min(exact_coverage(p) for p in np.linspace(0.001, 0.999, 999)) < 0.95
    rng = np.random.default_rng(11)
    p = 0.3
    k = rng.binomial(n, p, size=20000)
    covers = (ints[:, 0] <= p) & (p <= ints[:, 1])
    assert abs(covers[k].mean() - exact_coverage(p)) < 0.015


# ==========================================================================================
# tc_support
# ==========================================================================================


def test_support_single_m():
    np.testing.assert_array_equal(tc_support(4), [0, 0.25, 0.5, 0.75, 1.0])
    np.testing.assert_array_equal(tc_support(1), [0.0, 1.0])


def test_support_union_of_m4_and_m6():
    got = tc_support([4, 6])
    want = sorted({Fraction(k, 4) for k in range(5)} | {Fraction(k, 6) for k in range(7)})
    assert got.size == 9 == len(want)
    np.testing.assert_allclose(got, [float(f) for f in want], rtol=0, atol=0)
    # duplicated M and repeated points (1/2 = 2/4 = 3/6) collapse
    np.testing.assert_array_equal(tc_support([4, 6, 4, 2]), got)


def test_support_from_observed_and_checking():
    np.testing.assert_array_equal(tc_support(observed=[0.5, 0.0, 0.5, 1.0]), [0.0, 0.5, 1.0])
    # observed within atol are accepted
    np.testing.assert_array_equal(tc_support(3, observed=[1 / 3 + 1e-9, 1.0]), tc_support(3))
    with pytest.raises(ValueError, match=r"0\.3 \(index 1\) is not on the support"):
        tc_support(4, observed=[0.25, 0.3])
    with pytest.raises(ValueError, match="needs n_milestones or observed"):
        tc_support()
    with pytest.raises(ValueError, match="outside"):
        tc_support(observed=[0.2, 1.5])
    for bad in (0, -3, 2.5, True, []):
        with pytest.raises(ValueError, match="n_milestones"):
            tc_support(bad)


def test_snap_to_support_nearest():
    sup = tc_support(4)
    np.testing.assert_array_equal(snap_to_support([0.0, 0.2500000001, 0.7499999999, 1.0], sup), [0, 1, 3, 4])


# ==========================================================================================
# DirichletMeanPosterior
# ==========================================================================================


def _tc_sample(rng, n, m):
    return rng.integers(0, m + 1, size=n) / m


def test_counts_and_concentration():
    post = DirichletMeanPosterior([0.0, 0.5, 0.5, 1.0, 0.75], support=tc_support(4), prior=1.0)
    np.testing.assert_array_equal(post.support, tc_support(4))
    np.testing.assert_array_equal(post.counts, [1, 0, 2, 1, 1])
    np.testing.assert_array_equal(post.concentration, [2, 1, 3, 2, 2])
    assert post.n == 5 and post.seed == 0


def test_analytic_mean_and_shrinkage_formula():
    # uniform prior on K points: posterior mean (n*xbar + K*vbar)/(n + K)
    rng = np.random.default_rng(1)
    for m in (4, 6, 12):
        vals = _tc_sample(rng, 37, m)
        post = DirichletMeanPosterior(vals, support=tc_support(m), prior="uniform")
        k = m + 1
        assert post.mean == pytest.approx((vals.sum() + k * 0.5) / (vals.size + k), rel=1e-13)
        assert post.empirical_mean == pytest.approx(vals.mean(), rel=1e-13)
    # the documented example: n = 50 rollouts all at 1.0 on a 12-milestone task
    post = DirichletMeanPosterior(np.ones(50), support=tc_support(12), prior="uniform")
    assert post.mean == pytest.approx(56.5 / 63, rel=1e-13)
    assert round(post.mean, 3) == 0.897


def test_analytic_variance_formula_against_dirichlet_covariance():
    alpha = np.array([2.0, 1.0, 4.0, 3.0, 1.0])
    v = tc_support(4)
    post = DirichletMeanPosterior(np.repeat(v, (alpha - 1).astype(int)), support=v, prior=1.0)
    np.testing.assert_array_equal(post.concentration, alpha)
    a0 = alpha.sum()
    cov = (np.diag(alpha / a0) - np.outer(alpha, alpha) / a0**2) / (a0 + 1)  # Dirichlet covariance
    assert post.var == pytest.approx(v @ cov @ v, rel=1e-12)
    # and scipy's Dirichlet agrees on the covariance
    np.testing.assert_allclose(stats.dirichlet(alpha).cov(), cov, atol=1e-15)


@pytest.mark.parametrize("prior", [1.0, 0.0, 0.5])
def test_draws_match_analytic_moments(prior):
    """100 000 draws: the mean within 5 standard errors sqrt(var/N); the variance within 3%
    relative (the sample variance's relative SE is about sqrt(2/N) = 0.45% for a near-normal mean)."""
    rng = np.random.default_rng(5)
    vals = _tc_sample(rng, 30, 6)
    post = DirichletMeanPosterior(vals, support=tc_support(6), prior=prior, n_draws=100_000, seed=9)
    d = post.draws
    assert d.shape == (100_000,)
    assert abs(d.mean() - post.mean) < 5 * math.sqrt(post.var / d.size)
    assert d.var() == pytest.approx(post.var, rel=0.03)
    assert d.min() >= post.support[post.concentration > 0][0] and d.max() <= post.support[-1]


def test_two_point_support_mean_is_exactly_beta():
    # on support {0, 1} the mean is the weight of 1, distributed Beta(alpha_1, alpha_0)
    vals = [1.0] * 7 + [0.0] * 3
    post = DirichletMeanPosterior(vals, support=[0.0, 1.0], prior=1.0, n_draws=20_000, seed=4)
    ref = stats.beta(8, 4)
    assert post.mean == pytest.approx(ref.mean()) and post.var == pytest.approx(ref.var())
    assert stats.kstest(post.draws, ref.cdf).pvalue > 1e-3
    # the interval is close to the exact Beta quantiles (quantile SE ~ sqrt(q(1-q)/N)/pdf ~ 0.002)
    lo, hi = post.interval(0.9)
    ref_lo, ref_hi = ref.interval(0.9)
    assert lo == pytest.approx(ref_lo, abs=0.01) and hi == pytest.approx(ref_hi, abs=0.01)


def test_seeding_and_caching():
    vals = [0.0, 0.25, 0.5, 1.0, 1.0]
    a = DirichletMeanPosterior(vals, support=tc_support(4), seed=1)
    assert "draws" not in a.__dict__  # lazy: nothing sampled at construction
    d1 = a.draws
    assert a.draws is d1  # cached
    np.testing.assert_array_equal(d1, DirichletMeanPosterior(vals, support=tc_support(4), seed=1).draws)
    assert not np.array_equal(d1, DirichletMeanPosterior(vals, support=tc_support(4), seed=2).draws)
    assert not d1.flags.writeable


def test_draws_do_not_depend_on_block_size(monkeypatch):
    import lbmstats.posteriors as mod

    vals = [0.0, 0.25, 0.5, 1.0, 1.0, 0.75]
    one_block = DirichletMeanPosterior(vals, support=tc_support(4), prior=1.0, n_draws=3001, seed=5).draws
    monkeypatch.setattr(mod, "_DRAW_BLOCK", 7 * 5)  # 7 rows of the 5-point support per block
    blocked = DirichletMeanPosterior(vals, support=tc_support(4), prior=1.0, n_draws=3001, seed=5).draws
    np.testing.assert_array_equal(one_block, blocked)
    # and the draws are the textbook construction: normalised gammas from Generator(seed)
    g = np.random.default_rng(5).standard_gamma(np.array([2.0, 2.0, 2.0, 2.0, 3.0]), size=(3001, 5))
    np.testing.assert_allclose(one_block, (g @ tc_support(4)) / g.sum(axis=1), rtol=1e-15)


def test_interval_is_quantiles_of_draws_and_contains_mean():
    post = DirichletMeanPosterior([0.2, 0.4, 0.4, 0.8, 1.0, 0.6], support=tc_support(5), n_draws=5000, seed=3)
    lo, hi = post.interval(0.9)
    assert (lo, hi) == tuple(np.quantile(post.draws, [0.05, 0.95]))
    assert lo < post.mean < hi
    assert np.mean((post.draws >= lo) & (post.draws <= hi)) == pytest.approx(0.9, abs=2e-3)
    with pytest.raises(ValueError, match="level"):
        post.interval(1.0)


def test_bayesian_bootstrap():
    vals = np.array([0.0, 0.5, 0.5, 1.0, 0.25])
    post = DirichletMeanPosterior(vals, support=tc_support(4), prior=0.0)
    # support reduced to the observed values; mean = sample mean; var = population var/(n+1)
    np.testing.assert_array_equal(post.support, [0.0, 0.25, 0.5, 1.0])
    np.testing.assert_array_equal(post.concentration, [1, 1, 2, 1])
    assert post.mean == pytest.approx(vals.mean(), rel=1e-14)
    assert post.var == pytest.approx(vals.var() / (vals.size + 1), rel=1e-12)


def test_bayesian_bootstrap_of_constant_data_is_degenerate():
    post = DirichletMeanPosterior([0.75] * 12, support=tc_support(4), prior=0.0)
    assert post.is_degenerate and post.var == 0.0 and post.mean == 0.75
    assert np.all(post.draws == 0.75)
    assert post.interval(0.95) == (0.75, 0.75)
    assert np.all(post.density(np.linspace(0, 1, 11)) == 0.0)
    # with the uniform prior the same data is not degenerate and is shrunk towards 0.5
    shrunk = DirichletMeanPosterior([0.75] * 12, support=tc_support(4), prior="uniform")
    assert not shrunk.is_degenerate and 0.5 < shrunk.mean < 0.75


def test_density_is_reflected_kde_of_draws():
    post = DirichletMeanPosterior([0.0, 0.0, 0.25, 0.5, 0.0], support=tc_support(4), n_draws=4000, seed=2)
    grid = np.linspace(0.0, 1.0, 2001)
    dens = post.density(grid)
    assert np.all(dens >= 0)
    # reflection keeps all mass in [0, 1]: integrates to 1 (trapezoid on 2001 points, tol 1e-3)
    assert np.trapezoid(dens, grid) == pytest.approx(1.0, abs=1e-3)
    # the plain KDE is scipy's gaussian_kde of the draws (ours truncates the kernel at 8
    # bandwidths: absolute error < 1.3e-14 x kernel peak, so compare with atol 1e-12 x max)
    plain = post.density(grid, reflect=False)
    ref = stats.gaussian_kde(post.draws)(grid)
    np.testing.assert_allclose(plain, ref, rtol=1e-10, atol=1e-12 * ref.max())
    # unsorted, repeated and 2-d grids give the same values point by point
    shuffled = np.random.default_rng(0).permutation(grid)[:500].reshape(20, 25)
    np.testing.assert_allclose(post.density(shuffled, reflect=False),
                               stats.gaussian_kde(post.draws)(shuffled.ravel()).reshape(20, 25),
                               rtol=1e-10, atol=1e-12 * ref.max())
    # far from the bounds the reflected terms vanish
    mid = (grid > 0.3) & (grid < 0.7)
    np.testing.assert_allclose(dens[mid], plain[mid], rtol=1e-6, atol=1e-12)
    assert post.density(np.array([-0.01, 1.01])).tolist() == [0.0, 0.0]


def test_density_reflection_at_observed_bounds():
    # Bayesian bootstrap of data piled at 0: mu lies in [0, 0.25]; the plain KDE leaks mass below
    # 0 (and above 0.25), the reflected one integrates to 1 on [0, 0.25] and is 0 outside
    post = DirichletMeanPosterior([0.0] * 6 + [0.25], prior=0.0, n_draws=4000, seed=8)
    grid = np.linspace(0.0, 0.25, 2001)
    assert np.trapezoid(post.density(grid, reflect=False), grid) < 0.98  # about 5% leaks here
    assert np.trapezoid(post.density(grid), grid) == pytest.approx(1.0, abs=2e-3)
    assert post.density(np.array([-1e-3, 0.26])).tolist() == [0.0, 0.0]


def test_snapping_tolerance():
    # CSV round-off within atol is snapped onto the support; atol can be widened explicitly
    post = DirichletMeanPosterior([0.3333333, 0.6666667, 1.0], support=tc_support(3))
    np.testing.assert_array_equal(post.counts, [0, 1, 1, 1])
    wide = DirichletMeanPosterior([0.33, 0.67], support=tc_support(3), atol=0.01)
    np.testing.assert_array_equal(wide.counts, [0, 1, 1, 0])


def test_default_support_is_observed_values():
    post = DirichletMeanPosterior([0.3, 0.3, 0.9], prior=1.0)
    np.testing.assert_array_equal(post.support, [0.3, 0.9])
    np.testing.assert_array_equal(post.concentration, [3, 2])


def test_aggregate_over_tasks_uses_union_support():
    vals = np.r_[np.array([0, 1, 2, 4]) / 4, np.array([1, 5, 6]) / 6]
    post = DirichletMeanPosterior(vals, support=tc_support([4, 6]))
    assert post.support.size == 9
    assert post.counts.sum() == vals.size


@pytest.mark.parametrize("values, kwargs, match", [
    ([0.5, 1.2], {}, r"index 1 is 1\.2, outside \[0, 1\]"),
    ([-0.1], {}, "outside"),
    ([0.5, float("nan")], {}, "index 1 is nan, not a finite number"),
    ([], {}, "at least one rollout"),
    ([0.33], {"support": tc_support(3)}, r"0\.33 \(index 0\) is not on the support"),
    ([0.25, 0.3], {"support": tc_support(4)}, r"0\.3 \(index 1\) is not on the support"),
    ([0.5], {"support": [0.5, 0.0]}, "sorted"),
    ([0.5], {"support": []}, "support is empty"),
    ([0.5], {"prior": -1.0}, "prior"),
    ([0.5], {"n_draws": 0}, "n_draws"),
    ([0.5], {"seed": -2}, "seed"),
    (np.zeros((2, 2)), {}, "one-dimensional"),
    (["a"], {}, "not a number"),
])
def test_bad_input(values, kwargs, match):
    with pytest.raises(ValueError, match=match):
        DirichletMeanPosterior(values, **kwargs)


def test_bayesian_calibration_of_dirichlet_interval():
    """w ~ Dirichlet(1,...,1) on the M=4 grid, 15 rollouts ~ Categorical(w): the 90% interval of
    the mean covers the true mean with frequency 0.90.  1500 replicates (SE 0.0077) with 2000 draws
    each (quantile noise adds a little); tolerance 0.03 is about 4 SE."""
    rng = np.random.default_rng(77)
    sup = tc_support(4)
    reps, hits = 1500, 0
    for r in range(reps):
        w = rng.dirichlet(np.ones(sup.size))
        vals = sup[rng.choice(sup.size, size=15, p=w)]
        lo, hi = DirichletMeanPosterior(vals, support=sup, prior="uniform", n_draws=2000, seed=r).interval(0.9)
        hits += lo <= w @ sup <= hi
    assert abs(hits / reps - 0.9) < 0.03


def test_documented_shrinkage_example():
    """docs/compare.md and docs/posteriors.md: n = 50 (30 at 1.0, 20 at 0.5), M = 12 -> posterior
    mean 0.738, 95% interval about [0.664, 0.806]; the interval's Monte Carlo error over seeds is
    ~0.002, so 0.005 is the stated tolerance."""
    vals = np.r_[np.ones(30), np.full(20, 0.5)]
    for seed in (0, 1, 2):
        post = DirichletMeanPosterior(vals, support=tc_support(12), prior="uniform", seed=seed)
        assert round(post.mean, 3) == 0.738
        lo, hi = post.interval(0.95)
        assert abs(lo - 0.664) < 0.005 and abs(hi - 0.806) < 0.005
        assert lo < vals.mean() < hi  # the empirical mean 0.8 lies inside, near the upper edge


# ------------------------------------------------------------------ named priors, boundary convention


def test_named_priors_and_their_concentration():
    assert DEFAULT_TC_PRIOR == "perks" and set(TC_PRIORS) == {"perks", "uniform", "bootstrap"}
    vals = [0.0, 0.5, 0.5, 1.0, 0.75]
    sup = tc_support(12)  # 13 points
    perks = DirichletMeanPosterior(vals, support=sup)  # the default
    assert perks.prior_name == "perks" and perks.prior == pytest.approx(1 / 13) and perks.boundary
    np.testing.assert_allclose(perks.concentration.sum(), len(vals) + 1.0, rtol=1e-14)  # one pseudo-rollout
    # posterior mean (n xbar + vbar) / (n + 1) with vbar = 0.5: shrinkage weight 1, not K = 13
    assert perks.mean == pytest.approx((np.sum(vals) + 0.5) / (len(vals) + 1), rel=1e-13)
    uni = DirichletMeanPosterior(vals, support=sup, prior="uniform")
    np.testing.assert_array_equal(uni.concentration, DirichletMeanPosterior(vals, support=sup, prior=1.0).concentration)
    assert uni.prior == 1.0 and not uni.boundary
    boot = DirichletMeanPosterior(vals, support=sup, prior="bootstrap")
    np.testing.assert_array_equal(boot.support, [0.0, 0.5, 0.75, 1.0]) and not boot.boundary
    assert tc_prior_concentration("perks", 37) == 1 / 37 and tc_prior_concentration(0.25, 5) == 0.25
    assert "prior=perks" in repr(perks) and "prior=0.3" in repr(DirichletMeanPosterior(vals, prior=0.3))
    with pytest.raises(ValueError, match="unknown task-completion prior 'jeffrey'.*perks, uniform, bootstrap"):
        DirichletMeanPosterior(vals, prior="jeffrey")


def test_boundary_convention_at_the_ends_of_the_support():
    """Perks: every rollout complete -> the upper end is 1 (Brown, Cai & DasGupta's rule), the
    lower end the 2.5% quantile of the draws; every rollout at 0 -> the lower end is 0.  Without
    the rule the equal-tailed interval excludes 1 (the posterior puts 1/K of a pseudo-rollout on
    each unobserved point, so no draw equals 1)."""
    sup = tc_support(12)
    top = DirichletMeanPosterior(np.ones(50), support=sup, seed=3)
    lo, hi = top.interval(0.95)
    assert hi == 1.0 and lo == np.quantile(top.draws, 0.025) and lo < 1.0
    assert top.draws.max() < 1.0  # the plain quantile would miss 1
    plain = DirichletMeanPosterior(np.ones(50), support=sup, seed=3, boundary=False).interval(0.95)
    assert plain[1] == np.quantile(top.draws, 0.975) < 1.0
    bottom = DirichletMeanPosterior(np.zeros(20), support=sup, seed=3)
    lo, hi = bottom.interval(0.95)
    assert lo == 0.0 and hi == np.quantile(bottom.draws, 0.975) > 0.0
    # the rule is about all rollouts at one end: one rollout elsewhere gives plain quantiles
    mixed = DirichletMeanPosterior(np.r_[np.ones(49), 11 / 12], support=sup, seed=3)
    assert mixed.interval(0.9) == tuple(np.quantile(mixed.draws, [0.05, 0.95]))
    # the paper's uniform prior keeps its plain equal-tailed interval (which excludes 1 here)
    uni = DirichletMeanPosterior(np.ones(50), support=sup, prior="uniform", seed=3)
    assert uni.interval(0.95) == tuple(np.quantile(uni.draws, [0.025, 0.975])) and uni.interval(0.95)[1] < 0.96
    assert DirichletMeanPosterior(np.ones(50), support=sup, prior="uniform", boundary=True).interval()[1] == 1.0


def test_documented_default_examples_contain_the_empirical_mean():
    """docs/posteriors.md, docs/compare.md: the default (perks) interval of the 30-at-1.0/20-at-0.5
    example and of 50 complete rollouts (M = 12) contain the empirical mean; the stated numbers
    hold to the Monte Carlo error of 10 000 draws (~0.002 over seeds; tolerance 0.005)."""
    vals = np.r_[np.ones(30), np.full(20, 0.5)]
    for seed in (0, 1, 2):
        post = DirichletMeanPosterior(vals, support=tc_support(12), seed=seed)
        assert round(post.mean, 3) == 0.794
        lo, hi = post.interval(0.95)
        assert abs(lo - 0.725) < 0.005 and abs(hi - 0.860) < 0.005
        assert lo < vals.mean() < hi
        full = DirichletMeanPosterior(np.ones(50), support=tc_support(12), seed=seed)
        lo, hi = full.interval(0.95)
        assert round(full.mean, 3) == 0.990 and abs(lo - 0.957) < 0.005 and hi == 1.0


def test_batch_intervals_equal_the_posterior_interval():
    """dirichlet_mean_intervals (the coverage studies' path) gives, for row 0, exactly the interval
    of DirichletMeanPosterior with the same seed, and applies the same boundary rule."""
    sup = tc_support(6)
    rng = np.random.default_rng(4)
    counts = rng.multinomial(20, np.full(7, 1 / 7), size=5)
    counts[1] = [0, 0, 0, 0, 0, 0, 20]
    counts[2] = [20, 0, 0, 0, 0, 0, 0]
    for prior in ("perks", "uniform", 0.4):
        for r in range(3):
            lo, hi = dirichlet_mean_intervals(counts[r:], sup, prior=prior, level=0.9, n_draws=700, seed=11)
            vals = np.repeat(sup, counts[r])
            ref = DirichletMeanPosterior(vals, support=sup, prior=prior, n_draws=700, seed=11).interval(0.9)
            assert (lo[0], hi[0]) == ref
    lo, hi = dirichlet_mean_intervals(counts, sup, n_draws=500, seed=1)
    assert hi[1] == 1.0 and lo[2] == 0.0 and np.all(lo < hi)
    # the bootstrap's zero-concentration points contribute nothing: interval within the observed hull
    lo, hi = dirichlet_mean_intervals(counts, sup, prior="bootstrap", n_draws=500, seed=1)
    assert lo[1] == hi[1] == 1.0 and lo[2] == hi[2] == 0.0
    with pytest.raises(ValueError, match="shape"):
        dirichlet_mean_intervals(counts[:, :3], sup)
    with pytest.raises(ValueError, match="at least one rollout"):
        dirichlet_mean_intervals(np.zeros((1, 7)), sup)
    with pytest.raises(ValueError, match="non-negative integers"):
        dirichlet_mean_intervals(np.full((1, 7), 0.5), sup)


def test_reflected_gaussian_kde_is_scipys_kde_reflected_at_any_bounds():
    """The one reflected KDE (plots' raw violins and the Dirichlet-mean density use it)."""
    from lbmstats import plots
    from lbmstats.posteriors import reflected_gaussian_kde

    rng = np.random.default_rng(5)
    v = rng.uniform(0.2, 0.7, 40)
    h = 0.05
    grid = np.linspace(0.1, 0.8, 141)
    kde = stats.gaussian_kde(v, bw_method=h / v.std(ddof=1))
    ref = kde(grid) + kde(2 * 0.2 - grid) + kde(2 * 0.7 - grid)
    ref[(grid < 0.2) | (grid > 0.7)] = 0.0
    got = reflected_gaussian_kde(v, h, grid, 0.2, 0.7)
    np.testing.assert_allclose(got, ref, rtol=1e-10, atol=1e-13 * ref.max())
    assert np.array_equal(got, reflected_gaussian_kde(np.sort(v), h, grid, 0.2, 0.7, assume_sorted=True))
    fine = np.linspace(0.2, 0.7, 20001)
    assert np.trapezoid(reflected_gaussian_kde(v, h, fine, 0.2, 0.7), fine) == pytest.approx(1.0, abs=1e-3)
    # the plots' KDE of raw values is this one at the bounds 0 and 1
    u = rng.integers(0, 7, 30) / 6
    g = np.linspace(0, 1, 151)
    assert np.array_equal(plots.reflected_kde(u, g, bandwidth=0.08), reflected_gaussian_kde(u, 0.08, g, 0.0, 1.0))
