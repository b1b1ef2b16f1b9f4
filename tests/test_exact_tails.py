"""lbmstats.exact_tails (the session tables' scipy-free tails) against scipy.stats, the reference."""

from __future__ import annotations

import math

import numpy as np
import pytest
from scipy import stats

from lbmstats.exact_tails import _binom_tails, beta_ppf, binom_sf_half, hypergeom_cdf

# every (s, n) of small sessions, and the ends and middle of large ones
_SMALL = [(s, n) for n in range(0, 41) for s in range(n + 1)]
_LARGE = [(s, n) for n in (100, 257, 1000, 5000, 9998) for s in sorted({0, 1, 2, n // 7, n // 3, n // 2, n - 1, n})]
_QS = (0.001, (1.0 - 0.95) / 2.0, 0.1, 0.5, 0.9, (1.0 + 0.95) / 2.0, 0.999)
PPF_TOL = 1e-10  # absolute


@pytest.mark.parametrize("grid", ["small", "large"])
def test_beta_ppf_matches_scipy(grid):
    """Beta(s + 1, n - s + 1) quantiles (the uniform prior's posteriors) to 1e-10 absolute, and the
    quantile's scipy cdf gives back q (a round trip through an independent cdf)."""
    cases = [(s + 1, n - s + 1, q) for s, n in (_SMALL if grid == "small" else _LARGE) for q in _QS]
    a, b, q = (np.array(c) for c in zip(*cases))
    mine = np.array([beta_ppf(int(ai), int(bi), float(qi)) for ai, bi, qi in cases])
    ref = stats.beta.ppf(q, a, b)  # scipy, vectorised (one call)
    err = np.abs(mine - ref)
    assert err.max() <= PPF_TOL, cases[int(err.argmax())]
    assert err.max() < 1e-12  # measured ~1e-13: the stated accuracy holds with room
    assert ((mine > 0.0) & (mine < 1.0)).all()
    np.testing.assert_allclose(stats.beta.cdf(mine, a, b), q, rtol=1e-8, atol=1e-12)


def test_beta_ppf_ends_and_bad_input():
    assert beta_ppf(3, 4, 0.0) == 0.0 and beta_ppf(3, 4, 1.0) == 1.0
    assert math.isnan(beta_ppf(3, 4, 1.5)) and math.isnan(beta_ppf(3, 4, -0.1))
    assert beta_ppf(1, 1, 0.3) == 0.3
    for a, b in ((0, 2), (2.5, 3), (1, -1)):
        with pytest.raises(ValueError, match="whole numbers"):
            beta_ppf(a, b, 0.5)  # type: ignore[arg-type]


def test_binomial_tails_match_scipy():
    """Both tails of Binomial(m, x), either summed directly or as one minus the other."""
    for m in (1, 2, 5, 17, 60, 400, 3000):
        for x in (1e-6, 0.003, 0.2, 0.5, 0.77, 0.999):
            for a in sorted({1, 2, m // 4, m // 2, int(m * x), int(m * x) + 1, m - 1, m} & set(range(1, m + 1))):
                low, up = _binom_tails(m, a, x)
                ref_low, ref_up = float(stats.binom.cdf(a - 1, m, x)), float(stats.binom.sf(a - 1, m, x))
                for mine, ref in ((low, ref_low), (up, ref_up)):
                    assert mine == pytest.approx(ref, rel=1e-10, abs=1e-15), (m, a, x, mine, ref)


def test_binom_sf_half_matches_scipy():
    cases = [(d, n) for n in range(0, 61) for d in range(-1, n + 3)]
    cases += [(d, n) for n in (1000, 5000) for d in (0, 1, n // 3, n // 2 - 40, n // 2, n // 2 + 40, n - 1, n, n + 1)]
    mine = np.array([binom_sf_half(d, n) for d, n in cases])
    d, n = (np.array(c) for c in zip(*cases))
    ref = np.where(d > 0, stats.binom.sf(d - 1, n, 0.5), 1.0)
    np.testing.assert_allclose(mine, ref, rtol=1e-12, atol=1e-300)


def test_hypergeom_cdf_matches_scipy():
    cases = [(k, n, sa, sb) for n in range(1, 23) for sa in range(n + 1) for sb in range(n + 1)
             for k in range(-1, min(sa, sb) + 2)]
    mine = np.array([hypergeom_cdf(*c) for c in cases])
    ref = stats.hypergeom.cdf(*(np.array(c) for c in zip(*cases)))  # scipy, vectorised (one call)
    np.testing.assert_allclose(mine, ref, rtol=1e-12, atol=1e-300)
    for k, n, sa, sb in ((400, 1000, 500, 700), (2400, 10000, 5000, 5000), (3, 5000, 10, 4000)):
        ref = float(stats.hypergeom.cdf(k, n, sa, sb))
        assert hypergeom_cdf(k, n, sa, sb) == pytest.approx(ref, rel=1e-10, abs=1e-300)


def test_exact_dependence_p_values_match_scipy_path():
    from lbmstats.dependence import pair_dependences

    rng = np.random.default_rng(11)
    pairs = []
    for n in (0, 1, 3, 10, 40, 150):
        for rho in (-0.9, 0.0, 0.8):
            a = rng.random(n) < 0.5
            flip = rng.random(n) < (1 - rho) / 2
            pairs.append((a, a ^ flip))
    for fast, ref in zip(pair_dependences(pairs, exact=True), pair_dependences(pairs)):
        assert (fast.n, fast.n11, fast.n10, fast.n01, fast.n00) == (ref.n, ref.n11, ref.n10, ref.n01, ref.n00)
        assert fast.expected_discordant == ref.expected_discordant
        assert fast.p_negative == pytest.approx(ref.p_negative, rel=1e-10, abs=1e-300)
        assert fast.p_above_half == pytest.approx(ref.p_above_half, rel=1e-10, abs=1e-300)
