"""Lai's stopping rule on one path of paired outcomes: its one implementation (pure Python).

`lbmstats.lai.LaiTest.run` and the live session's pair test (`lbmstats.session.state`) both call
`first_crossing`; `lbmstats.sequential_family.batch_crossings` is the same rule vectorised over
many simulated paths (tests check that they agree). Free of numpy and scipy, so that the session
CLI (`lbmstats status`, `record`) starts without importing either; numpy arrays are accepted.
"""

from __future__ import annotations

from collections.abc import Sequence
from typing import Any

from lbmstats.vocabulary import A_BETTER, B_BETTER, UNDECIDED, Decision


def _as_list(x: Any) -> list[Any]:
    """A plain list of `x`'s items (numpy arrays through ``tolist``, which is far faster than iterating)."""
    return x.tolist() if hasattr(x, "tolist") else list(x)


def first_crossing(a: Sequence[bool] | Any, b: Sequence[bool] | Any,
                   boundary: Sequence[int] | Any) -> tuple[int | None, Decision, int, int]:
    """Lai's stopping rule on one path of paired outcomes: the one implementation.

    Pair i is discordant when a[i] != b[i]; after the n-th discordant pair, with w wins for one
    side, the test stops for that side when boundary[n-1] > 0 and w >= boundary[n-1]. Concordant
    pairs use budget but cannot stop the test. One pass over the path, O(len).

    Parameters
    ----------
    a, b : sequence of bool (or numpy.ndarray of bool)
        Paired outcomes (success = True) of policies A and B, of equal length >= 1; pair i is
        the i-th rollout of each.
    boundary : array_like of int
        boundary[n-1] is the number of discordant wins one side needs after n discordant pairs
        to stop the test in its favour (0: the test cannot stop there). It must cover at least
        the path's discordant pairs.

    Returns
    -------
    i : int or None
        The 0-based index of the stopping pair; None when the path never crosses.
    decision : Decision
        A_BETTER or B_BETTER at the stopping pair, UNDECIDED when the path never crosses.
    n_discordant : int
        The number of discordant pairs up to the stopping pair (the last pair when undecided).
    wins_a : int
        A's discordant wins (a True, b False) up to that same pair.
    """
    xa, xb, k = _as_list(a), _as_list(b), _as_list(boundary)
    if not xa or len(xa) != len(xb):
        raise ValueError(f"first_crossing needs two paths of equal length >= 1, got {len(xa)} and {len(xb)}")
    n_d = w_a = 0
    for i, (ai, bi) in enumerate(zip(xa, xb)):
        if bool(ai) == bool(bi):
            continue  # concordant: uses budget, cannot stop the test
        n_d += 1
        w_a += bool(ai)
        need = int(k[n_d - 1])
        if need > 0:
            if w_a >= need:
                return i, A_BETTER, n_d, w_a
            if n_d - w_a >= need:
                return i, B_BETTER, n_d, w_a
    return None, UNDECIDED, n_d, w_a
