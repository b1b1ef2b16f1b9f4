"""Lai (1988) sequential paired test of "policy A succeeds more often than policy B", exactly calibrated.

The test
--------
Trials are paired (A and B run on the same initial condition).  Only *discordant* pairs (exactly one
policy succeeds) carry information.  After ``n`` discordant pairs of which ``w`` favour A, the test
stops and declares ``"a>b"`` as soon as ``w/n > 1/2`` and ``n * KL(w/n || 1/2) >= g(c * n)``, and
``"b>a"`` symmetrically (``n - w`` in place of ``w``).  Concordant pairs consume budget but do not move
the state.  If ``n_max`` pairs are used without a decision the result is ``"undecided"``.  ``KL`` is the
Bernoulli Kullback-Leibler divergence in nats and ``g(t) = h(t)^2 / (2 t)`` is Lai's boundary for
Brownian motion, with his piecewise approximation of ``h`` (see :func:`lai_h`).

Because ``n * KL(w/n || 1/2)`` increases in ``w`` for ``w > n/2``, for a given ``c`` the rejection
region at ``n`` discordant pairs is ``w >= k*(n)`` (and ``n - w >= k*(n)``); ``k*`` is the ``boundary``.

Calibration: the null
---------------------
The decision depends only on the sequence of discordant-pair directions and on how many discordant
pairs arrive within ``n_max`` pairs.  Let ``f_a(d)`` be the first-passage law of the discordant walk
with fair directions (P(declare "a>b" exactly at the d-th discordant pair)) and ``F_a(m) =
sum_{d <= m} f_a(d)``, nondecreasing in m.  If, independently of the directions, the number ``D`` of
discordant pairs among the ``n_max`` pairs has some law, P(declare "a>b") = E[F_a(D)].  Two nulls:

* ``null="independent"`` (default): equal policies with independent outcomes within a pair (A, B ~
  Bernoulli(p), possibly a different p per trial).  Pair i is discordant w.p. r_i = 2 p_i (1 - p_i)
  <= 1/2 and then a fair coin, so D is stochastically below Binomial(n_max, 1/2) and, F_a being
  nondecreasing, the worst case is p = 1/2: P(declare "a>b") = sum_d f_a(d) P(Bin(n_max, 1/2) >= d)
  (:func:`null_errors_for_boundary`).  This is the pair-level null of the paper.
* ``null="discordant"``: every pair discordant (D = n_max, the largest possible), the worst case
  over *any* within-pair dependence (e.g. negatively correlated outcomes, where r can exceed 1/2),
  as long as a discordant pair is a fair coin.  More conservative.

Both are computed exactly by a dynamic program over (discordant count, wins), O(n_max^1.5) for
Lai's boundaries (compiled with numba for large n_max, see :mod:`lbmstats._lai_dp`), up to float
rounding (~1e-15 relative).  The calibration checks the constraint on a rigorous upper bound
(``LaiCalibration.type_one_error_bound``): worst-case rounding plus the terms it leaves out (the
binomial tail beyond 1e-40 under the independent null, edge states below 1e-40), see
:func:`_null_errors_bounded`.

``mode="strict"`` (default) requires P(declare any side) <= alpha (each side <= alpha/2);
``mode="per-direction"`` requires each side <= alpha (total up to 2*alpha), which is the convention of
some other tools.  The calibrated ``c`` is the supremum of the feasible set of ``c``:

* As ``c`` grows, ``g(c n)`` shrinks and rejecting states are added, *except* at the two points where
  Lai's approximation of ``h`` jumps upwards (t = 0.01 and t = 0.1): there a few states leave the
  region again, so the error is monotone in ``c`` only between consecutive "drop points"
  ``{0.01/n, 0.1/n}``.  We therefore (1) bisect on ``c`` to find a crossing (feasible ``lo1``,
  infeasible ``hi1``), (2) certify it with the monotone envelope ``G(t) = sup_{t' >= t} g(t')``: its
  region at ``c`` is contained in the true region at every ``c' >= c``, so if it is infeasible at
  ``hi1`` no larger ``c`` is feasible (the common case).  (3) Otherwise we find the least ``c_b`` whose
  envelope region is infeasible, scan the monotone segments downwards from ``c_b`` and bisect inside
  the highest segment that starts feasible.  The result is the exact supremum, to ~1e-13 relative.
* The supremum itself is not attained (at it one more state enters and the error exceeds the target).
  ``LaiCalibration.c`` is the largest value found *inside* the feasible interval (within ~1e-13 of
  ``c_sup``) and ``boundary`` is the rejection region of that whole interval; ``boundary`` is the
  object that defines the test.  ``c_sup`` is reported too.
* If alpha is so small that not a single state can be made rejecting (e.g. ``n_max=3, alpha=0.001``),
  the boundary is all zeros: the test never rejects and always ends "undecided".  This is not an error.
  Conversely, if every ``w > n/2`` may reject (only possible in per-direction mode with alpha >= 1/2),
  ``c`` is ``inf``.
* The envelope certificate and the monotone segments only use *region containment*: a path that
  enters region R within n_max pairs also enters any R' containing R, so P(declare any side) is
  nondecreasing under containment for every null (pathwise).  Regions are symmetric and both nulls
  give fair directions, so each side is half the total and per-direction feasibility is monotone
  too.  Hence the search is exact under either null.

Calibrations are cached in memory (``functools.lru_cache``) and on disk (see
:mod:`lbmstats.calibration_cache`; the type-I error is recomputed from a cached boundary on load).
"""

from __future__ import annotations

import functools
import math
import sys
from dataclasses import dataclass
from typing import Any, Final, cast

import numpy as np
import numpy.typing as npt
from scipy import stats
from scipy.special import xlogy

from lbmstats import calibration_cache
from lbmstats.stopping_rule import first_crossing
from lbmstats.validation import as_bool, as_bool_array, as_int, as_number_in, as_probability
from lbmstats.vocabulary import A_BETTER, B_BETTER, DECISIONS, MODES, NULLS, UNDECIDED, Decision, Mode, Null

__all__ = [
    "DECISIONS",
    "LaiCalibration",
    "LaiResult",
    "LaiTest",
    "OperatingCharacteristics",
    "absorption_probabilities",
    "boundary_for_c",
    "calibrate",
    "lai_boundary",
    "lai_g",
    "lai_h",
    "null_errors_for_boundary",
    "operating_characteristics_for_boundary",
    "type_one_error_bound_for_boundary",
    "type_one_error_for_boundary",
]
# A_BETTER, B_BETTER, UNDECIDED, DECISIONS, MODES, NULLS: lbmstats.vocabulary's, importable from here too

