"""Check the Lai null's dependence assumption on the paired data (docs/lai.md, "Checking the null").

The default Lai null (``null="independent"``) is "equal success probability on every initial
condition, and the two rollouts of a pair independent given it". Under it a pair is discordant
with probability 2p(1-p) <= 1/2, which is all the calibration uses. Two things the data can refute:

* **discordance above 1/2** (of a pair not shown different: two different policies with
  independent rollouts can exceed 1/2, e.g. 0.3 against 0.9 gives 0.66). Under the null, the number of discordant pairs D is a sum of
  independent Bernoulli(r_i) with every r_i <= 1/2, so it is stochastically below
  Binomial(n, 1/2). The exact one-sided binomial test of "discordance rate > 1/2"
  (``scipy.stats.binomtest(D, n, 0.5, alternative="greater")``) is therefore valid however the
  success probability varies from one initial condition to the next.
* **negative dependence.** Under the null, the outcomes of A and B over randomly drawn initial
  conditions are independent when the success probability is the same on every condition, and
  positively associated when it varies (their covariance is the variance of p_i). Negative
  association means either negatively dependent rollouts within a pair or "complementary failure
  modes" (A better on some initial conditions, B on others). The exact conditional test is
  Fisher's exact test on the 2x2 table of (A outcome, B outcome) over the pairs, one-sided for an
  odds ratio below 1 (``scipy.stats.fisher_exact(table, alternative="less")``).

Both p-values are computed with scipy.special alone (the binomial tail is ``bdtrc``; the
hypergeometric lower tail sums the pmf from ``gammaln`` over the support, `_hypergeom_cdf`), equal
to scipy.stats' ``fisher_exact`` and ``binomtest`` (tested): importing scipy.stats would cost
`lbmstats status`, which runs this check on every call, most of its start-up. With ``exact=True``
they are exact rationals in pure Python instead (lbmstats.exact_tails), for the session's status
table, which prints only the verdict and would otherwise pay for importing scipy.special.

Multiplicity: the diagnostic family is one group (its m = k(k-1)/2 pairs, two tests each); the 2m
p-values are Holm-adjusted at ``LEVEL`` (0.05 family-wise per group, whatever the comparison's
alpha: it is a check, not the inference). Groups are not corrected against each other: each
group's verdict rests only on its own data, and the comparison reports how many groups it flags.
Both tests are conservative under the null when success varies over initial conditions, so the
chance that a group is flagged under the null is at most ``LEVEL``.

The remedy is ``--null discordant`` (Lai calibrated with every pair discordant), whose guarantee
holds under any dependence within a pair.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from typing import TYPE_CHECKING, Any, Sequence

if TYPE_CHECKING:
    import numpy as np
    import numpy.typing as npt

# numpy is imported only by `holm_adjust`'s array result and the scipy p-values: the session's
# status table runs this check on every call without importing numpy (its start-up)

LEVEL = 0.05  # family-wise level of the diagnostic within one group (Holm over its 2m tests)
REMEDY = "--null discordant"


@dataclass(frozen=True)
class PairDependence:
    """The 2x2 table of one pair's paired outcomes and the two exact tests of the default null.

    n11, n10, n01, n00: pairs with (A, B) = (success, success), (success, failure), ...
    expected_discordant: n (p_a (1 - p_b) + p_b (1 - p_a)) with the observed rates, the mean number
        of discordant pairs under independence given the margins (the mean of Fisher's
        hypergeometric law of n10 + n01).
    p_negative: one-sided Fisher exact p-value for negative association (odds ratio < 1).
    p_above_half: one-sided exact binomial p-value for a discordance rate above 1/2.
    """

    n: int
    n11: int
    n10: int
    n01: int
    n00: int
    expected_discordant: float
    p_negative: float
    p_above_half: float

    @property
    def discordant(self) -> int:
        return self.n10 + self.n01

    @property
    def discordance_rate(self) -> float:
        return self.discordant / self.n if self.n else float("nan")

    def to_dict(self) -> dict[str, Any]:
        """The pair's JSON ``dependence`` object: n, 2x2 table, discordant counts, both p-values."""
        return {"n": self.n, "table": [[self.n11, self.n10], [self.n01, self.n00]],
                "discordant": self.discordant, "expected_discordant": _f(self.expected_discordant),
                "p_negative_dependence": _f(self.p_negative), "p_discordance_above_half": _f(self.p_above_half)}


