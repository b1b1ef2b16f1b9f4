"""Edge cases of Lai's stopping rule on a path (lbmstats/stopping_rule.py), on both of its walks.

The rule's agreement with LaiTest and with sequential_family's vectorised runner on random paths is
in tests/test_lai.py and tests/session/test_session_state.py; here: the inputs it must refuse, the
same way whether it walks numpy arrays or lists.
"""

from __future__ import annotations

import numpy as np
import pytest

from lbmstats.dependence import pair_dependences
from lbmstats.session.state import sequential_pair_test
from lbmstats.stopping_rule import first_crossing, outcome_list


def _both(a, b, k):
    """first_crossing on numpy arrays and on lists: (result or error message) of each."""
    out = []
    for args in ((np.asarray(a), np.asarray(b), np.asarray(k)), (list(a), list(b), list(k))):
        try:
            out.append(first_crossing(*args))
        except ValueError as e:
            out.append(str(e))
    return out


def test_a_boundary_shorter_than_the_discordant_pairs_is_refused_by_both_walks():
    got = _both([True] * 3, [False] * 3, [1, 2])  # would stop at the first pair, but 3 > 2 discordant
    assert got[0] == got[1] == "the boundary covers 2 discordant pairs, the path has 3"
    with pytest.raises(ValueError, match="the path has 3"):
        sequential_pair_test(np.array([True] * 3), np.array([False] * 3), np.array([1, 2]))
    # concordant pairs need no boundary entry
    assert _both([True, True, False], [True, False, False], [1]) == [(1, "a>b", 1, 1)] * 2


@pytest.mark.parametrize("a,b,k,want", [
    ([False, True], [False, True], [1, 1], (None, "undecided", 0, 0)),  # no discordant pair
    ([True], [False], [0], (None, "undecided", 1, 1)),  # n_max = 1, no stop possible
    ([False], [True], [1], (0, "b>a", 1, 0)),
    ([True, False, True], [False, True, False], [0, 0, 2], (2, "a>b", 3, 2)),
    ([True, False, False], [False, True, True], [0, 0, 0], (None, "undecided", 3, 1)),
])
def test_small_paths_on_both_walks(a, b, k, want):
    assert _both(a, b, k) == [want, want]


def test_paths_that_are_not_one_dimensional_are_refused():
    x = np.array([[1, 0]] * 3, dtype=bool)
    with pytest.raises(ValueError, match="one-dimensional"):
        sequential_pair_test(x[:, [0]], x[:, [1]], [1, 1, 1])  # (n, 1) columns: every item would read True
    with pytest.raises(ValueError, match="one-dimensional"):
        first_crossing(x[:, [0]], x[:, [1]], np.array([1, 1, 1]))
    with pytest.raises(ValueError, match="one-dimensional"):
        first_crossing(x[:, [0]].tolist(), x[:, 1].tolist(), [1, 1, 1])
    with pytest.raises(ValueError, match="1-d"):
        outcome_list("101")
    assert sequential_pair_test(x[:, 0], x[:, 1], [1, 1, 1]).decision == "a>b"


@pytest.mark.parametrize("exact", [False, True])
def test_dependence_tables_of_lists_equal_those_of_arrays(exact):
    """The session passes lists, compare numpy arrays: the same 2x2 tables and p-values."""
    rng = np.random.default_rng(3)
    pairs = [(rng.random(n) < pa, rng.random(n) < pb)
             for n, pa, pb in ((1, 0.5, 0.5), (7, 0.9, 0.1), (40, 0.3, 0.6), (200, 0.5, 0.5), (0, 0.5, 0.5))]
    arrays = pair_dependences(pairs, exact=exact)
    lists = pair_dependences([(a.tolist(), b.tolist()) for a, b in pairs], exact=exact)
    assert arrays == lists
    assert any(d.n10 != d.n01 for d in lists)  # the tables are not symmetric: a swap would show