# 2: the key holds the null (format 1 was calibrated under the all-discordant null only).
CACHE_FORMAT_VERSION: Final = 2
_CACHE_NAMESPACE: Final = "lai"
# Bracket for c: at 1e-300 essentially nothing rejects, at 1e6 every w > n/2 rejects.
_C_MIN: Final = 1e-300
_C_MAX: Final = 1e6
# Points where Lai's approximation of h jumps upwards (so g jumps up and states leave the region).
_UPWARD_JUMPS: Final = (0.01, 0.1)
_BREAKPOINTS: Final = (0.01, 0.1, 0.8)
_REL_TOL: Final = 1e-13
# Calibrations from this size on take seconds (O(n_max^2) per DP): show a rich progress display.
_PROGRESS_FROM_N_MAX: Final = 2000
# The largest budget the command lines accept (`compare --n-max`, `plan --bundles`, `power --n-max`):
# a budget no live session or sim campaign needs, and plan files stay small (docs/lai.md).
N_MAX_LIMIT: Final = 10_000
# Truncations of the null DP (both added to the error bound): P(Bin(n_max, 1/2) beyond the window),
# and live states below this probability at the edge of the walk's support are dropped.
_TAIL: Final = 1e-40
_DROP: Final = 1e-40
# Absolute slack for underflow (values below 2^-1022 lose relative precision).
_TINY: Final = 1e-290
_UNIT_ROUNDOFF: Final = 2.0**-53
# DP steps x expected DP calls from which the compiled kernel beats the numpy loop.
_KERNEL_FROM_STEPS: Final = 100_000
_EXPECTED_DPS: Final = 20  # DPs of one calibration, for that choice
# From this n_max on the search starts from the calibration at n_max / 8 (see _Calibrator.crossing),
# and hands over to bisection once the bracket's regions differ at this many n or fewer.
_GUESS_FROM_N_MAX: Final = 4000
_HANDOFF_EVENTS: Final = 8


# --------------------------------------------------------------------------------------------------
# Lai's boundary
# --------------------------------------------------------------------------------------------------
def lai_h(t: npt.ArrayLike) -> npt.NDArray[np.float64]:
    """Lai's (1988) piecewise approximation of the Brownian-motion boundary ``h(t)``, t > 0.

    Parameters
    ----------
    t : array_like of float
        The time argument ``t = c * n`` (c: Lai's constant, n: discordant pairs so far), >= 0.

    Returns
    -------
    numpy.ndarray of float
        ``h(t) = sqrt(2 t g(t))``, elementwise (see :func:`lai_g` for the pieces).

    Raises
    ------
    ValueError
        If any t is negative or NaN.
    """
    ta = np.asarray(t, dtype=float)
    return np.sqrt(2.0 * ta * lai_g(ta))


def lai_g(t: npt.ArrayLike) -> npt.NDArray[np.float64]:
    """``g(t) = h(t)^2 / (2 t)``: the threshold for ``n * KL`` at time ``t = c * n``.

    Pieces of h: t < 0.01: sqrt(t (2 ln(1/t) + ln ln(1/t) - ln 4pi - 3 exp(-0.016/sqrt t)));
    0.01 <= t < 0.1: 0.39 - 0.015/sqrt t;  0.1 <= t < 0.8: exp(-0.69 t - 1);
    t >= 0.8: (1/4) sqrt(2/pi) (t^-1/2 - 5/(48 pi) t^-5/2).  ``g(0) = inf``.

    Parameters
    ----------
    t : array_like of float
        The time argument ``t = c * n`` (c: Lai's constant, n: discordant pairs so far), >= 0.

    Returns
    -------
    numpy.ndarray of float
        ``g(t)``, elementwise: the test declares a side after n discordant pairs once
        ``n * KL(w/n || 1/2) >= g(c n)`` (KL in nats, w the side's wins, w/n > 1/2).

    Raises
    ------
    ValueError
        If any t is negative or NaN.
    """
    ta = np.asarray(t, dtype=float)
    if np.any(~(ta >= 0)):
        raise ValueError("lai_g needs t >= 0")
    out = np.empty_like(ta)
    with np.errstate(divide="ignore", invalid="ignore", over="ignore"):
        m1 = ta < 0.01
        t1 = ta[m1]
        log_inv = -np.log(t1)
        # h^2/(2t) written without the factor t, so it stays finite for tiny t.
        g1 = 0.5 * (2.0 * log_inv + np.log(log_inv) - math.log(4 * math.pi)
                    - 3.0 * np.exp(-0.016 / np.sqrt(t1)))
        out[m1] = np.where(t1 == 0, np.inf, g1)
        m2 = (ta >= 0.01) & (ta < 0.1)
        h2 = 0.39 - 0.015 / np.sqrt(ta[m2])
        out[m2] = h2 * h2 / (2.0 * ta[m2])
        m3 = (ta >= 0.1) & (ta < 0.8)
        h3 = np.exp(-0.69 * ta[m3] - 1.0)
        out[m3] = h3 * h3 / (2.0 * ta[m3])
        m4 = ta >= 0.8
        t4 = ta[m4]
        h4 = 0.25 * math.sqrt(2.0 / math.pi) * (t4**-0.5 - 5.0 / (48.0 * math.pi) * t4**-2.5)
        out[m4] = h4 * h4 / (2.0 * t4)
    return out


def _g_upper_envelope(t: npt.NDArray[np.float64]) -> npt.NDArray[np.float64]:
    """``G(t) = sup_{t' >= t} g(t')``: g is decreasing on each piece, so only piece starts matter."""
    out = lai_g(t)
    for b in _BREAKPOINTS:
        gb = float(lai_g(b))
        out = np.where(t < b, np.maximum(out, gb), out)
    return out


def _kl_stat(n: npt.NDArray[np.int64], w: npt.NDArray[np.float64]) -> npt.NDArray[np.floating[Any]]:
    """``n * KL(w/n || 1/2)`` in nats (0 log 0 = 0)."""
    return xlogy(w, 2.0 * w / n) + xlogy(n - w, 2.0 * (n - w) / n)


def _boundary_from_threshold(thr: np.ndarray, n: np.ndarray | None = None) -> np.ndarray:
    """Least ``w > n/2`` with ``n KL(w/n||1/2) >= thr`` for n = 1..len(thr) (or the given ``n``);
    0 where none.

    Integer bisection, started inside the bracket given by chi^2 >= KL >= Pinsker
    (4 x^2/n >= n KL >= 2 x^2/n, x = w - n/2), each end checked with the computed statistic; the
    statistic is increasing in w, so the result is the same as from the full range.
    """
    if n is None:
        n = np.arange(1, len(thr) + 1, dtype=np.int64)
    out = np.zeros(len(n), dtype=np.int64)
    ok = _kl_stat(n, n.astype(float)) >= thr
    idx = np.flatnonzero(ok)
    if idx.size == 0:
        return out
    nn, t = n[idx], thr[idx]
    half = nn // 2
    root = np.sqrt(nn * t)
    # lo: never qualifies (w = floor(n/2), or below the chi^2 bound); hi: qualifies (n, or Pinsker)
    lo = np.maximum(half, np.floor(nn / 2 + 0.5 * root * (1 - 1e-9)).astype(np.int64) - 1)
    lo = np.where((lo > half) & (_kl_stat(nn, lo.astype(float)) >= t), half, lo)
    hi = np.minimum(nn, np.ceil(nn / 2 + root * math.sqrt(0.5) * (1 + 1e-9)).astype(np.int64) + 1)
    hi = np.where((hi < nn) & ~(_kl_stat(nn, hi.astype(float)) >= t), nn, hi)
    hi = np.maximum(hi, lo + 1)
    while idx.size:
        done = hi - lo <= 1
        if done.any():
            out[idx[done]] = hi[done]
            keep = ~done
            idx, nn, t, lo, hi = idx[keep], nn[keep], t[keep], lo[keep], hi[keep]
            if not idx.size:
                break
        mid = (lo + hi) // 2
        sat = _kl_stat(nn, mid.astype(float)) >= t
        hi = np.where(sat, mid, hi)
        lo = np.where(sat, lo, mid)
    return out


def _threshold(c: float, n_max: int, envelope: bool) -> np.ndarray:
    """``g(c n)`` (or the envelope ``G(c n)``) for n = 1..n_max."""
    if c == math.inf:
        return np.zeros(n_max)
    if c == 0:
        return np.full(n_max, np.inf)
    t = c * np.arange(1, n_max + 1, dtype=float)
    return _g_upper_envelope(t) if envelope else lai_g(t)