@dataclass(frozen=True)
class GroupDependence:
    """The diagnostic of one group: Holm over its pairs' 2m exact p-values at ``level``.

    flags: (a, b, reason) for every test rejected after Holm; reason is "negative dependence" or
        "discordance above 1/2". p_adjusted: {(a, b): (Holm p of negative dependence, Holm p of
        discordance > 1/2)}.
    """

    level: float
    p_adjusted: dict[tuple[str, str], tuple[float, float]]
    flags: tuple[tuple[str, str, str], ...]
    checks: dict[tuple[str, str], PairDependence] = field(default_factory=dict, repr=False, compare=False)

    @property
    def contradicts_null(self) -> bool:
        return bool(self.flags)

    def to_dict(self) -> dict[str, Any]:
        """The group's JSON ``dependence`` object: level, method, verdict on the null, flags."""
        return {"level": self.level, "method": "holm over the group's 2m exact tests",
                "contradicts_independent_null": self.contradicts_null,
                "flags": [{"a": a, "b": b, "reason": why} for a, b, why in self.flags]}

    def message(self) -> str | None:
        """One line when the data contradict the default null, naming the remedy; else None."""
        if not self.flags:
            return None
        reasons: dict[tuple[str, str], list[str]] = {}
        for a, b, why in self.flags:
            reasons.setdefault((a, b), []).append(why)
        what = "; ".join(f"{a} vs {b}: {' and '.join(w)}{self._counts(a, b)}" for (a, b), w in reasons.items())
        return (f"warning: the data contradict the independent null ({what}; exact tests, Holm at "
                f"{self.level:g} within the group): use {REMEDY}, which holds under any dependence")


    def _counts(self, a: str, b: str) -> str:
        c = self.checks.get((a, b))
        if c is None:
            return ""
        return f" ({c.discordant} of {c.n} pairs discordant, {c.expected_discordant:.1f} expected if independent)"


def pair_dependence(xa: Any, xb: Any) -> PairDependence:
    """Tables and exact tests of one pair (xa[i], xb[i] = outcomes of A and B on pair i).

    Parameters
    ----------
    xa, xb : array_like of bool, shape (n,)
        Success (true) or failure of policies A and B on the n pairs (pair i: the same initial
        condition); converted with ``np.asarray(..., dtype=bool)``.

    Returns
    -------
    PairDependence
        The 2x2 table and the two one-sided exact p-values testing the default (independent)
        null: Fisher's test of negative association (odds ratio < 1) and the binomial test of a
        discordance rate above 1/2. With n = 0 both p-values are 1.

    Raises
    ------
    ValueError
        `xa` and `xb` are not 1-d arrays of equal length.
    """
    return pair_dependences([(xa, xb)])[0]


