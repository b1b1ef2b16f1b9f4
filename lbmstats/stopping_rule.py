"""Lai's stopping rule on one path of paired outcomes: its one implementation (numpy only).

`lbmstats.lai.LaiTest.run` and the live session's pair test (`lbmstats.session.state`) both call
`first_crossing`; `lbmstats.sequential_family.batch_crossings` is the same rule vectorised over
many simulated paths (tests check that they agree). Kept free of scipy so that the session CLI
starts fast.
"""

from __future__ import annotations

import numpy as np
import numpy.typing as npt

from lbmstats.vocabulary import A_BETTER, B_BETTER, UNDECIDED, Decision


def first_crossing(a: npt.NDArray[np.bool_], b: npt.NDArray[np.bool_],
                   boundary: npt.ArrayLike) -> tuple[int | None, Decision, int, int]:
    """Lai's stopping rule on one path of paired outcomes: the one implementation.

    Pair i is discordant when a[i] != b[i]; after the n-th discordant pair, with w wins for one
    side, the test stops for that side when boundary[n-1] > 0 and w >= boundary[n-1]. Concordant
    pairs use budget but cannot stop the test. Vectorised: cumulative sums against the boundary,
    O(len) numpy work.

    Parameters
    ----------
    a, b : numpy.ndarray of bool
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
    disc = a != b
    n_d = np.cumsum(disc)
    w_a = np.cumsum(disc & a)
    k = np.concatenate([[0], np.asarray(boundary, dtype=np.int64)])[n_d]
    hit = disc & (k > 0) & ((w_a >= k) | (n_d - w_a >= k))
    if hit.any():
        i = int(np.argmax(hit))
        return i, (A_BETTER if w_a[i] >= k[i] else B_BETTER), int(n_d[i]), int(w_a[i])
    return None, UNDECIDED, int(n_d[-1]), int(w_a[-1])