def boundary_for_c(c: float, n_max: int, *, envelope: bool = False) -> np.ndarray:
    """``k*(n)`` for n = 1..n_max at constant ``c`` (0 = no rejection at n).

    ``envelope=True`` uses the monotone upper envelope of g instead (a subset of the region, used
    only to bound the calibration).  ``c = 0`` never rejects, ``c = inf`` rejects every w > n/2.

    Parameters
    ----------
    c : float
        Lai's constant, >= 0 (``math.inf`` allowed); a larger c lowers the threshold ``g(c n)``
        and (away from the drop points of g) enlarges the rejection region.
    n_max : int
        The budget of pairs: the boundary covers n = 1..n_max discordant pairs.
    envelope : bool
        Use the monotone upper envelope ``G(t) = sup_{t' >= t} g(t')`` instead of g.

    Returns
    -------
    numpy.ndarray of int
        ``k*(n)``, n = 1..n_max: the least number of wins w > n/2 with
        ``n * KL(w/n || 1/2) >= g(c n)`` (``G(c n)`` with `envelope`), or 0 where no w <= n
        qualifies.

    Raises
    ------
    ValueError
        If c is negative or NaN (from :func:`lai_g`).
    """
    return _boundary_from_threshold(_threshold(c, n_max, envelope))