def pair_dependences(pairs: Sequence[tuple[Any, Any]], exact: bool = False) -> list[PairDependence]:
    """`pair_dependence` of several pairs (the tables in one array pass).

    Parameters
    ----------
    pairs : sequence of (xa, xb)
        For each pair of policies, the 1-d boolean outcome arrays of A and B over its paired
        rollouts (as in :func:`pair_dependence`).
    exact : bool, default False
        Compute both p-values as exact rationals in pure Python (lbmstats.exact_tails) instead of
        with scipy.special: the same tests, equal to ~1e-12 relative, without importing scipy
        (the session status table's start-up).

    Returns
    -------
    list of PairDependence
        One per entry of `pairs`, in order; empty for empty input. The p-values are not adjusted
        for multiplicity (see :func:`group_dependence`).

    Raises
    ------
    ValueError
        Some `xa` and `xb` are not 1-d arrays of equal length.
    """
    if not pairs:
        return []
    tables = [_table(xa, xb) for xa, xb in pairs]
    if exact:
        from lbmstats.exact_tails import binom_sf_half, hypergeom_cdf
    else:
        from scipy import special

        hypergeom_cdf = _hypergeom_cdf
    out = []
    for n11, n10, n01, n00 in tables:
        n = n11 + n10 + n01 + n00
        sa, sb = n11 + n10, n11 + n01  # successes of A (row 1 total), of B (column 1 total)
        d = n10 + n01
        expected = (sa * (n - sb) + sb * (n - sa)) / n if n > 0 else 0.0
        if n == 0:
            p_half = p_neg = 1.0
        else:
            # binomtest(d, n, 1/2, "greater"): P(Bin(n, 1/2) >= d) = bdtrc(d - 1, n, 1/2) (1 at d = 0)
            p_half = binom_sf_half(d, n) if exact else float(special.bdtrc(d - 1, n, 0.5))
            # Fisher one-sided "less": P(X <= n11), X ~ hypergeom(total n, row total sa, column total sb)
            p_neg = hypergeom_cdf(n11, n, sa, sb)
        out.append(PairDependence(n, n11, n10, n01, n00, float(expected), min(1.0, p_neg), min(1.0, p_half)))
    return out


def _table(xa: Any, xb: Any) -> tuple[int, int, int, int]:
    """(n11, n10, n01, n00): pairs with (A, B) = (success, success), (success, failure), ...

    numpy arrays (compare's long paths) are counted with numpy, anything else (a session's lists)
    in pure Python, so that the session's status table does not import numpy.
    """
    if type(xa).__module__ == "numpy" and type(xb).__module__ == "numpy":
        import numpy as np

        u, v = np.asarray(xa, dtype=bool), np.asarray(xb, dtype=bool)
        if u.shape != v.shape or u.ndim != 1:
            raise ValueError("xa and xb must be 1-d arrays of equal length")
        n11_, sa_, sb_ = int(np.count_nonzero(u & v)), int(np.count_nonzero(u)), int(np.count_nonzero(v))
        return n11_, sa_ - n11_, sb_ - n11_, len(u) - sa_ - sb_ + n11_
    from lbmstats.stopping_rule import outcome_list

    try:
        a, b = outcome_list(xa), outcome_list(xb)
    except ValueError:
        raise ValueError("xa and xb must be 1-d arrays of equal length") from None
    if len(a) != len(b):
        raise ValueError("xa and xb must be 1-d arrays of equal length")
    n11 = sum(u and v for u, v in zip(a, b))
    sa, sb = sum(a), sum(b)
    return n11, sa - n11, sb - n11, len(a) - sa - sb + n11


def _hypergeom_cdf(k: int, n: int, sa: int, sb: int) -> float:
    """P(X <= k) for X ~ Hypergeometric(population n, sa marked, sb drawn): scipy.stats.hypergeom.cdf.

    The pmf C(sa, x) C(n - sa, sb - x) / C(n, sb) over the support max(0, sa + sb - n) .. min(sa, sb),
    from log-gamma and scaled by its largest term; the lower tail over the whole sum (so k at the top
    of the support gives exactly 1)."""
    import numpy as np
    from scipy import special

    lo, hi = max(0, sa + sb - n), min(sa, sb)
    if k < lo:
        return 0.0
    if k >= hi:
        return 1.0
    x = np.arange(lo, hi + 1, dtype=float)
    rest = n - sa
    logw = -(special.gammaln(x + 1) + special.gammaln(sa - x + 1) + special.gammaln(sb - x + 1)
             + special.gammaln(rest - sb + x + 1))  # log pmf up to terms constant in x
    w = np.exp(logw - logw.max())
    return float(w[: k - lo + 1].sum() / w.sum())


