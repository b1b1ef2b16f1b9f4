"""Checks of the core's numeric arguments, written once (lbmstats.lai, lbmstats.posteriors).

Each check returns the value in its plain Python (or numpy bool) form, or raises ValueError with
one line naming the argument and repeating the bad value: ``<name> must be <what>, got <value>``.
Booleans are never numbers here (True is not a count of 1); numpy integers and floats are.
"""

from __future__ import annotations

import math
import numbers
from typing import Any

import numpy as np
import numpy.typing as npt

__all__ = ["as_bool", "as_bool_array", "as_int", "as_level", "as_number_in", "as_probability"]


def as_int(value: Any, name: str, *, minimum: int = 0, whole_floats: bool = False,
           must: str | None = None) -> int:
    """`value` as an int >= `minimum`.

    Parameters
    ----------
    value : Any
        An integer (Python or numpy; not a bool). With `whole_floats`, a finite float equal to an
        integer (3.0, e.g. from a pandas sum) is accepted too.
    name : str
        The argument's name, for the message.
    minimum : int
        The least value allowed.
    whole_floats : bool
        Accept floats that are whole numbers.
    must : str, optional
        What the message says the value must be; default "a non-negative integer" (minimum 0)
        or "an integer >= <minimum>".

    Returns
    -------
    int
        The value as a Python int.

    Raises
    ------
    ValueError
        If `value` is a bool, not an integer (or, with `whole_floats`, not a finite whole float),
        or below `minimum`: ``<name> must be <must>, got <value>``.
    """
    if must is None:
        must = "a non-negative integer" if minimum == 0 else f"an integer >= {minimum}"
    if isinstance(value, bool) or not isinstance(value, numbers.Integral):
        if not (whole_floats and isinstance(value, (float, np.floating)) and math.isfinite(value)
                and value == int(value)):
            raise ValueError(f"{name} must be {must}, got {value!r}")
    out = int(value)
    if out < minimum:
        raise ValueError(f"{name} must be {must}, got {value!r}")
    return out


def as_number_in(value: Any, name: str, low: float, high: float, *, closed: bool, must: str) -> float:
    """`value` (a real number, not a bool) as a float in [low, high] (`closed`) or (low, high).

    NaN is never in range. The message is ``<name> must be <must>, got <value>``.

    Parameters
    ----------
    value : Any
        A real number (Python or numpy; not a bool).
    name : str
        The argument's name, for the message.
    low, high : float
        The ends of the allowed range.
    closed : bool
        True: the range is [low, high]; False: (low, high).
    must : str
        What the message says the value must be.

    Returns
    -------
    float
        The value as a Python float.

    Raises
    ------
    ValueError
        If `value` is a bool, not a real number, too large for a float, NaN or outside the range.
    """
    if isinstance(value, bool) or not isinstance(value, numbers.Real):
        raise ValueError(f"{name} must be {must}, got {value!r}")
    try:
        v = float(value)
    except OverflowError:  # an int beyond the float range is outside any finite [low, high]
        raise ValueError(f"{name} must be {must}, got {value!r}") from None
    inside = low <= v <= high if closed else low < v < high
    if not inside:
        raise ValueError(f"{name} must be {must}, got {value!r}")
    return v


def as_probability(p: Any, name: str) -> float:
    """`p` as a probability, a float in [0, 1].

    Parameters
    ----------
    p : Any
        A real number (not a bool).
    name : str
        The argument's name, for the message.

    Returns
    -------
    float
        `p` as a float in the closed interval [0, 1].

    Raises
    ------
    ValueError
        If `p` is a bool, not a real number, NaN or outside [0, 1].
    """
    return as_number_in(p, name, 0.0, 1.0, closed=True, must="a probability in [0, 1]")


def as_level(level: Any) -> float:
    """A credible interval's level: anything float() reads, strictly between 0 and 1.

    Parameters
    ----------
    level : Any
        The posterior probability the interval is to hold (e.g. 0.95).

    Returns
    -------
    float
        The level as a float in the open interval (0, 1).

    Raises
    ------
    ValueError
        If float() cannot read `level` or it is not strictly between 0 and 1 (NaN included).
    """
    try:
        lv = float(level)
    except (TypeError, ValueError):
        raise ValueError(f"interval level must be a number in (0, 1), got {level!r}") from None
    if not 0.0 < lv < 1.0:
        raise ValueError(f"interval level must be in (0, 1), got {level!r}")
    return lv


def as_bool(x: Any, name: str) -> bool:
    """One outcome: a bool (Python or numpy) or the number 0 or 1.

    Parameters
    ----------
    x : Any
        A rollout outcome: True/False (Python or numpy) or a real number equal to 0 or 1.
    name : str
        The outcome's name, for the message.

    Returns
    -------
    bool
        The outcome (True for success, 1).

    Raises
    ------
    ValueError
        If `x` is neither a bool nor a number equal to 0 or 1.
    """
    if isinstance(x, (bool, np.bool_)):
        return bool(x)
    if isinstance(x, numbers.Real) and x in (0, 1):
        return bool(x)
    raise ValueError(f"{name} = {x!r} is not boolean-like (expected 0/1 or True/False)")


def as_bool_array(x: Any, name: str) -> npt.NDArray[np.bool_]:
    """A 1-D sequence of outcomes (bools or the numbers 0/1) as a bool array.

    Parameters
    ----------
    x : Any
        A 1-D sequence of rollout outcomes: bools, or integers/floats/objects equal to 0 or 1.
    name : str
        The sequence's name, for the message.

    Returns
    -------
    numpy.ndarray of bool
        The outcomes (True for success); a bool array is returned as it is.

    Raises
    ------
    ValueError
        If `x` is not 1-D, has a dtype other than bool, integer, float or object, or holds an
        entry that is not boolean-like; the message names the first bad entry as ``<name>[j]``.
    """
    arr = np.asarray(x)
    if arr.ndim != 1:
        raise ValueError(f"{name} must be a 1-D sequence of 0/1 outcomes, got shape {arr.shape}")
    if arr.dtype == np.bool_:
        return arr
    if arr.dtype.kind in "iuf":
        bad = (arr != 0) & (arr != 1)
        if bad.any():
            j = int(np.argmax(bad))
            raise ValueError(
                f"{name}[{j}] = {arr[j].item()!r} is not boolean-like (expected 0/1 or True/False)")
        ones: npt.NDArray[np.bool_] = arr == 1
        return ones
    if arr.dtype.kind == "O":
        return np.array([as_bool(v, f"{name}[{j}]") for j, v in enumerate(arr)], dtype=bool)
    raise ValueError(f"{name} has dtype {arr.dtype}; expected 0/1 or True/False outcomes")