class _Boundaries:
    """``boundary_for_c`` for one n_max, reusing the last region: an entry k*(n) stays while
    ``stat(n, k - 1) < g(c n) <= stat(n, k)`` (or ``stat(n, n) < g(c n)`` for k = 0), so only the n
    whose k* changes are recomputed.  Same result as :func:`boundary_for_c`."""

    def __init__(self, n_max: int, envelope: bool) -> None:
        self.n_max, self.envelope = n_max, envelope
        self.n = np.arange(1, n_max + 1, dtype=np.int64)
        self.k: np.ndarray | None = None

    def _stats(self, n: np.ndarray, k: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        at = _kl_stat(n, np.where(k > 0, k, n).astype(float))
        below = np.where((k > 0) & (k - 1 > n // 2), _kl_stat(n, (k - 1).astype(float)), -np.inf)
        return at, below

    def __call__(self, c: float) -> np.ndarray:
        thr = _threshold(c, self.n_max, self.envelope)
        if self.k is None:
            k = _boundary_from_threshold(thr, self.n)
            self.k = k
            self.at, self.below = self._stats(self.n, k)
            return k.copy()
        k = self.k
        keep = np.where(k > 0, (self.below < thr) & (thr <= self.at), self.at < thr)
        redo = np.flatnonzero(~keep)
        if redo.size:
            k = k.copy()
            n = self.n[redo]
            k[redo] = _boundary_from_threshold(thr[redo], n)
            at, below = self._stats(n, k[redo])
            self.at, self.below = self.at.copy(), self.below.copy()
            self.at[redo], self.below[redo] = at, below
            self.k = k
        return k.copy()


# --------------------------------------------------------------------------------------------------
# Exact dynamic programs
# --------------------------------------------------------------------------------------------------
def absorption_probabilities(boundary: np.ndarray, q: float) -> tuple[np.ndarray, np.ndarray]:
    """Exact first-passage probabilities of the discordant-pair walk.

    Each discordant pair favours A with probability ``q``.  Returns ``(f_a, f_b)`` where ``f_a[d-1]``
    is the probability that the test declares "a>b" exactly at the d-th discordant pair (having not
    stopped before), for d = 1..len(boundary); likewise ``f_b``.  Cost O(len(boundary)^1.5) for
    Lai's boundaries (the live support has width O(sqrt(d))), O(len(boundary)^2) at worst.

    Parameters
    ----------
    boundary : numpy.ndarray of int
        The rejection region: ``boundary[n-1] = k*(n)``, the discordant wins one side needs after
        n discordant pairs to be declared better (0 = no rejection at n); its length is n_max.
    q : float
        The probability that a discordant pair favours A (1/2 under either null).

    Returns
    -------
    f_a, f_b : numpy.ndarray of float
        ``f_a[d-1]`` = P(declare "a>b" exactly at the d-th discordant pair), d = 1..len(boundary);
        likewise ``f_b`` for "b>a". Their sums are the probabilities of each decision within
        len(boundary) discordant pairs.
    """
    boundary = np.ascontiguousarray(boundary, dtype=np.int64)
    f_a, f_b, _, _ = _absorb(boundary, float(q), len(boundary), 0.0)
    return f_a, f_b


def _absorb(boundary: np.ndarray, q: float, d_stop: int, drop_below: float,
            calls: int = 1) -> tuple[np.ndarray, np.ndarray, float, int]:
    """The walk's DP with the optional cut-offs of :func:`lbmstats._lai_dp.absorb` (same result).

    The compiled kernel pays about a second of import and load once per process; below
    ``_KERNEL_FROM_STEPS`` (steps times expected calls) the numpy loop is cheaper.
    """
    steps = min(d_stop, len(boundary))
    if steps * calls >= _KERNEL_FROM_STEPS or "lbmstats._lai_dp" in sys.modules:
        from lbmstats import _lai_dp

        f_a, f_b, dropped, taken = _lai_dp.absorb(boundary, q, steps, drop_below)
        return f_a, f_b, float(dropped), int(taken)
    return _absorb_numpy(boundary, q, steps, drop_below)


def _absorb_numpy(boundary: np.ndarray, q: float, d_stop: int,
                  drop_below: float) -> tuple[np.ndarray, np.ndarray, float, int]:
    """numpy version of :func:`lbmstats._lai_dp.absorb` (identical floating-point operations)."""
    n_max = len(boundary)
    f_a = np.zeros(n_max)
    f_b = np.zeros(n_max)
    # state[w] = P(not stopped, w wins for A) after d discordant pairs; lo..hi is its support.
    state = np.zeros(n_max + 2)
    state[0] = 1.0
    lo, hi = 0, 0
    p = 1.0 - q
    dropped, steps = 0.0, 0
    ks = boundary.tolist()
    for d in range(1, d_stop + 1):
        if hi < lo:  # every path has stopped
            break
        steps = d
        seg = state[lo : hi + 1].copy()
        state[lo : hi + 2] = 0.0
        state[lo : hi + 1] += p * seg
        state[lo + 1 : hi + 2] += q * seg
        hi += 1
        k = ks[d - 1]
        if k > 0:
            if hi >= k:
                f_a[d - 1] = state[k : hi + 1].sum()
                state[k : hi + 1] = 0.0
                hi = k - 1
            j = d - k  # B declared when d - w >= k, i.e. w <= d - k
            if lo <= j:
                f_b[d - 1] = state[lo : j + 1].sum()
                state[lo : j + 1] = 0.0
                lo = j + 1
        if drop_below > 0.0:
            while lo <= hi and state[lo] < drop_below:
                dropped += state[lo]
                state[lo] = 0.0
                lo += 1
            while hi >= lo and state[hi] < drop_below:
                dropped += state[hi]
                state[hi] = 0.0
                hi -= 1
    return f_a, f_b, dropped, steps


def _gamma(m: float) -> float:
    """Higham's gamma_m = m u / (1 - m u): a product or sum of m roundings of positive numbers is
    within relative gamma_m of its exact value (u = 2^-53, round to nearest)."""
    mu = m * _UNIT_ROUNDOFF
    return mu / (1.0 - mu)


@functools.lru_cache(maxsize=32)
def _half_binomial_survival(n: int) -> tuple[int, int, np.ndarray, float]:
    """``(j0, j1, s, eps)``: ``s[d - j0] ~ P(Bin(n, 1/2) >= d) - P(Bin(n, 1/2) > j1)`` for
    d = j0..j1, with relative error at most ``eps`` (rigorous), where ``P(Bin < j0)`` and
    ``P(Bin > j1)`` are each at most ``_TAIL`` (Hoeffding: P(X - n/2 >= t) <= exp(-2 t^2 / n)).

    The pmf at the mode is exact (n < 5000) or from the Stirling series with its remainder bound,
    the rest from the ratio recursion pmf(j+1) = pmf(j) (n-j)/(j+1): every operation is on positive
    numbers, so each rounding only adds to a relative error bound.
    """
    t = math.sqrt(n * math.log(1.0 / _TAIL) / 2.0)
    j0, j1 = max(0, math.floor(n / 2 - t)), min(n, math.ceil(n / 2 + t))
    m = n // 2
    if n < 5000:  # exact: Python's int / int is correctly rounded
        mode, eps_mode = math.comb(n, m) / (1 << n), _gamma(1)
    else:
        ne = n - (n % 2)  # even
        # ln[C(ne, ne/2) / 2^ne] = ln sqrt(2 / (pi ne)) + r(ne) - 2 r(ne/2), where by the Stirling
        # series (remainder below the first omitted term, same sign)
        # 1/(12k) - 1/(360k^3) < r(k) < 1/(12k) - 1/(360k^3) + 1/(1260k^5).
        def r_lo(k: int) -> float:
            return 1.0 / (12 * k) - 1.0 / (360 * k**3)

        def r_hi(k: int) -> float:
            return r_lo(k) + 1.0 / (1260 * k**5)

        lo, hi = r_lo(ne) - 2 * r_hi(ne // 2), r_hi(ne) - 2 * r_lo(ne // 2)
        mode = math.sqrt(2.0 / (math.pi * ne)) * math.exp(0.5 * (lo + hi))
        eps_mode = math.expm1(0.5 * (hi - lo) + 1e-15 / ne) + _gamma(16)
        if n % 2:  # pmf_n((n-1)/2) = pmf_{n-1}((n-1)/2) * n / (n + 1)
            mode = mode * (n / (n + 1))
            eps_mode += _gamma(3)
    up = np.arange(m, j1, dtype=float)  # j = m..j1-1: pmf(j+1) = pmf(j) (n-j)/(j+1)
    down = np.arange(m, j0, -1, dtype=float)  # j = m..j0+1: pmf(j-1) = pmf(j) j/(n-j+1)
    pmf_up = mode * np.cumprod((n - up) / (up + 1.0))
    pmf_down = mode * np.cumprod(down / (n - down + 1.0))
    pmf = np.concatenate([pmf_down[::-1], [mode], pmf_up])  # j = j0..j1
    s = np.cumsum(pmf[::-1])[::-1]
    steps = max(m - j0, j1 - m)
    eps = eps_mode + _gamma(2 * steps + 2 + (j1 - j0 + 1))
    s.setflags(write=False)
    return j0, j1, s, eps


@dataclass(frozen=True)
class _NullErrors:
    """Null probabilities of declaring each side: point values (exact up to float rounding and a
    truncation below ``_TAIL``) and rigorous upper bounds (rounding and truncation included)."""

    p_a: float
    p_b: float
    upper_a: float
    upper_b: float
    upper_total: float


def _null_errors_bounded(boundary: np.ndarray, null: Null, calls: int = 1) -> _NullErrors:
    """Type-I error of ``boundary`` under ``null``, with a rigorous upper bound.

    ``null="discordant"``: every pair discordant, P(declare a>b) = sum_d f_a(d).
    ``null="independent"``: D ~ Bin(n_max, 1/2) discordant pairs, P = sum_d f_a(d) P(D >= d).  The
    DP stops at d = j1 (P(D > j1) <= _TAIL, so later absorptions add at most _TAIL) and uses
    P(D >= d) <= 1 below j0.  Both nulls drop edge states below ``_DROP`` (their mass is added to
    the bound).  Rounding: every DP value is a sum of products of positive numbers, so after
    ``steps`` steps it is within relative gamma(3 steps + 3 n_max) of the exact value (the last
    term covers the sums of absorbed and dropped states), and the final dot product adds gamma(n).
    """
    boundary = np.ascontiguousarray(boundary, dtype=np.int64)
    n_max = len(boundary)
    if null == "discordant":
        f_a, f_b, dropped, steps = _absorb(boundary, 0.5, n_max, _DROP, calls)
        pa, pb = float(f_a.sum()), float(f_b.sum())
        rel = (1.0 + _gamma(3 * steps + 3 * n_max)) * (1.0 + _gamma(n_max))
        tail = 0.0
    else:
        j0, j1, s, eps_s = _half_binomial_survival(n_max)
        f_a, f_b, dropped, steps = _absorb(boundary, 0.5, j1, _DROP, calls)
        weight = np.ones(j1)  # d = 1..j1
        weight[max(j0, 1) - 1 :] = s[max(j0, 1) - j0 :]
        pa, pb = float(f_a[:j1] @ weight), float(f_b[:j1] @ weight)
        rel = ((1.0 + _gamma(3 * steps + 3 * n_max)) * (1.0 + _gamma(j1 + 1))
               * (1.0 + eps_s))
        # P(D > j1) inside s's window (weight <= s + tail) and absorptions after d = j1
        tail = 2.0 * _TAIL
    extra = dropped * (1.0 + _gamma(3 * n_max + 3 * steps)) + tail + _TINY
    up_a, up_b = pa * rel + extra, pb * rel + extra
    return _NullErrors(pa, pb, up_a, up_b, (pa + pb) * rel + extra)


def null_errors_for_boundary(boundary: np.ndarray, r: float = 0.5) -> tuple[float, float]:
    """Exact (P(declare a>b), P(declare b>a)) within ``len(boundary)`` pairs when each pair is,
    independently, discordant with probability ``r`` and then a fair coin.

    The d-th discordant pair arrives within n_max pairs iff Binomial(n_max, r) >= d, independently of
    the directions, so P(declare a>b) = sum_d f_a(d) P(Bin(n_max, r) >= d).  ``r = 1/2`` is equal
    policies at p = 1/2, the worst case over equal independent policies (``null="independent"``);
    ``r = 1`` is the all-discordant null.  Equals
    ``operating_characteristics_for_boundary(boundary, p, p)`` with 2p(1-p) = r.  For r = 1/2 and
    r = 1 the values are those the calibration uses (terms below 1e-40 left out).

    Parameters
    ----------
    boundary : numpy.ndarray of int
        The rejection region: ``boundary[n-1] = k*(n)``, the discordant wins one side needs after
        n discordant pairs to be declared better (0 = no rejection at n); its length is n_max.
    r : float
        The probability that a pair is discordant, in [0, 1].

    Returns
    -------
    p_a, p_b : float
        P(declare "a>b") and P(declare "b>a") within n_max = len(boundary) pairs: the test's
        type-I error on each side under this null.

    Raises
    ------
    ValueError
        If r is not a probability in [0, 1].
    """
    r = _check_prob(r, "r")
    if r in (0.5, 1.0):
        e = _null_errors_bounded(boundary, "independent" if r == 0.5 else "discordant")
        return e.p_a, e.p_b
    f_a, f_b = absorption_probabilities(boundary, 0.5)
    n_max = len(f_a)
    # survival[d-1] = P(Bin(n_max, r) >= d), d = 1..n_max
    survival = stats.binom.sf(np.arange(n_max), n_max, r)
    return float(f_a @ survival), float(f_b @ survival)


def type_one_error_for_boundary(boundary: np.ndarray,
                                null: Null = "independent") -> tuple[float, float]:
    """Exact worst-case null probabilities (P(declare a>b), P(declare b>a)) within n_max pairs.

    ``null="independent"``: equal policies, independent outcomes within a pair, worst case p = 1/2
    (each pair discordant w.p. 1/2, then a fair coin).  ``null="discordant"``: every pair discordant,
    a fair coin (worst case whatever the within-pair dependence).

    Parameters
    ----------
    boundary : numpy.ndarray of int
        The rejection region: ``boundary[n-1] = k*(n)``, the discordant wins one side needs after
        n discordant pairs to be declared better (0 = no rejection at n); its length is n_max.
    null : {"independent", "discordant"}
        The null hypothesis of equal policies: "independent" (independent outcomes within a pair,
        worst case p = 1/2: each pair discordant w.p. 1/2, then a fair coin) or "discordant"
        (every pair discordant and a fair coin: the worst case whatever the within-pair
        dependence).

    Returns
    -------
    p_a, p_b : float
        The worst-case type-I error on each side: P(declare "a>b") and P(declare "b>a") under
        `null` (their sum is the strict-mode type-I error).

    Raises
    ------
    ValueError
        If `null` is not one of `NULLS`.
    """
    if null not in NULLS:
        raise ValueError(f"null must be one of {NULLS}, got {null!r}")
    e = _null_errors_bounded(boundary, null)
    return e.p_a, e.p_b


def type_one_error_bound_for_boundary(boundary: np.ndarray,
                                      null: Null = "independent") -> tuple[float, float, float]:
    """Rigorous upper bounds (P(a>b), P(b>a), P(any)) on the worst-case null error of ``boundary``.

    Float rounding of the DP and the left-out terms (each below 1e-40) are included.

    Parameters
    ----------
    boundary : numpy.ndarray of int
        The rejection region: ``boundary[n-1] = k*(n)``, the discordant wins one side needs after
        n discordant pairs to be declared better (0 = no rejection at n); its length is n_max.
    null : {"independent", "discordant"}
        The null hypothesis of equal policies: "independent" (independent outcomes within a pair,
        worst case p = 1/2: each pair discordant w.p. 1/2, then a fair coin) or "discordant"
        (every pair discordant and a fair coin: the worst case whatever the within-pair
        dependence).

    Returns
    -------
    upper_a, upper_b, upper_total : float
        Upper bounds on P(declare "a>b"), P(declare "b>a") and P(declare either side) under
        `null`; the calibration checks its constraint on these.

    Raises
    ------
    ValueError
        If `null` is not one of `NULLS`.
    """
    if null not in NULLS:
        raise ValueError(f"null must be one of {NULLS}, got {null!r}")
    e = _null_errors_bounded(boundary, null)
    return e.upper_a, e.upper_b, e.upper_total


@dataclass(frozen=True)
class OperatingCharacteristics:
    """Exact behaviour of the test for independent per-pair outcomes A ~ Bern(p_a), B ~ Bern(p_b).

    ``stopping_time_pmf[i-1]`` = P(the test decides at pair i), i = 1..n_max; the remaining mass
    ``p_undecided`` is "no decision within n_max".  ``expected_pairs`` = E[pairs used], counting
    n_max when undecided.
    """

    p_a: float
    p_b: float
    n_max: int
    p_a_better: float
    p_b_better: float
    p_undecided: float
    expected_pairs: float
    stopping_time_pmf: np.ndarray


def operating_characteristics_for_boundary(
    boundary: np.ndarray, p_a: float, p_b: float
) -> OperatingCharacteristics:
    """Exact power / stopping-time law of the test with rejection region ``boundary``.

    Pair i is discordant-for-A with prob p_a(1-p_b), discordant-for-B with p_b(1-p_a), concordant
    otherwise.  Stopping happens only at discordant pairs and the direction of each discordant pair
    is independent of when it occurs, so P(stop with A at pair i) = sum_d P(D_{i-1} = d-1) * r * ...
    is the discordant-walk first-passage law ``f_a(d)`` mixed over the Binomial(i-1, r) count of
    earlier discordant pairs (r = discordance probability).  This equals the pair-level DP over
    (pairs, discordant count, wins) exactly, at O(n_max^2) cost.

    Parameters
    ----------
    boundary : numpy.ndarray of int
        The rejection region: ``boundary[n-1] = k*(n)``, the discordant wins one side needs after
        n discordant pairs to be declared better (0 = no rejection at n); its length is n_max.
    p_a, p_b : float
        The success probabilities of A and B on every pair, in [0, 1]; outcomes are independent
        within and across pairs. p_a == p_b gives the type-I error, p_a != p_b the power.

    Returns
    -------
    OperatingCharacteristics
        P(declare "a>b"), P(declare "b>a"), P(undecided), the expected number of pairs used
        (n_max when undecided) and the stopping-time pmf over pairs 1..n_max.

    Raises
    ------
    ValueError
        If p_a or p_b is not a probability in [0, 1].
    """
    p_a = _check_prob(p_a, "p_a")
    p_b = _check_prob(p_b, "p_b")
    boundary = np.asarray(boundary, dtype=np.int64)
    n_max = len(boundary)
    da, db = p_a * (1.0 - p_b), p_b * (1.0 - p_a)
    r = da + db
    q = da / r if r > 0 else 0.5
    f_a, f_b = absorption_probabilities(boundary, q)
    stop_a = np.zeros(n_max)
    stop_b = np.zeros(n_max)
    # row[d] = P(d discordant pairs among the first i-1 pairs)
    row = np.zeros(n_max + 1)
    row[0] = 1.0
    for i in range(1, n_max + 1):
        stop_a[i - 1] = r * float(row[:i] @ f_a[:i])
        stop_b[i - 1] = r * float(row[:i] @ f_b[:i])
        row[1 : i + 1] = (1.0 - r) * row[1 : i + 1] + r * row[:i]
        row[0] *= 1.0 - r
    pmf = stop_a + stop_b
    pa_better, pb_better = float(stop_a.sum()), float(stop_b.sum())
    p_und = max(0.0, 1.0 - pa_better - pb_better)
    expected = float(np.arange(1, n_max + 1) @ pmf) + n_max * p_und
    pmf.setflags(write=False)
    return OperatingCharacteristics(
        p_a=p_a, p_b=p_b, n_max=n_max, p_a_better=pa_better, p_b_better=pb_better,
        p_undecided=p_und, expected_pairs=expected, stopping_time_pmf=pmf,
    )


# --------------------------------------------------------------------------------------------------
# Calibration
# --------------------------------------------------------------------------------------------------
@dataclass(frozen=True)
class LaiCalibration:
    """Result of calibrating ``c`` for (n_max, alpha, mode, null).

    ``boundary[n-1] = k*(n)``; ``p_a_null``/``p_b_null`` are the exact worst-case probabilities,
    under ``null``, of declaring each side and ``type_one_error`` their sum.  ``c`` lies inside the
    feasible interval whose region is ``boundary``; ``c_sup`` (> c, within ~1e-13 relative) is its
    supremum, where one more state enters and the constraint fails.  ``n_segments_scanned`` is a
    diagnostic of the search.  ``type_one_error_bound`` is a rigorous upper bound on the exact
    error (float rounding of the DP and the terms left out, each below 1e-40, included); the
    constraint (``<= alpha``, or each side ``<= alpha`` per direction) is checked on the bound.
    """

    n_max: int
    alpha: float
    mode: Mode
    c: float
    c_sup: float
    boundary: np.ndarray
    p_a_null: float
    p_b_null: float
    type_one_error: float
    n_segments_scanned: int = 0
    null: Null = "independent"
    type_one_error_bound: float = math.nan


class _Calibrator:
    """Feasibility oracle with memoised DPs (one DP per distinct boundary)."""

    def __init__(self, n_max: int, alpha: float, mode: Mode, null: Null = "independent",
                 progress: Any = None) -> None:
        self.n_max, self.alpha, self.mode, self.null = n_max, alpha, mode, null
        self._memo: dict[bytes, _NullErrors] = {}
        self.n_dp = 0
        self._makers = {False: _Boundaries(n_max, False), True: _Boundaries(n_max, True)}
        self._progress = progress
        self._task = None if progress is None else progress.add_task(
            f"Calibrating Lai test (n_max={n_max}, alpha={alpha:g}, {mode}, null={null})",
            total=None)

    def boundary(self, c: float, envelope: bool = False) -> np.ndarray:
        """The region of ``c`` (true g, or its envelope), computed incrementally."""
        return self._makers[envelope](c)

    def errors(self, boundary: np.ndarray) -> _NullErrors:
        key = boundary.tobytes()
        if key not in self._memo:
            self._memo[key] = _null_errors_bounded(boundary, self.null, calls=_EXPECTED_DPS)
            self.n_dp += 1
            if self._progress is not None:
                self._progress.update(self._task, advance=1)
        return self._memo[key]

    def excess(self, boundary: np.ndarray) -> float:
        """Upper bound of the constrained error divided by alpha (feasible iff <= 1)."""
        e = self.errors(boundary)
        if self.mode == "strict":
            return e.upper_total / self.alpha
        return max(e.upper_a, e.upper_b) / self.alpha

    def feasible(self, boundary: np.ndarray) -> bool:
        return self.excess(boundary) <= 1.0

    def bisect(self, lo: float, hi: float, envelope: bool,
               b_lo: np.ndarray | None = None,
               b_hi: np.ndarray | None = None) -> tuple[float, float]:
        """Shrink [lo, hi] (lo feasible, hi infeasible, feasibility monotone on [lo, hi]) to ~1e-13
        and until the regions of lo and hi differ at a single n (one event between them, so the
        region of lo is the one just below the supremum, whatever path led here)."""
        if b_lo is None:
            b_lo = self.boundary(lo, envelope)
        if b_hi is None:
            b_hi = self.boundary(hi, envelope)
        while hi - lo > _REL_TOL * lo or np.count_nonzero(b_lo != b_hi) > 1:
            mid = math.exp(0.5 * (math.log(lo) + math.log(hi)))
            if not lo < mid < hi:
                mid = 0.5 * (lo + hi)
                if not lo < mid < hi:
                    break
            b_mid = self.boundary(mid, envelope)
            # Same region as an end point means same error: no DP needed.
            if np.array_equal(b_mid, b_lo):
                lo = mid
            elif np.array_equal(b_mid, b_hi):
                hi = mid
            elif self.feasible(b_mid):
                lo, b_lo = mid, b_mid
            else:
                hi, b_hi = mid, b_mid
        return lo, hi

    def crossing(self) -> tuple[float, float]:
        """A crossing of the true-g feasibility: (lo feasible, hi infeasible), as ``bisect`` leaves
        it.  From n_max = _GUESS_FROM_N_MAX on, a start value from the calibration at n_max / 8
        (c * n_max varies slowly with n_max), a bracket around it and safeguarded regula falsi in
        (log c, log error) find it with about a third of the DPs of plain bisection."""
        if self.n_max < _GUESS_FROM_N_MAX:
            return self.bisect(_C_MIN, _C_MAX, envelope=False)
        n_ref = self.n_max // 8
        ref = _search(_Calibrator(n_ref, self.alpha, self.mode, self.null, self._progress))
        if not (0 < ref.c < math.inf):
            return self.bisect(_C_MIN, _C_MAX, envelope=False)
        n = self.n_max

        def point(c: float) -> tuple[float, np.ndarray, float]:
            b = self.boundary(c)
            return c, b, self.excess(b)

        lo = hi = None
        p = point(ref.c * n_ref / n)
        step = 1.02
        while lo is None or hi is None:  # expand geometrically until the crossing is bracketed
            if p[2] <= 1.0:
                lo = p
                if hi is None:
                    c = min(p[0] * step, _C_MAX)
                    p = point(c) if c < _C_MAX else (c, self.boundary(c), math.inf)
            else:
                hi = p
                if lo is None:
                    c = max(p[0] / step, _C_MIN)
                    p = point(c) if c > _C_MIN else (c, self.boundary(c), 0.0)
            step *= step
        # regula falsi on log(excess) against log(c), with the Illinois modification and a
        # bisection step whenever the bracket did not at least halve (in log c).
        def y(e: float) -> float:
            return math.log(e) if e > 0 else -745.0

        (xl, bl, el), (xh, bh, eh) = lo, hi
        yl, yh = y(el), y(eh)
        last = 0
        for _ in range(30):
            if np.count_nonzero(bl != bh) <= _HANDOFF_EVENTS or xh - xl <= _REL_TOL * xl:
                break
            ll, lh = math.log(xl), math.log(xh)
            width = lh - ll
            if math.isfinite(yh) and yh > yl:
                x = lh - yh * (lh - ll) / (yh - yl)
                x = min(max(x, ll + 1e-3 * width), lh - 1e-3 * width)
            else:
                x = 0.5 * (ll + lh)
            c = math.exp(x)
            if not xl < c < xh:
                break
            b = self.boundary(c)
            if np.array_equal(b, bl):
                xl, side = c, -1
            elif np.array_equal(b, bh):
                xh, side = c, 1
            else:
                e = self.excess(b)
                if e <= 1.0:
                    xl, bl, yl, side = c, b, y(e), -1
                else:
                    xh, bh, yh, side = c, b, y(e), 1
            if side == last:  # Illinois: the same end moved twice, halve the other's weight
                if side == -1:
                    yh *= 0.5
                else:
                    yl *= 0.5
            last = side
            if math.log(xh) - math.log(xl) > 0.5 * width:  # poor progress: bisect once
                c = math.exp(0.5 * (math.log(xl) + math.log(xh)))
                if xl < c < xh:
                    b = self.boundary(c)
                    if np.array_equal(b, bl):
                        xl = c
                    elif np.array_equal(b, bh):
                        xh = c
                    else:
                        e = self.excess(b)
                        if e <= 1.0:
                            xl, bl, yl = c, b, y(e)
                        else:
                            xh, bh, yh = c, b, y(e)
                    last = 0
        return self.bisect(xl, xh, envelope=False, b_lo=bl, b_hi=bh)


def _drop_points(n_max: int) -> np.ndarray:
    """Sorted c values at which g(c n) jumps up for some n, nudged so that c*n >= jump in floats."""
    pts = []
    n = np.arange(1, n_max + 1, dtype=float)
    for b in _UPWARD_JUMPS:
        d = b / n
        low = d * n < b
        while low.any():
            d = np.where(low, np.nextafter(d, np.inf), d)
            low = d * n < b
        pts.append(d)
    return np.unique(np.concatenate(pts))


def _stderr_progress() -> Any:
    """A transient rich progress display on stderr, or None when stderr is not a terminal (so that
    stdout carries only the results, and logs get no control sequences)."""
    from rich.console import Console

    console = Console(stderr=True)
    if not console.is_terminal:
        return None
    from rich.progress import Progress, SpinnerColumn, TextColumn, TimeElapsedColumn

    columns = (SpinnerColumn(), TextColumn("{task.description}: {task.completed} exact DPs"),
               TimeElapsedColumn())
    return Progress(*columns, console=console, transient=True)


def _calibrate_uncached(n_max: int, alpha: float, mode: Mode,
                        null: Null = "independent") -> LaiCalibration:
    progress = _stderr_progress() if n_max >= _PROGRESS_FROM_N_MAX else None
    if progress is None:
        return _search(_Calibrator(n_max, alpha, mode, null))
    with progress:
        return _search(_Calibrator(n_max, alpha, mode, null, progress))


def _search(cal: _Calibrator) -> LaiCalibration:
    """Find the supremum of feasible c (see the module docstring)."""
    n_max, alpha, mode = cal.n_max, cal.alpha, cal.mode

    def done(c: float, c_sup: float, boundary: np.ndarray, scanned: int) -> LaiCalibration:
        e = cal.errors(boundary)
        boundary = boundary.copy()
        boundary.setflags(write=False)
        return LaiCalibration(n_max, alpha, mode, c, c_sup, boundary, e.p_a, e.p_b, e.p_a + e.p_b,
                              scanned, cal.null, e.upper_total)

    full = cal.boundary(math.inf)
    if cal.feasible(full):
        return done(math.inf, math.inf, full, 0)
    if not cal.feasible(cal.boundary(_C_MIN)):
        return done(0.0, _C_MIN, cal.boundary(0.0), 0)
    # (1) A crossing with the true g: lo1 feasible, hi1 infeasible.
    lo1, hi1 = cal.crossing()
    # (2) Certificate: with the envelope G >= g the region at c is contained in the region at every
    # c' >= c, so if the envelope region at hi1 is already infeasible, no c' >= hi1 is feasible and
    # lo1 is (within 1e-13) the supremum.  G == g wherever c*n is away from the upward jumps, so this
    # is the common case.
    if not cal.feasible(cal.boundary(hi1, True)):
        return done(lo1, hi1, cal.boundary(lo1), 1)
    # (3) Otherwise find c_b, the least c whose envelope region is infeasible (all c' >= c_b are
    # infeasible; at _C_MAX, t >= 0.8 for all n so G == g there), then scan downwards over the
    # segments between drop points, inside which the region only grows with c.  lo1 is a known
    # feasible point, so no candidate below it is needed.
    _, c_b = cal.bisect(hi1, _C_MAX, envelope=True)
    drops = _drop_points(n_max)
    starts = [lo1] + [float(d) for d in drops if lo1 < d < c_b]
    end = c_b  # infeasible
    for scanned, start in enumerate(reversed(starts), start=1):
        b_start = cal.boundary(start)
        if cal.feasible(b_start):
            lo, hi = cal.bisect(start, end, envelope=False)
            return done(lo, hi, cal.boundary(lo), scanned)
        end = start
    raise AssertionError("unreachable: lo1 is feasible")  # pragma: no cover


def _cache_key(n_max: int, alpha: float, mode: Mode, null: Null = "independent") -> dict[str, Any]:
    return {"format": CACHE_FORMAT_VERSION, "n_max": n_max, "alpha": float(alpha).hex(),
            "mode": mode, "null": null}


def _from_cache(n_max: int, alpha: float, mode: Mode, null: Null) -> LaiCalibration | None:
    value = calibration_cache.load(_CACHE_NAMESPACE, _cache_key(n_max, alpha, mode, null))
    if value is None:
        return None
    try:
        c, c_sup = float(value["c"]), float(value["c_sup"])
        scanned = int(value.get("n_segments_scanned", 0))
        raw = value["boundary"]
        if not (isinstance(raw, list) and len(raw) == n_max
                and all(isinstance(k, int) and not isinstance(k, bool) for k in raw)):
            return None
        boundary = np.asarray(raw, dtype=np.int64)
    except (KeyError, TypeError, ValueError):
        return None
    # Integrity: the stored c must reproduce the stored region, and the error is recomputed (one DP)
    # and checked, through its rigorous upper bound, against alpha.
    if not (c >= 0) or not np.array_equal(boundary_for_c(c, n_max), boundary):
        return None
    e = _null_errors_bounded(boundary, null)
    ok = e.upper_total <= alpha if mode == "strict" else max(e.upper_a, e.upper_b) <= alpha
    if not ok:
        return None
    boundary.setflags(write=False)
    return LaiCalibration(n_max, alpha, mode, c, c_sup, boundary, e.p_a, e.p_b, e.p_a + e.p_b,
                          scanned, null, e.upper_total)


@functools.lru_cache(maxsize=256)
def _calibrate_cached(n_max: int, alpha: float, mode: Mode, null: Null) -> LaiCalibration:
    hit = _from_cache(n_max, alpha, mode, null)
    if hit is not None:
        return hit
    result = _calibrate_uncached(n_max, alpha, mode, null)
    calibration_cache.store(
        _CACHE_NAMESPACE,
        _cache_key(n_max, alpha, mode, null),
        {"c": result.c, "c_sup": result.c_sup, "boundary": [int(k) for k in result.boundary],
         "n_segments_scanned": result.n_segments_scanned},
    )
    return result


def calibrate(n_max: int, alpha: float = 0.05, mode: Mode = "strict",
              null: Null = "independent", *, use_cache: bool = True) -> LaiCalibration:
    """Exactly calibrate Lai's constant ``c`` under ``null`` (see the module docstring).

    Parameters
    ----------
    n_max : int
        The budget: the most pairs the test may use (>= 1).
    alpha : float
        The type-I error target, 0 < alpha < 1: in strict mode the bound on the probability of
        declaring either side when the two success rates are equal (each side <= alpha/2); in
        per-direction mode the bound on each side separately.
    mode : {"strict", "per-direction"}
        Whether `alpha` bounds both sides together ("strict") or each side ("per-direction").
    null : {"independent", "discordant"}
        The null hypothesis of equal policies: "independent" (independent outcomes within a pair,
        worst case p = 1/2: each pair discordant w.p. 1/2, then a fair coin) or "discordant"
        (every pair discordant and a fair coin: the worst case whatever the within-pair
        dependence).
    use_cache : bool
        Use the in-memory and on-disk calibration caches (False: always recompute).

    Returns
    -------
    LaiCalibration
        The calibrated ``c`` (inside the feasible interval), its supremum ``c_sup``, the boundary
        ``k*(n)`` that defines the test, and its exact worst-case null errors and their rigorous
        upper bound (checked against the constraint).

    Raises
    ------
    ValueError
        If n_max is not an integer >= 1, alpha not strictly between 0 and 1, or mode or null is
        not one of its words.
    """
    n_max, alpha, mode, null = _check_params(n_max, alpha, mode, null)
    if not use_cache:
        return _calibrate_uncached(n_max, alpha, mode, null)
    return _calibrate_cached(n_max, alpha, mode, null)


def lai_boundary(n_max: int, alpha: float = 0.05, mode: Mode = "strict",
                 null: Null = "independent") -> np.ndarray:
    """Read-only ``k*(n)``, n = 1..n_max, of the calibrated test (cached in memory and on disk).

    Parameters
    ----------
    n_max, alpha, mode, null
        As in :func:`calibrate`.

    Returns
    -------
    numpy.ndarray of int
        ``boundary[n-1] = k*(n)``: the discordant wins one side needs after n discordant pairs to
        be declared better (0 = no rejection at n).

    Raises
    ------
    ValueError
        As :func:`calibrate`.
    """
    return calibrate(n_max, alpha, mode, null).boundary


# --------------------------------------------------------------------------------------------------
# Validation
# --------------------------------------------------------------------------------------------------
def _check_params(n_max: Any, alpha: Any, mode: Any,
                  null: Any = "independent") -> tuple[int, float, Mode, Null]:
    n = as_int(n_max, "n_max", minimum=1)
    a = as_number_in(alpha, "alpha", 0.0, 1.0, closed=False, must="a number with 0 < alpha < 1")
    if mode not in MODES:
        raise ValueError(f"mode must be one of {MODES}, got {mode!r}")
    if null not in NULLS:
        raise ValueError(f"null must be one of {NULLS}, got {null!r}")
    return n, a, cast(Mode, str(mode)), cast(Null, str(null))  # both checked against their words above


# the shared checks (lbmstats.validation), under the names this module uses
_check_prob = as_probability
_as_bool = as_bool
_as_bool_array = as_bool_array


# --------------------------------------------------------------------------------------------------
# The test object
# --------------------------------------------------------------------------------------------------
@dataclass(frozen=True)
class LaiResult:
    """Outcome of a (possibly partial) run of the test.

    ``decision`` is "a>b", "b>a" or "undecided".  ``stopped_at`` is the 1-based index of the pair at
    which the test decided, or the number of pairs used if undecided.  ``n_pairs`` is the number of
    pairs supplied (pairs after a decision are ignored).  ``n_discordant``, ``wins_a`` and ``wins_b``
    are the counts at the stopping pair (at the end if undecided).
    """

    decision: Decision
    stopped_at: int
    n_pairs: int
    n_discordant: int
    wins_a: int
    wins_b: int
    n_max: int
    alpha: float
    c: float
    mode: Mode = "strict"


class LaiTest:
    """Lai (1988) sequential paired test with an exactly calibrated constant.

    Guarantee (strict mode), ``null="independent"`` (default): for any two equal policies whose
    outcomes within a pair are independent (success rates may vary from trial to trial, pairs
    independent), the probability of ever declaring a difference within ``n_max`` pairs is at most
    ``alpha``; ``type_one_error`` is the exact worst case (p = 1/2).  ``null="discordant"``: the
    same for any within-pair dependence, as long as a discordant pair favours A or B with
    probability 1/2 (more conservative).  In per-direction mode each side separately is <= ``alpha``.

    Parameters
    ----------
    n_max, alpha, mode, null
        As in :func:`calibrate` (the test is calibrated, or read from the cache, on construction).
    """

    def __init__(self, n_max: int, alpha: float = 0.05, mode: Mode = "strict",
                 null: Null = "independent") -> None:
        self.calibration = calibrate(n_max, alpha, mode, null)
        self.n_max, self.alpha, self.mode = self.calibration.n_max, self.calibration.alpha, mode
        self.null: Null = self.calibration.null
        self.c: float = self.calibration.c
        self.boundary: np.ndarray = self.calibration.boundary
        self.type_one_error: float = self.calibration.type_one_error
        # k*(n) indexed by n = 0..n_max (k*(0) = 0) for vectorised lookups.
        self._k = np.concatenate([[0], self.boundary]).astype(np.int64)
        self.reset()

    def reset(self) -> None:
        """Forget all pairs fed through :meth:`update`."""
        self._n_pairs = 0
        self._n_disc = 0
        self._wins_a = 0
        self._decision = UNDECIDED
        self._stopped_at = 0

    def update(self, a: bool, b: bool) -> Decision:
        """Feed one pair (outcome of A, outcome of B) and return the current decision.

        Once decided the decision (and the counts) stay fixed; feeding more than n_max pairs raises.

        Parameters
        ----------
        a, b : bool
            This pair's outcomes (success = True, or 0/1) of policy A and policy B.

        Returns
        -------
        Decision
            "a>b", "b>a" or "undecided" after this pair.

        Raises
        ------
        ValueError
            If an outcome is not boolean-like or this pair exceeds the budget n_max.
        """
        a_ = _as_bool(a, "a")
        b_ = _as_bool(b, "b")
        if self._n_pairs >= self.n_max:
            raise ValueError(f"pair {self._n_pairs + 1} exceeds the budget n_max={self.n_max}")
        self._n_pairs += 1
        if self._decision != UNDECIDED:
            return self._decision
        self._stopped_at = self._n_pairs
        if a_ != b_:
            self._n_disc += 1
            self._wins_a += int(a_)
            k = int(self._k[self._n_disc])
            if k > 0:
                if self._wins_a >= k:
                    self._decision = A_BETTER
                elif self._n_disc - self._wins_a >= k:
                    self._decision = B_BETTER
        return self._decision

    @property
    def result(self) -> LaiResult:
        """Result of the pairs fed so far through :meth:`update`."""
        return LaiResult(self._decision, self._stopped_at, self._n_pairs, self._n_disc,
                         self._wins_a, self._n_disc - self._wins_a, self.n_max, self.alpha, self.c,
                         self.mode)

    def run(self, xa: Any, xb: Any) -> LaiResult:
        """Run the test on whole outcome sequences (pair i = (xa[i], xb[i])); stops at the first crossing.

        Independent of :meth:`update` state.  Vectorised: O(len) numpy work.

        Parameters
        ----------
        xa, xb : array_like of bool
            The paired outcomes (success = True, or 0/1) of A and B, of equal length <= n_max.

        Returns
        -------
        LaiResult
            The decision, the pair it was reached at (the number of pairs when undecided) and the
            discordant counts there; pairs after a decision are ignored.

        Raises
        ------
        ValueError
            If xa or xb is not a 1-D sequence of boolean-like outcomes, or their lengths differ or
            exceed n_max.
        """
        a = _as_bool_array(xa, "xa")
        b = _as_bool_array(xb, "xb")
        if len(a) != len(b):
            raise ValueError(f"xa and xb must have the same length, got {len(a)} and {len(b)}")
        m = len(a)
        if m > self.n_max:
            raise ValueError(f"{m} pairs exceed the budget n_max={self.n_max}")
        if m == 0:
            return LaiResult(UNDECIDED, 0, 0, 0, 0, 0, self.n_max, self.alpha, self.c, self.mode)
        i, decision, nd, wa = first_crossing(a, b, self.boundary)
        return LaiResult(decision, (i if i is not None else m - 1) + 1, m, nd, wa, nd - wa, self.n_max,
                         self.alpha, self.c, self.mode)

    def operating_characteristics(self, p_a: float, p_b: float) -> OperatingCharacteristics:
        """Exact P(a>b), P(b>a), P(undecided), E[pairs] and stopping-time pmf of this test.

        Outcomes are independent Bernoulli(p_a), Bernoulli(p_b) per pair.

        Parameters
        ----------
        p_a, p_b : float
            The success probabilities of A and B, in [0, 1] (equal: type-I error; unequal: power).

        Returns
        -------
        OperatingCharacteristics
            See :func:`operating_characteristics_for_boundary`.

        Raises
        ------
        ValueError
            If p_a or p_b is not a probability in [0, 1].
        """
        return operating_characteristics_for_boundary(self.boundary, p_a, p_b)

    def __repr__(self) -> str:
        return (f"LaiTest(n_max={self.n_max}, alpha={self.alpha}, mode={self.mode!r}, "
                f"null={self.null!r}, c={self.c:.6g}, type_one_error={self.type_one_error:.6g})")
