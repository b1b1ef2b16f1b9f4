"""The shared argument checks (lbmstats.validation): what passes, and the one-line messages that
lbmstats.lai and lbmstats.posteriors have always given."""

import numpy as np
import pytest

from lbmstats.validation import as_bool, as_bool_array, as_int, as_level, as_number_in, as_probability


def test_as_int_accepts_integers_and_optionally_whole_floats():
    assert as_int(3, "n") == 3 and type(as_int(np.int64(3), "n")) is int
    assert as_int(3.0, "n", whole_floats=True) == 3
    assert as_int(np.float64(2.0), "n", whole_floats=True) == 2
    for bad in (True, 1.5, "3", None, float("nan"), float("inf")):
        with pytest.raises(ValueError, match=r"^n must be a non-negative integer, got "):
            as_int(bad, "n", whole_floats=True)
    with pytest.raises(ValueError, match=r"^n must be a non-negative integer, got 3\.0$"):
        as_int(3.0, "n")
    with pytest.raises(ValueError, match=r"^n must be a non-negative integer, got -1$"):
        as_int(-1, "n")
    # a negative whole float is no count either (posteriors used to let -3.0 through)
    with pytest.raises(ValueError, match=r"^n must be a non-negative integer, got -3\.0$"):
        as_int(-3.0, "n", whole_floats=True)
    with pytest.raises(ValueError, match=r"^n_max must be an integer >= 1, got 0$"):
        as_int(0, "n_max", minimum=1)
    with pytest.raises(ValueError, match=r"^m must be positive integers, got 0$"):
        as_int(0, "m", minimum=1, must="positive integers")


def test_as_number_in_and_probability():
    assert as_number_in(np.float32(0.5), "alpha", 0, 1, closed=False, must="x") == 0.5
    for bad in (0, 1, True, float("nan"), "0.5", None):
        with pytest.raises(ValueError, match=r"^alpha must be a number with 0 < alpha < 1, got "):
            as_number_in(bad, "alpha", 0, 1, closed=False, must="a number with 0 < alpha < 1")
    assert as_probability(0, "p") == 0.0 and as_probability(1, "p") == 1.0
    for bad in (-0.1, 1.1, float("nan"), False):
        with pytest.raises(ValueError, match=r"^p must be a probability in \[0, 1\], got "):
            as_probability(bad, "p")


def test_as_level():
    assert as_level(0.9) == 0.9 and as_level("0.5") == 0.5
    with pytest.raises(ValueError, match=r"^interval level must be a number in \(0, 1\), got 'x'$"):
        as_level("x")
    for bad in (0.0, 1.0, -0.1):
        with pytest.raises(ValueError, match=r"^interval level must be in \(0, 1\), got "):
            as_level(bad)


def test_as_bool_and_arrays():
    assert as_bool(np.bool_(True), "a") is True and as_bool(0, "a") is False
    with pytest.raises(ValueError, match=r"^a = 2 is not boolean-like"):
        as_bool(2, "a")
    np.testing.assert_array_equal(as_bool_array([1, 0, 1.0], "xa"), [True, False, True])
    np.testing.assert_array_equal(as_bool_array(np.array([True, 1], dtype=object), "xa"), [True, True])
    with pytest.raises(ValueError, match=r"^xa\[2\] = 2 is not boolean-like"):
        as_bool_array([1, 0, 2], "xa")
    with pytest.raises(ValueError, match=r"^xb\[1\] = None is not boolean-like"):
        as_bool_array([1, None], "xb")
    with pytest.raises(ValueError, match="has dtype"):
        as_bool_array(["1"], "xa")
    with pytest.raises(ValueError, match="1-D"):
        as_bool_array(np.zeros((2, 2)), "xa")


def test_lai_and_posteriors_give_these_messages():
    from lbmstats.lai import LaiTest
    from lbmstats.posteriors import BetaPosterior, tc_support

    with pytest.raises(ValueError, match=r"^n_max must be an integer >= 1, got 0$"):
        LaiTest(0)
    with pytest.raises(ValueError, match=r"^alpha must be a number with 0 < alpha < 1, got 1\.5$"):
        LaiTest(10, alpha=1.5)
    with pytest.raises(ValueError, match=r"^successes must be a non-negative integer, got -3\.0$"):
        BetaPosterior(-3.0, 5)
    with pytest.raises(ValueError, match=r"^n_milestones must be positive integers, got .*2\.5"):
        tc_support([2.5])
    with pytest.raises(ValueError, match=r"^seed must be a non-negative integer, got -1$"):
        BetaPosterior(1, 2).rvs(3, seed=-1)
