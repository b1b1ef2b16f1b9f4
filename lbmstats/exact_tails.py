"""Binomial, hypergeometric and integer-parameter Beta tails in pure Python (no numpy, no scipy).

Why not scipy here: these serve the session's `lbmstats status` / `record` / `sequential` tables,
a fresh process per outcome on an operator's tablet, and importing scipy.special alone costs
about 0.3-0.6 s of start-up (benchmarks/bench_startup.py). Everywhere else (compare, report,
the JSON views) scipy computes these quantities; tests/test_exact_tails.py checks these functions
against scipy.stats over a grid.

* `binom_sf_half(d, n)` = P(Binomial(n, 1/2) >= d) and `hypergeom_cdf(k, n, sa, sb)` are exact
  rationals (Python integers), rounded once to the nearest float.
* `beta_ppf(a, b, q)`: the quantile of Beta(a, b) for whole a, b >= 1 (the posteriors of the
  uniform prior, Beta(s + 1, n - s + 1)), through the exact identity
  I_x(a, b) = P(Binomial(a + b - 1, x) >= a); the tail is summed from the end away from the mode
  in log space (math.lgamma) and inverted by Newton's method inside a bisection bracket, to about
  1e-13 absolute.
"""

from __future__ import annotations

import math
from fractions import Fraction

_TINY = 1e-17  # relative size of the neglected rest of a tail sum


def binom_sf_half(d: int, n: int) -> float:
    """P(X >= d) for X ~ Binomial(n, 1/2): the one-sided exact binomial test of a rate above 1/2.

    Parameters
    ----------
    d : int
        The observed count (e.g. discordant pairs).
    n : int
        The number of trials, >= 0.

    Returns
    -------
    float
        sum_{k >= d} C(n, k) / 2^n as an exact rational rounded once to a float (equal to
        scipy.stats.binom.sf(d - 1, n, 0.5)); 1 for d <= 0, 0 for d > n.
    """
    if d <= 0:
        return 1.0
    if d > n:
        return 0.0
    c = total = math.comb(n, d)
    for k in range(d, n):
        c = c * (n - k) // (k + 1)
        total += c
    return float(Fraction(total, 1 << n))


def hypergeom_cdf(k: int, n: int, sa: int, sb: int) -> float:
    """P(X <= k) for X ~ Hypergeometric(population n, sa marked, sb drawn): Fisher's one-sided test.

    With a 2x2 table of n pairs, row total sa, column total sb and k pairs in the (1, 1) cell this
    is the exact p-value of Fisher's test for an odds ratio below 1.

    Parameters
    ----------
    k : int
        The observed count in the (1, 1) cell.
    n, sa, sb : int
        Population size, marked items, items drawn (0 <= sa, sb <= n).

    Returns
    -------
    float
        sum_{x <= k} C(sa, x) C(n - sa, sb - x) / C(n, sb) as an exact rational rounded once to a
        float (equal to scipy.stats.hypergeom.cdf(k, n, sa, sb)); 0 below the support, 1 at or
        above its top.
    """
    lo, hi = max(0, sa + sb - n), min(sa, sb)
    if k < lo:
        return 0.0
    if k >= hi:
        return 1.0
    rest = n - sa
    t = total = math.comb(sa, lo) * math.comb(rest, sb - lo)
    for x in range(lo, k):  # the next term, exactly: the quotient of two whole numbers is whole
        t = t * (sa - x) * (sb - x) // ((x + 1) * (rest - sb + x + 1))
        total += t
    return float(Fraction(total, math.comb(n, sb)))


def _binom_tails(m: int, a: int, x: float) -> tuple[float, float]:
    """(P(X <= a - 1), P(X >= a)) for X ~ Binomial(m, x), 1 <= a <= m, 0 < x < 1.

    The tail that does not hold the mode is summed term by term outward from a (its terms fall
    geometrically), the other is one minus it."""
    lx, l1x = math.log(x), math.log1p(-x)
    mode = min(m, math.floor((m + 1) * x))
    up = a > mode  # sum the upper tail k >= a, else the lower tail k <= a - 1
    k = a if up else a - 1
    t = math.exp(math.lgamma(m + 1) - math.lgamma(k + 1) - math.lgamma(m - k + 1) + k * lx + (m - k) * l1x)
    s = 0.0
    odds = x / (1.0 - x)
    while t > 0.0:
        s += t
        if up:
            if k == m:
                break
            r = (m - k) / (k + 1) * odds
            k += 1
        else:
            if k == 0:
                break
            r = k / (m - k + 1) / odds
            k -= 1
        t *= r
        if r < 1.0 and t * r / (1.0 - r) < _TINY * s:  # the rest of the geometric fall is negligible
            s += t
            break
    s = min(s, 1.0)
    return (1.0 - s, s) if up else (s, 1.0 - s)


def beta_ppf(a: int, b: int, q: float) -> float:
    """The q-quantile of Beta(a, b) for whole numbers a, b >= 1 (scipy.stats.beta.ppf(q, a, b)).

    With a uniform prior, s successes in n rollouts give the posterior Beta(s + 1, n - s + 1), and
    its equal-tailed 95 % credible interval is (beta_ppf(a, b, 0.025), beta_ppf(a, b, 0.975)).

    Parameters
    ----------
    a, b : int
        The Beta parameters, whole numbers >= 1.
    q : float
        The posterior probability below the quantile.

    Returns
    -------
    float
        x with I_x(a, b) = q, accurate to about 1e-13 absolute (tests/test_exact_tails.py checks
        1e-10 against scipy on a grid up to a + b ~ 10 000 and q in [0.001, 0.999]); 0 or 1 at
        q = 0 or 1, NaN for q outside [0, 1].

    Raises
    ------
    ValueError
        If a or b is not a whole number >= 1.
    """
    if not (isinstance(a, int) and isinstance(b, int) and a >= 1 and b >= 1):
        raise ValueError(f"beta_ppf needs whole numbers a, b >= 1, got {a!r}, {b!r}")
    if not 0.0 <= q <= 1.0:
        return math.nan
    if q == 0.0 or q == 1.0:
        return q
    m = a + b - 1
    if m == 1:  # Beta(1, 1): uniform
        return q
    upper = q <= 0.5  # solve P(X >= a) = q, else P(X <= a - 1) = 1 - q (exact for q >= 1/2)
    target = q if upper else 1.0 - q
    log_norm = math.lgamma(a + b) - math.lgamma(a) - math.lgamma(b)
    lo, hi = 0.0, 1.0
    x = a / (a + b)
    for _ in range(200):
        low_tail, up_tail = _binom_tails(m, a, x)
        # g(x) = I_x(a, b) - q, increasing in x
        g = up_tail - target if upper else target - low_tail
        if g == 0.0:
            return x
        if g < 0.0:
            lo = x
        else:
            hi = x
        pdf = math.exp(log_norm + (a - 1) * math.log(x) + (b - 1) * math.log1p(-x))
        nxt = x - g / pdf if pdf > 0.0 else math.nan
        if not lo < nxt < hi:
            nxt = 0.5 * (lo + hi)
        if abs(nxt - x) <= 1e-15 * x or hi - lo <= 1e-16 * hi:
            return nxt
        x = nxt
    return x
