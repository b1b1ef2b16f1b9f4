"""Lai's stopping rule on one path of paired outcomes: its one implementation.

`lbmstats.lai.LaiTest.run` and the live session's pair test (`lbmstats.session.state`) both call
`first_crossing`; `lbmstats.sequential_family.batch_crossings` is the same rule vectorised over
many simulated paths (tests check that they agree). The module does not import numpy: the session
CLI (`lbmstats status`, `record`) passes plain lists and starts without it; numpy arrays are walked
with numpy (imported by their caller already).
"""

from __future__ import annotations

from collections.abc import Sequence
from typing import Any

from lbmstats.vocabulary import A_BETTER, B_BETTER, UNDECIDED, Decision


def _as_list(x: Any) -> list[Any]:
    """A plain list of `x`'s items (numpy arrays through ``tolist``, which is far faster than iterating)."""
    return x.tolist() if hasattr(x, "tolist") else list(x)


def outcome_list(x: Any, name: str = "outcomes") -> list[bool]:
    """One path's outcomes as a list of bools, as ``np.asarray(x, dtype=bool)`` reads a 1-d input.

    Parameters
    ----------
    x : sequence of bool-like, or a 1-d numpy array or pandas Series
        The outcomes, in order.
    name : str
        What the message calls them.

    Returns
    -------
    list of bool
        ``bool(v)`` of each item.

    Raises
    ------
    ValueError
        `x` is a string, not iterable, or not one-dimensional (an item is itself a sequence, e.g.
        a column of shape (n, 1), whose items would all read as True).
    """
    vals = x.tolist() if hasattr(x, "tolist") else x
    if isinstance(vals, (str, bytes)) or not hasattr(vals, "__iter__"):
        raise ValueError(f"{name} must be a 1-d sequence of outcomes, got {type(x).__name__}")
    vals = list(vals)
    if any(isinstance(v, (list, tuple)) for v in vals):
        raise ValueError(f"{name} must be one-dimensional (an item is itself a sequence)")
    return [bool(v) for v in vals]


def _stops(n_discordant: Any, wins_a: Any, need: Any) -> tuple[Any, Any]:
    """The rule itself: after n discordant pairs with w wins for A, does A stop, does B stop?

    Elementwise on numpy arrays or on plain ints alike (``&`` of comparisons), so the vectorised
    and the pure-Python walk of `first_crossing` apply the same expression.
    """
    live = need > 0
    return live & (wins_a >= need), live & (n_discordant - wins_a >= need)


def first_crossing(a: Sequence[bool] | Any, b: Sequence[bool] | Any,
                   boundary: Sequence[int] | Any) -> tuple[int | None, Decision, int, int]:
    """Lai's stopping rule on one path of paired outcomes: the one implementation.

    Pair i is discordant when a[i] != b[i]; after the n-th discordant pair, with w wins for one
    side, the test stops for that side when boundary[n-1] > 0 and w >= boundary[n-1]. Concordant
    pairs use budget but cannot stop the test. The stopping condition is written once
    (`_stops`); numpy arrays (compare's paths, up to many thousand pairs) are walked with
    cumulative sums, anything else (a session's lists) pair by pair, without importing numpy.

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

    Raises
    ------
    ValueError
        The paths are not one-dimensional, are empty or of different lengths, or the boundary
        covers fewer pairs than the path's discordant ones (the same message on both walks).
    """
    if type(a).__module__ == "numpy" and type(b).__module__ == "numpy":
        return _first_crossing_arrays(a, b, boundary)  # compare's long paths: the walk in numpy
    xa, xb, k = outcome_list(a, "a"), outcome_list(b, "b"), _as_list(boundary)
    if not xa or len(xa) != len(xb):
        raise ValueError(f"first_crossing needs two paths of equal length >= 1, got {len(xa)} and {len(xb)}")
    discordant = sum(ai != bi for ai, bi in zip(xa, xb))
    if discordant > len(k):  # checked before the walk, as the array walk does
        raise ValueError(f"the boundary covers {len(k)} discordant pairs, the path has {discordant}")
    n_d = w_a = 0
    for i, (ai, bi) in enumerate(zip(xa, xb)):
        if ai == bi:
            continue  # concordant: uses budget, cannot stop the test
        n_d += 1
        w_a += ai
        stop_a, stop_b = _stops(n_d, w_a, int(k[n_d - 1]))
        if stop_a or stop_b:
            return i, (A_BETTER if stop_a else B_BETTER), n_d, w_a
    return None, UNDECIDED, n_d, w_a


def _first_crossing_arrays(a: Any, b: Any, boundary: Any) -> tuple[int | None, Decision, int, int]:
    """`first_crossing` on numpy arrays: cumulative counts over the path, then `_stops` elementwise."""
    import numpy as np

    a, b = np.asarray(a, dtype=bool), np.asarray(b, dtype=bool)
    if a.ndim != 1 or b.ndim != 1:
        raise ValueError("a must be one-dimensional (an item is itself a sequence)" if a.ndim != 1
                         else "b must be one-dimensional (an item is itself a sequence)")
    if len(a) == 0 or len(a) != len(b):
        raise ValueError(f"first_crossing needs two paths of equal length >= 1, got {len(a)} and {len(b)}")
    at = np.flatnonzero(a != b)  # index of the j-th discordant pair
    if len(at) == 0:
        return None, UNDECIDED, 0, 0
    wins = np.cumsum(a[at])  # A's wins after it
    n_d = np.arange(1, len(at) + 1)
    if len(at) > len(boundary):
        raise ValueError(f"the boundary covers {len(boundary)} discordant pairs, the path has {len(at)}")
    stop_a, stop_b = _stops(n_d, wins, np.asarray(boundary, dtype=np.int64)[: len(at)])
    hit = stop_a | stop_b
    if hit.any():
        j = int(np.argmax(hit))
        return int(at[j]), (A_BETTER if stop_a[j] else B_BETTER), j + 1, int(wins[j])
    return None, UNDECIDED, len(at), int(wins[-1])
