"""The Bonferroni rule, in one place: the size of an all-pairs family and each member's level.

A group of k policies has m = k(k-1)/2 unordered pairs. Bonferroni tests each of m hypotheses
that share a family-wise level alpha at alpha/m, so the family-wise error (the chance of any false
rejection) is at most m * alpha/m = alpha by the union bound, whatever the dependence between the
tests. Holm and Shaffer (:mod:`lbmstats.sequential_family`) apply the same split to the j
hypotheses still sharing alpha (alpha/j); the batch p-value corrections are statsmodels'
(:mod:`lbmstats.pairtests`).
"""

from __future__ import annotations

__all__ = ["bonferroni_level", "bonferroni_pair_level", "n_pairs"]


def n_pairs(k: int) -> int:
    """The number of unordered pairs of k policies, m = k(k-1)/2.

    Parameters
    ----------
    k : int
        Number of policies in the group.

    Returns
    -------
    int
        m = k(k-1)/2, the size of the all-pairs family of hypotheses (0 for k < 2 when k >= 0).
    """
    return k * (k - 1) // 2


def bonferroni_level(alpha: float, m: int) -> float:
    """Per-hypothesis level when m hypotheses share the family-wise level alpha: alpha/m.

    Parameters
    ----------
    alpha : float
        Family-wise error rate, in (0, 1).
    m : int
        Number of hypotheses sharing it (>= 1).

    Returns
    -------
    float
        alpha / m; testing each hypothesis at this level bounds the family-wise error by alpha
        (union bound, any dependence).
    """
    return alpha / m


def bonferroni_pair_level(alpha: float, k: int) -> float:
    """Per-pair level of all pairs of k policies under Bonferroni: alpha / (k(k-1)/2).

    Parameters
    ----------
    alpha : float
        Family-wise error rate of the k(k-1)/2 pairwise tests.
    k : int
        Number of policies (>= 2).

    Returns
    -------
    float
        The level of each pair's test.
    """
    return bonferroni_level(alpha, n_pairs(k))
