"""Compiled kernel of the Lai test's discordant-walk DP (numba; imported lazily by lbmstats.lai).

One function, :func:`absorb`: the first-passage law of the walk "after d discordant pairs, w of them
won by A" through the rejection region ``w >= k*(d)`` or ``d - w >= k*(d)``.  It performs exactly
the floating-point operations of the former numpy loop (``new[w] = p*old[w] + q*old[w-1]`` on the
live range, absorbed mass summed left to right), so results agree with it to the last bit except
where a boundary jump absorbs several states at once (summation order).

Two optional cut-offs make it cheaper without changing what it proves (lbmstats.lai adds their
bounds to the reported error):

* ``d_stop``: stop after ``d_stop`` discordant pairs (the caller bounds what the rest can add);
* ``drop_below``: live states at the edge of the support whose probability is below this value are
  removed, and their total is returned as ``dropped``: every removed path could at most have been
  absorbed later, so the true absorption probabilities are at most the returned ones plus ``dropped``.
"""

from __future__ import annotations

import numpy as np
import numpy.typing as npt
from numba import njit


@njit(cache=True, nogil=True)
def absorb(boundary: npt.NDArray[np.int64], q: float, d_stop: int,
           drop_below: float) -> tuple[npt.NDArray[np.float64], npt.NDArray[np.float64], float, int]:
    """First-passage law of the discordant walk through the Lai rejection region.

    Return ``(f_a, f_b, dropped, steps)``: ``f_a[d-1]`` = P(declare "a>b" exactly at the d-th
    discordant pair), likewise ``f_b``, for d <= ``d_stop``; ``dropped`` the mass removed by
    ``drop_below``; ``steps`` the number of steps actually taken (the walk may be absorbed early).

    Parameters
    ----------
    boundary : ndarray of int64, shape (n_max,)
        ``boundary[d-1]`` is the critical count k*(d) after d discordant pairs: "a>b" is declared
        when A has won ``w >= k*(d)`` of them, "b>a" when ``d - w >= k*(d)``; 0 means no decision
        is possible at d.
    q : float
        The probability that A wins a discordant pair (B wins with ``1 - q``); ``q = 0.5`` is the
        null of equal success rates.
    d_stop : int
        Stop after this many discordant pairs (at most ``n_max``).
    drop_below : float
        Live states at the edges of the support with probability below this value are removed and
        counted in ``dropped``; 0 keeps everything (exact).

    Returns
    -------
    f_a : ndarray of float64, shape (n_max,)
        ``f_a[d-1]`` = P(declare "a>b" exactly at the d-th discordant pair); zero beyond the steps
        taken.
    f_b : ndarray of float64, shape (n_max,)
        The same for "b>a".
    dropped : float
        Total probability removed by `drop_below`; the true absorption probabilities are at most
        the returned ones plus this.
    steps : int
        The number of discordant pairs actually processed.
    """
    n_max = boundary.shape[0]
    f_a = np.zeros(n_max)
    f_b = np.zeros(n_max)
    # state[w] = P(not stopped, w wins for A) after d discordant pairs; lo..hi is its support
    # (entries outside it are stale and never read).
    state = np.zeros(n_max + 2)
    state[0] = 1.0
    lo = 0
    hi = 0
    p = 1.0 - q
    dropped = 0.0
    steps = 0
    for d in range(1, min(d_stop, n_max) + 1):
        if hi < lo:  # every path has stopped (or was dropped)
            break
        steps = d
        # one discordant pair: w stays (B wins, prob p) or moves up (A wins, prob q); in place,
        # from the top down, the same operations as the former numpy loop
        state[hi + 1] = q * state[hi]
        for w in range(hi, lo, -1):
            state[w] = p * state[w] + q * state[w - 1]
        state[lo] = p * state[lo]
        hi += 1
        k = boundary[d - 1]
        if k > 0:
            if hi >= k:  # A declared when w >= k
                s = 0.0
                for w in range(k, hi + 1):
                    s += state[w]
                f_a[d - 1] = s
                hi = k - 1
            j = d - k  # B declared when d - w >= k, i.e. w <= d - k
            if lo <= j:
                s = 0.0
                for w in range(lo, min(j, hi) + 1):
                    s += state[w]
                f_b[d - 1] = s
                lo = j + 1
        if drop_below > 0.0:
            while lo <= hi and state[lo] < drop_below:
                dropped += state[lo]
                lo += 1
            while hi >= lo and state[hi] < drop_below:
                dropped += state[hi]
                hi -= 1
    return f_a, f_b, dropped, steps
