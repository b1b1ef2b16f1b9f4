"""Batch pairwise tests (library calls, not re-derivations) and the multiplicity correction.

- Welch's t-test on task completion: scipy.stats.ttest_ind(equal_var=False), two-sided.
- Barnard's exact test on success, unpaired: scipy.stats.barnard_exact on the 2x2 table.
- McNemar's exact test on success, paired: statsmodels' mcnemar(exact=True) on discordant counts.
- Bonferroni / Holm over the pairs of a group: statsmodels.stats.multitest.multipletests.
The sequential Lai test lives in lbmstats.lai.
"""

from __future__ import annotations

import warnings

import numpy as np
import numpy.typing as npt
from scipy import stats
from statsmodels.stats.contingency_tables import mcnemar
from statsmodels.stats.multitest import multipletests

from lbmstats.vocabulary import BATCH_CORRECTIONS, BatchCorrection

CORRECTIONS = BATCH_CORRECTIONS  # the corrections multipletests applies here (shaffer: sequential_family)


def welch_p(a: npt.ArrayLike, b: npt.ArrayLike) -> float:
    """Two-sided p-value of Welch's unequal-variance t-test of mean(a) == mean(b).

    Degenerate samples (fewer than 2 values, or both constant) have no variance estimate: equal
    constants give p = 1, different constants p = 0 (the difference is then certain in the data).

    Parameters
    ----------
    a, b : array_like of float
        The per-rollout task completion of policies A and B (unpaired samples; lengths may
        differ).

    Returns
    -------
    float
        The probability, under the null of equal means (with unequal variances allowed), of a t
        statistic at least as extreme as the observed one in either direction (scipy's Welch
        test). 1.0 when either sample has fewer than 2 values or scipy returns NaN.
    """
    a, b = np.asarray(a, float), np.asarray(b, float)
    if len(a) < 2 or len(b) < 2:
        return 1.0
    if np.ptp(a) == 0 and np.ptp(b) == 0:
        return 1.0 if a[0] == b[0] else 0.0
    # ttest_ind_from_stats is scipy's Welch test on summary statistics: the same numbers as
    # ttest_ind(equal_var=False) without its per-call array-API overhead (~10x faster here)
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", RuntimeWarning)
        p = float(stats.ttest_ind_from_stats(a.mean(), a.std(ddof=1), len(a), b.mean(), b.std(ddof=1), len(b),
                                             equal_var=False).pvalue)
    return 1.0 if np.isnan(p) else p


def barnard_p(a: npt.ArrayLike, b: npt.ArrayLike) -> float:
    """Two-sided p-value of Barnard's exact unconditional test of equal success rates (unpaired).

    Parameters
    ----------
    a, b : array_like of bool
        The per-rollout success outcomes of policies A and B (unpaired samples; lengths may
        differ).

    Returns
    -------
    float
        scipy's two-sided Barnard p-value on the 2x2 table of successes and failures: the
        probability, maximised over the common success rate under the null of equal rates, of a
        table at least as extreme as the observed one. 1.0 when either sample is empty or there
        are no successes or no failures at all.
    """
    a, b = np.asarray(a, bool), np.asarray(b, bool)
    if len(a) == 0 or len(b) == 0:
        return 1.0
    table = np.array([[a.sum(), b.sum()], [len(a) - a.sum(), len(b) - b.sum()]])
    if table[0].sum() == 0 or table[1].sum() == 0:
        return 1.0  # no successes or no failures at all: nothing distinguishes the two
    return float(stats.barnard_exact(table, alternative="two-sided").pvalue)


def mcnemar_p(a: npt.ArrayLike, b: npt.ArrayLike) -> float:
    """Two-sided exact McNemar p-value on paired outcomes (binomial test of the discordant pairs).

    Parameters
    ----------
    a, b : array_like of bool
        Paired success outcomes of policies A and B: pair i is the i-th rollout of each (equal
        lengths).

    Returns
    -------
    float
        statsmodels' exact McNemar p-value: under the null of equal success rates each discordant
        pair is A's win with probability 1/2, and this is the two-sided binomial probability of a
        split of the discordant pairs at least as uneven as the observed one. 1.0 when there are
        no discordant pairs.
    """
    a, b = np.asarray(a, bool), np.asarray(b, bool)
    n10 = int(np.sum(a & ~b))
    n01 = int(np.sum(~a & b))
    if n10 + n01 == 0:
        return 1.0
    table = np.array([[0, n10], [n01, 0]])
    return float(mcnemar(table, exact=True).pvalue)


def adjust(p_values: list[float], alpha: float, method: BatchCorrection = "bonferroni") -> tuple[npt.NDArray[np.bool_], npt.NDArray[np.float64]]:
    """Family-wise error control over one group's pairs: (reject, adjusted p-values).

    Parameters
    ----------
    p_values : list of float
        One unadjusted p-value per pair of the group (the family of hypotheses).
    alpha : float
        The family-wise error rate: the bound on the probability of rejecting any true null
        among the pairs.
    method : {"bonferroni", "holm"}
        The correction, applied by statsmodels' ``multipletests``; one of `CORRECTIONS`.

    Returns
    -------
    reject : numpy.ndarray of bool
        Per pair, whether its null is rejected at family-wise level `alpha`.
    p_adjusted : numpy.ndarray of float
        The adjusted p-values (reject where p_adjusted <= alpha). Both arrays are empty for an
        empty `p_values`.

    Raises
    ------
    ValueError
        If `method` is not one of `CORRECTIONS`.
    """
    if method not in CORRECTIONS:
        raise ValueError(f"unknown correction '{method}' (use {' or '.join(CORRECTIONS)})")
    if len(p_values) == 0:
        return np.zeros(0, bool), np.zeros(0)
    reject, p_adj, _, _ = multipletests(np.asarray(p_values, float), alpha=alpha, method=method)
    return reject, p_adj