def group_dependence(checks: dict[tuple[str, str], PairDependence], level: float = LEVEL,
                     decided: set[tuple[str, str]] | frozenset[tuple[str, str]] = frozenset()) -> GroupDependence:
    """Holm's step-down procedure over the 2m p-values of a group's pairs, family-wise at `level`.

    decided: pairs the sequential test declared different. A discordance rate above 1/2 is what
    two *different* policies produce with independent rollouts (e.g. 0.3 against 0.9 gives 0.66), so
    it contradicts the null's assumption only for a pair not shown different: for decided pairs
    that test's rejection is dropped (the Holm family stays the fixed 2m tests, so dropping
    flags keeps the level). Negative dependence is judged given the margins and counts for every pair.

    Parameters
    ----------
    checks : dict of (str, str) to PairDependence
        The exact tests of each pair (a, b) of the group, from :func:`pair_dependences`.
    level : float, default LEVEL (0.05)
        Family-wise error rate of the diagnostic over the group's 2m tests: under the null
        (and both tests being conservative) the group is flagged with probability at most `level`.
    decided : set of (str, str), default empty
        Pairs the sequential test declared different; their "discordance above 1/2" rejection is
        not flagged (the Holm family is unchanged).

    Returns
    -------
    GroupDependence
        Holm-adjusted p-values per pair (negative dependence, discordance above 1/2) and the
        flags: every test with adjusted p <= `level`, except those dropped for `decided` pairs.
        ``contradicts_null`` is true when any flag remains.
    """
    keys = list(checks)
    raw = [p for k in keys for p in (checks[k].p_negative, checks[k].p_above_half)]
    if not raw:
        return GroupDependence(level, {}, (), {})
    p_adj = _holm(raw)
    reject = [p <= level for p in p_adj]
    adjusted, flags = {}, []
    for i, (a, b) in enumerate(keys):
        adjusted[(a, b)] = (p_adj[2 * i], p_adj[2 * i + 1])
        if reject[2 * i]:
            flags.append((a, b, "negative dependence"))
        if reject[2 * i + 1] and (a, b) not in decided:
            flags.append((a, b, "discordance above 1/2"))
    return GroupDependence(level, adjusted, tuple(flags), dict(checks))


def holm_adjust(p: Sequence[float] | npt.NDArray[np.float64]) -> npt.NDArray[np.float64]:
    """Holm's step-down adjusted p-values.

    Equal to statsmodels' multipletests(method="holm"), which the tests check; written out
    because that call costs far more than the arithmetic.

    Parameters
    ----------
    p : sequence of float or ndarray
        Raw p-values of the family.

    Returns
    -------
    ndarray of float64
        Adjusted p-values in the input order: rejecting every hypothesis whose adjusted p is
        <= alpha controls the family-wise error rate at alpha under any dependence. Capped at 1.
    """
    import numpy as np

    return np.asarray(_holm([float(v) for v in np.asarray(p, dtype=np.float64)]), dtype=np.float64)


def _holm(p: list[float]) -> list[float]:
    """Holm's adjusted p-values in pure Python: sorted p (stable) times (L - rank), running max, cap 1."""
    order = sorted(range(len(p)), key=lambda i: (math.isnan(p[i]), p[i]))  # NaN last, as numpy sorts
    adj = [0.0] * len(p)
    running = -math.inf
    for rank, i in enumerate(order):
        step = p[i] * (len(p) - rank)
        if not math.isnan(running) and not step <= running:  # a NaN propagates, as in maximum.accumulate
            running = step
        adj[i] = 1.0 if running > 1.0 else running
    return adj


def _f(x: float) -> float | None:
    return None if math.isnan(x) else float(x)
