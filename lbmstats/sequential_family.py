"""Sequentially rejective Lai tests over all pairs of a group (Bonferroni, Holm, Shaffer).

The family
----------
A group of k policies has m = k(k-1)/2 pairs; pair p's null H_p is "the two policies are equal"
(docs/lai.md states it per initial condition). Each pair runs Lai's sequential paired test
(:mod:`lbmstats.lai`) on its own paired observations, with budget ``n_max``. The family-wise error
(FWER) is the probability of declaring *any* truly equal pair different (either direction).

* ``bonferroni``: every pair at alpha/m for the whole session (the paper's and TRI's rule).
* ``holm``: while u pairs are undecided, each is tested at alpha/u. When a pair is decided its
  level passes to the undecided pairs (alpha/u -> alpha/(u-1)), whose boundaries at the larger
  level are re-checked over their *whole path so far*: a pair whose path has crossed the new
  boundary at any earlier time is decided now.
* ``shaffer``: Shaffer's (1986) logically restricted version. Given the set R of pairs decided so
  far, the equal pairs must be the within-block pairs of a partition of the k policies into blocks
  of equal policies with no decided pair inside a block; t(R) = the most such pairs over those
  partitions bounds the number of true nulls. Undecided pairs are tested at alpha/t(R)
  (t(R) <= m - |R|, so never below Holm's level).

The ladder of boundaries
------------------------
For each level a pair can be given (alpha/j, j = m..1) the exact calibration of
:func:`lbmstats.lai.calibrate` at that level and the same ``n_max`` gives a rejection region.
Lai's boundary has upward jumps (docs/lai.md), so the region calibrated at a larger level need not
contain the one at a smaller level. The procedure needs nested regions, so the ladder uses, at
level j, the union of the calibrated region at alpha/j with the ladder's region at the next smaller
level; its exact worst-case null error is recomputed (:func:`lbmstats.lai.type_one_error_for_boundary`)
and where the union exceeds the level (never seen so far; the ladder records it) the calibrated
part is shrunk by bisection on Lai's constant until it fits. So every region of the ladder is
nested in the next and has exact error <= its level.

Why FWER <= alpha (strong control, any configuration, any dependence between pairs)
----------------------------------------------------------------------------------
Let I0 be the truly equal pairs, m0 = |I0| >= 1. Consider the first time (and, within that time,
the first round of simultaneous decisions) that a pair of I0 is decided. Every pair decided before
is truly different, so all m0 true nulls are still undecided: Holm's level is alpha/u with
u >= m0; Shaffer's is alpha/t(R) with t(R) >= m0, because the true partition is one of those t(R)
maximises over. The pair's path has crossed the ladder region at that level by that time, hence
(nesting) the ladder region at alpha/m0 within n_max. So a false declaration implies that some
pair of I0 crosses its alpha/m0 region within n_max, which has probability <= m0 * alpha/m0 =
alpha (union bound: no assumption on the dependence between pairs). In per-direction mode each
region bounds each side by its level, so the same argument gives <= alpha per side (2 alpha in
total), the convention of that mode. Directions of truly different pairs are not part of the FWER.

The decisions of the procedure at the end of a session do not depend on the order in which pairs
are processed within a time (the rejection set is the least fixed point of a monotone map), but
the *direction* and the stopping time can depend on the clock, so all pairs of a group share one
clock: the bundle (session) or the trial order of the group (compare).
"""

from __future__ import annotations

import functools
import math
from dataclasses import dataclass
from itertools import combinations
from typing import Callable, Final, Sequence

import numpy as np
import numpy.typing as npt

from lbmstats.multiplicity import bonferroni_level
from lbmstats.vocabulary import A_BETTER, B_BETTER, CORRECTIONS, UNDECIDED, Correction, Decision, Mode, Null

__all__ = [
    "FAMILY_CORRECTIONS",
    "FamilyPairOutcome",
    "Ladder",
    "decide_family",
    "ladder",
    "level_index_fn",
    "batch_crossings",
    "path_crossings",
    "shaffer_adjust",
    "simulate_family",
    "run_family",
    "shaffer_bound",
]

FAMILY_CORRECTIONS: Final = CORRECTIONS  # every correction of lbmstats.vocabulary runs sequentially
MAX_SHAFFER_POLICIES: Final = 9  # Bell(9) = 21147 set partitions
NEVER: Final = np.iinfo(np.int64).max


# --------------------------------------------------------------------------------------------------
# Ladder of nested, exactly checked boundaries
# --------------------------------------------------------------------------------------------------
@dataclass(frozen=True)
class Ladder:
    """Nested rejection regions for the levels alpha/m < alpha/(m-1) < ... < alpha/1.

    ``levels[i]`` = alpha/(m - i); ``boundaries[i]`` = k*(n), n = 1..n_max (0: no rejection at n), of
    the region used at that level; region i is contained in region i+1. ``errors[i]`` = exact
    worst-case null error of region i under ``null`` (total in strict mode, one side in
    per-direction mode) and is <= ``levels[i]``. ``adjusted[i]`` is True where the union with the
    region below exceeded the level and the calibrated part had to be shrunk (see module docstring).
    For ``bonferroni`` the ladder has the single level alpha/m.
    """

    n_max: int
    alpha: float
    m: int
    mode: Mode
    null: Null
    correction: Correction
    levels: tuple[float, ...]
    boundaries: npt.NDArray[np.int64]  # (L, n_max), read-only
    errors: tuple[float, ...]
    adjusted: tuple[bool, ...]

    @property
    def n_levels(self) -> int:
        return len(self.levels)

    @classmethod
    def frozen(cls, boundary: npt.ArrayLike, alpha: float, m: int, mode: Mode, null: Null,
               type_one_error: float) -> "Ladder":
        """A one-level (Bonferroni) ladder from a boundary frozen elsewhere (a session plan).

        Parameters
        ----------
        boundary : array_like of int, shape (n_max,)
            The frozen rejection boundary k*(n), n = 1..n_max (0: no rejection at n).
        alpha : float
            The family-wise level of the whole family.
        m : int
            The number of pairs sharing `alpha`; the ladder's one level is alpha/m.
        mode : {"strict", "per-direction"}
            How the boundary's error is counted (both sides together, or each side).
        null : {"independent", "discordant"}
            The null the boundary was calibrated under.
        type_one_error : float
            The boundary's exact worst-case null error as computed elsewhere; recorded as given,
            not recomputed.

        Returns
        -------
        Ladder
            A read-only, one-level ``bonferroni`` ladder.
        """
        b = np.asarray(boundary, dtype=np.int64)[None, :].copy()
        b.setflags(write=False)
        return cls(b.shape[1], float(alpha), int(m), mode, null, "bonferroni",
                   (bonferroni_level(float(alpha), m),), b, (float(type_one_error),), (False,))

    def index_of_divisor(self, j: int) -> int:
        """Row of the level alpha/j (j = number of pairs sharing alpha); bonferroni: always 0.

        Parameters
        ----------
        j : int
            The current divisor of alpha (e.g. Holm's number of undecided pairs); clipped to 1..m.

        Returns
        -------
        int
            The index into ``levels``/``boundaries`` of the level alpha/j.
        """
        if self.correction == "bonferroni":
            return 0
        return self.m - max(1, min(int(j), self.m))


def _union(b1: npt.NDArray[np.int64], b2: npt.NDArray[np.int64]) -> npt.NDArray[np.int64]:
    both = (b1 > 0) & (b2 > 0)
    return np.where(both, np.minimum(b1, b2), np.maximum(b1, b2)).astype(np.int64)


def _error(boundary: npt.NDArray[np.int64], mode: Mode, null: Null) -> float:
    from lbmstats.lai import type_one_error_for_boundary

    pa, pb = type_one_error_for_boundary(boundary, null)
    return pa + pb if mode == "strict" else max(pa, pb)


def _contains(big: npt.NDArray[np.int64], small: npt.NDArray[np.int64]) -> bool:
    """Region of `big` contains the region of `small` (per n: small rejects -> big rejects, no later)."""
    s = small > 0
    return bool(np.all(big[s] > 0) and np.all(big[s] <= small[s]))


@functools.lru_cache(maxsize=128)
def ladder(n_max: int, alpha: float, m: int, correction: Correction = "holm", mode: Mode = "strict",
           null: Null = "independent") -> Ladder:
    """The nested ladder of Lai boundaries for a family of ``m`` pairs (see the module docstring).

    Cached (``functools.lru_cache``): equal arguments return the same read-only object.

    Parameters
    ----------
    n_max : int
        Each pair's budget of paired observations.
    alpha : float
        The family-wise error rate to control over the ``m`` pairs.
    m : int
        The number of pairs in the family (k(k-1)/2 for k policies).
    correction : {"bonferroni", "holm", "shaffer"}, default "holm"
        The multiplicity correction: ``bonferroni`` gives the single level alpha/m; ``holm`` and
        ``shaffer`` need every level alpha/j, j = m..1.
    mode : {"strict", "per-direction"}, default "strict"
        Whether each region's level bounds the error of both sides together (strict) or of each
        side separately.
    null : {"independent", "discordant"}, default "independent"
        The null each region is calibrated under (docs/lai.md).

    Returns
    -------
    Ladder
        Nested regions, each with exact worst-case null error <= its level (``errors``), and
        ``adjusted`` marking the rungs that were shrunk to keep the nesting.

    Raises
    ------
    ValueError
        `correction` is unknown or ``m < 1``.
    """
    from lbmstats.lai import boundary_for_c, calibrate

    if correction not in FAMILY_CORRECTIONS:
        raise ValueError(f"correction must be one of {FAMILY_CORRECTIONS}, got {correction!r}")
    if m < 1:
        raise ValueError(f"a family needs at least one pair, got m={m}")
    divisors = [m] if correction == "bonferroni" else list(range(m, 0, -1))
    levels, rows, errors, adjusted = [], [], [], []
    prev: npt.NDArray[np.int64] | None = None
    for j in divisors:
        level = bonferroni_level(alpha, j)
        cal = calibrate(int(n_max), level, mode, null)
        calibrated = np.asarray(cal.boundary, dtype=np.int64)
        cand = calibrated if prev is None else _union(prev, calibrated)
        if np.array_equal(cand, calibrated):  # nested: the calibration's own exact error applies
            err = cal.type_one_error if mode == "strict" else max(cal.p_a_null, cal.p_b_null)
        else:
            err = _error(cand, mode, null)
        was_adjusted = False
        if err > level:
            # Shrink the calibrated part: union(prev, R(c)) is feasible at c -> 0 (it is prev).
            was_adjusted = True
            # the first rung (prev is None) is the calibration itself, whose error is <= its level
            assert prev is not None
            lo, hi = 1e-300, min(float(cal.c), 1e6)
            best = prev.copy()
            first = _union(prev, boundary_for_c(lo, int(n_max)))
            if _error(first, mode, null) <= level:
                best = first
                while hi > lo * (1 + 1e-12):
                    mid = math.sqrt(lo * hi)
                    if not lo < mid < hi:
                        break
                    c_try = _union(prev, boundary_for_c(mid, int(n_max)))
                    if _error(c_try, mode, null) <= level:
                        lo, best = mid, c_try
                    else:
                        hi = mid
            cand = best
            err = _error(cand, mode, null)
        assert err <= level, "ladder region exceeds its level"  # guaranteed by construction
        assert prev is None or _contains(cand, prev), "ladder is not nested"
        levels.append(level)
        rows.append(cand)
        errors.append(float(err))
        adjusted.append(was_adjusted)
        prev = cand
    arr = np.stack(rows)
    arr.setflags(write=False)
    return Ladder(int(n_max), float(alpha), int(m), mode, null, correction, tuple(levels), arr,
                  tuple(errors), tuple(adjusted))


# --------------------------------------------------------------------------------------------------
# Crossing times of paths against every level of the ladder
# --------------------------------------------------------------------------------------------------
def batch_crossings(xa: npt.ArrayLike, xb: npt.ArrayLike, lad: Ladder) -> tuple[npt.NDArray[np.int64], npt.NDArray[np.int64]]:
    """First crossing of each ladder region by S paired paths at once.

    xa, xb: (S, T) paired successes, T <= n_max. Returns ``(tau, side)`` of shape (S, L): ``tau[s, r]``
    = 0-based index of the pair at which path s first enters region r (NEVER if it does not within
    T), ``side[s, r]`` = +1 when it enters on A's side ("a>b"), -1 on B's side, 0 if never. The state
    after the d-th discordant pair with w wins for one side is in region r iff
    ``boundaries[r][d-1] > 0`` and ``w >= boundaries[r][d-1]``; concordant pairs do not move the state,
    exactly as in :class:`lbmstats.lai.LaiTest`. Regions are nested, so tau is nonincreasing in r.

    Parameters
    ----------
    xa, xb : array_like of bool, shape (S, T) or (T,)
        Paired successes of A and B; row s is one path, column t its t-th paired observation.
        A 1-d input is one path.
    lad : Ladder
        The nested regions to test against.

    Returns
    -------
    tau : ndarray of int64, shape (S, L)
        0-based index of the first pair inside region r, or ``NEVER``.
    side : ndarray of int64, shape (S, L)
        +1 ("a>b"), -1 ("b>a") or 0 (never).

    Raises
    ------
    ValueError
        T exceeds the ladder's ``n_max``.
    """
    xa = np.atleast_2d(np.asarray(xa, dtype=bool))
    xb = np.atleast_2d(np.asarray(xb, dtype=bool))
    n_s, n_t = xa.shape
    n_levels = lad.n_levels
    tau = np.full((n_s, n_levels), NEVER, dtype=np.int64)
    side = np.zeros((n_s, n_levels), dtype=np.int64)
    if n_t == 0:
        return tau, side
    if n_t > lad.n_max:
        raise ValueError(f"{n_t} pairs exceed the budget n_max={lad.n_max}")
    disc = xa != xb
    nd = np.cumsum(disc, axis=1)
    wa = np.cumsum(disc & xa, axis=1)
    wmax = np.maximum(wa, nd - wa)
    # k_r(n) indexed by n = 0..n_max, with "no rejection" (0, and n = 0) as n_max + 1 (never reached)
    big = lad.n_max + 1
    kk = np.concatenate([np.full((n_levels, 1), big), np.where(lad.boundaries > 0, lad.boundaries, big)],
                        axis=1)
    lead = 2 * wa > nd
    if n_t <= _TABLE_MAX_N:
        # h[s, t] = number of regions NOT containing the state at t (L where the pair is concordant,
        # since concordant pairs cannot stop the test); regions are nested, so the state is in
        # regions h..L-1, and the first entry into region r is the first t whose running minimum
        # of h is <= r.
        table = _outside_table(lad, n_t)
        h = np.where(disc, table[nd, wmax], n_levels)
        run = np.minimum.accumulate(h, axis=1)
        for r in range(n_levels):
            first = np.sum(run > r, axis=1)
            hit = first < n_t
            tau[hit, r] = first[hit]
            side[hit, r] = np.where(lead[hit, first[hit]], 1, -1)
        return tau, side
    # Largest region first: a path that never enters region r+1 never enters region r (nested), so
    # only the paths that entered the larger region are examined for the smaller one.
    cand = np.arange(n_s)
    for r in range(n_levels - 1, -1, -1):
        if len(cand) == 0:
            break
        hit = disc[cand] & (kk[r][nd[cand]] <= wmax[cand])
        any_hit = hit.any(axis=1)
        first = np.argmax(hit, axis=1)
        cand, first = cand[any_hit], first[any_hit]
        tau[cand, r] = first
        side[cand, r] = np.where(lead[cand, first], 1, -1)
    return tau, side


_TABLE_MAX_N: Final = 1500


def _outside_table(lad: Ladder, n_t: int) -> npt.NDArray[np.int64]:
    """H[n, w] = number of ladder regions that do not contain the state (n discordant, w wins for
    the leading side), for n, w = 0..n_t."""
    return _outside_table_cached(lad.boundaries.tobytes(), lad.boundaries.shape, n_t)


@functools.lru_cache(maxsize=32)
def _outside_table_cached(raw: bytes, shape: tuple[int, int], n_t: int) -> npt.NDArray[np.int64]:
    bnd = np.frombuffer(raw, dtype=np.int64).reshape(shape)[:, :n_t]
    w = np.arange(n_t + 1)
    out = np.zeros((n_t + 1, n_t + 1), dtype=np.int64)
    out[0, :] = shape[0]  # n = 0: no state rejects
    for r in range(shape[0]):
        k = bnd[r]
        out[1:, :] += (k[:, None] == 0) | (k[:, None] > w[None, :])
    out.setflags(write=False)
    return out


def path_crossings(xa: npt.ArrayLike, xb: npt.ArrayLike, lad: Ladder) -> tuple[npt.NDArray[np.int64], npt.NDArray[np.int64]]:
    """:func:`batch_crossings` for one path: ``(tau, side)`` of length L.

    Parameters
    ----------
    xa, xb : array_like of bool, shape (T,)
        One pair's paired successes of A and B, in evaluation order.
    lad : Ladder
        The nested regions to test against.

    Returns
    -------
    tau : ndarray of int64, shape (L,)
        0-based index of the first pair inside each region, or ``NEVER``.
    side : ndarray of int64, shape (L,)
        +1 ("a>b"), -1 ("b>a") or 0 (never).

    Raises
    ------
    ValueError
        T exceeds the ladder's ``n_max``.
    """
    tau, side = batch_crossings(np.asarray(xa, dtype=bool)[None, :], np.asarray(xb, dtype=bool)[None, :], lad)
    return tau[0], side[0]


# --------------------------------------------------------------------------------------------------
# The sequentially rejective decision (one group, pairs on a common clock)
# --------------------------------------------------------------------------------------------------
def _set_partitions(k: int) -> list[list[int]]:
    """All set partitions of range(k) as block labels (restricted growth strings)."""
    out: list[list[int]] = []

    def rec(i: int, labels: list[int], n_blocks: int) -> None:
        if i == k:
            out.append(labels.copy())
            return
        for b in range(n_blocks + 1):
            labels.append(b)
            rec(i + 1, labels, max(n_blocks, b + 1))
            labels.pop()

    rec(0, [], 0)
    return out


@functools.lru_cache(maxsize=16)
def _shaffer_table(k: int, pairs: tuple[tuple[int, int], ...]) -> tuple[tuple[int, ...], npt.NDArray[np.int64]]:
    """(mask of within-block pairs, number of them) for every set partition of k policies."""
    masks, counts = [], []
    for labels in _set_partitions(k):
        mask = 0
        for p, (i, j) in enumerate(pairs):
            if labels[i] == labels[j]:
                mask |= 1 << p
        masks.append(mask)
        counts.append(bin(mask).count("1"))
    return tuple(masks), np.array(counts, dtype=np.int64)


def shaffer_bound(k: int, pairs: Sequence[tuple[int, int]],
                  rejected: Sequence[bool] | npt.NDArray[np.bool_]) -> int:
    """Most pairs that can be truly equal given that the `rejected` pairs are truly different.

    The truly equal pairs are the within-block pairs of a partition of the k policies into blocks
    of equal policies; a rejected pair cannot lie inside a block (Shaffer 1986).

    Parameters
    ----------
    k : int
        The number of policies (at most ``MAX_SHAFFER_POLICIES``).
    pairs : sequence of (int, int)
        Each pair's two policy indices in 0..k-1.
    rejected : sequence of bool
        Per pair (same order as `pairs`): already declared different.

    Returns
    -------
    int
        t(R): the largest number of pairs that can still be true nulls; Shaffer's level for the
        undecided pairs is alpha/t(R).

    Raises
    ------
    ValueError
        ``k > MAX_SHAFFER_POLICIES`` (the partitions are enumerated).
    """
    if k > MAX_SHAFFER_POLICIES:
        raise ValueError(f"shaffer supports at most {MAX_SHAFFER_POLICIES} policies per group (got {k})")
    masks, counts = _shaffer_table(int(k), tuple((int(i), int(j)) for i, j in pairs))
    rmask = sum(1 << p for p, r in enumerate(rejected) if r)
    ok = np.array([(mk & rmask) == 0 for mk in masks])
    return int(counts[ok].max())


@functools.lru_cache(maxsize=16)
def _shaffer_mask_table(k: int, pairs: tuple[tuple[int, int], ...]) -> npt.NDArray[np.int64]:
    """t(R) for every rejected-set bitmask R (m <= 15)."""
    masks, counts = _shaffer_table(k, pairs)
    m = len(pairs)
    marr = np.array(masks, dtype=np.int64)
    all_r = np.arange(1 << m, dtype=np.int64)
    out = np.zeros(1 << m, dtype=np.int64)
    for mk, c in zip(marr, counts):
        ok = (all_r & mk) == 0
        out = np.where(ok, np.maximum(out, c), out)
    return out


def level_index_fn(correction: Correction, m: int, k: int | None = None,
                   pairs: Sequence[tuple[int, int]] | None = None) -> Callable[[npt.NDArray[np.bool_]], npt.NDArray[np.int64]]:
    """divisor(decided) -> j: the current level alpha/j of a family, for decided masks (S, m).

    Parameters
    ----------
    correction : {"bonferroni", "holm", "shaffer"}
        ``bonferroni``: j = m always; ``holm``: j = the number of undecided pairs; ``shaffer``:
        j = t(R), the most pairs that can be truly equal given the decided ones
        (:func:`shaffer_bound`).
    m : int
        The number of pairs in the family.
    k : int or None, default None
        The number of policies; required for ``shaffer``.
    pairs : sequence of (int, int) or None, default None
        Each pair's two policy indices; required for ``shaffer``.

    Returns
    -------
    callable
        Maps a boolean array (S, m) of decided pairs to an int64 array (S,) of divisors j.

    Raises
    ------
    ValueError
        `correction` is unknown, or ``shaffer`` lacks `k`/`pairs` or has more than
        ``MAX_SHAFFER_POLICIES`` policies.
    """
    if correction == "bonferroni":
        return lambda decided: np.full(decided.shape[0], m, dtype=np.int64)
    if correction == "holm":
        return lambda decided: m - decided.sum(axis=1).astype(np.int64)
    if correction == "shaffer":
        if k is None or pairs is None:
            raise ValueError("shaffer needs the number of policies and the pairs' policy indices")
        if k > MAX_SHAFFER_POLICIES:
            raise ValueError(f"shaffer supports at most {MAX_SHAFFER_POLICIES} policies per group (got {k})")
        key = (int(k), tuple((int(i), int(j)) for i, j in pairs))
        if m <= 15:
            table = _shaffer_mask_table(*key)
            weights = (1 << np.arange(m, dtype=np.int64))
            return lambda decided: table[(decided.astype(np.int64) * weights).sum(axis=1)]
        return lambda decided: np.array([shaffer_bound(key[0], key[1], d) for d in decided], dtype=np.int64)
    raise ValueError(f"correction must be one of {FAMILY_CORRECTIONS}, got {correction!r}")


def _row_of(divisor: npt.NDArray[np.int64], m: int, correction: Correction) -> npt.NDArray[np.int64]:
    if correction == "bonferroni":
        return np.zeros_like(divisor)
    return m - np.clip(divisor, 1, m)


def decide_family(tau: npt.NDArray[np.int64], side: npt.NDArray[np.int64], m: int, correction: Correction,
                  divisor: Callable[[npt.NDArray[np.bool_]], npt.NDArray[np.int64]]) -> tuple[npt.NDArray[np.int64], npt.NDArray[np.int64], npt.NDArray[np.int64]]:
    """The sequentially rejective procedure for S families at once, on a common clock.

    tau[s, p, r], side[s, p, r]: first crossing time of pair p's ladder region r in family s (NEVER:
    none) and its side. divisor(decided (S, m)) -> j (S,): the level alpha/j of every undecided pair.
    Returns (time (S, m): decision time, NEVER if undecided; side (S, m): +1/-1, 0 if undecided;
    div (S, m): j at which the pair was decided, or the final j for undecided pairs).

    Rule: the next decision time T is the least crossing time of an undecided pair at its current
    level; every undecided pair whose path has crossed its current region at or before T is decided
    at T, simultaneously, at the level before this round; the levels are then recomputed and the
    round repeats at the same T (the whole-path re-check: a path that crossed the new, larger-level
    region at any earlier time is decided at T), until no pair changes; then time moves on.

    Parameters
    ----------
    tau : ndarray of int64, shape (S, m, L)
        First crossing times (on the common clock) of each pair's ladder regions, or ``NEVER``.
    side : ndarray of int64, shape (S, m, L)
        The side of each crossing (+1 "a>b", -1 "b>a").
    m : int
        The number of pairs in the family.
    correction : {"bonferroni", "holm", "shaffer"}
        The correction the ladder rows belong to (``bonferroni`` has one row).
    divisor : callable
        From :func:`level_index_fn`: decided mask (S, m) -> current divisor j (S,).

    Returns
    -------
    time : ndarray of int64, shape (S, m)
        Decision time on the common clock, ``NEVER`` if undecided.
    side : ndarray of int64, shape (S, m)
        +1 ("a>b"), -1 ("b>a"), 0 if undecided.
    div : ndarray of int64, shape (S, m)
        The divisor j (level alpha/j) at which the pair was decided, or the final j if undecided.
    """
    n_s, n_p, _ = tau.shape
    decided = np.zeros((n_s, n_p), dtype=bool)
    when = np.full((n_s, n_p), NEVER, dtype=np.int64)
    dside = np.zeros((n_s, n_p), dtype=np.int64)
    at_div = np.zeros((n_s, n_p), dtype=np.int64)
    now = np.full(n_s, -1, dtype=np.int64)
    s_idx = np.arange(n_s)[:, None]
    p_idx = np.arange(n_p)[None, :]
    for _ in range(n_p):
        j = divisor(decided)
        rows = _row_of(j, m, correction)[:, None]
        cur = np.where(decided, NEVER, tau[s_idx, p_idx, rows])
        t_next = cur.min(axis=1)
        active = t_next < NEVER
        if not active.any():
            break
        now = np.where(active, np.maximum(now, t_next), now)
        hit = (~decided) & active[:, None] & (cur <= now[:, None])
        when[hit] = np.broadcast_to(now[:, None], hit.shape)[hit]
        dside[hit] = side[s_idx, p_idx, rows][hit]
        at_div[hit] = np.broadcast_to(j[:, None], hit.shape)[hit]
        decided |= hit
    final = divisor(decided)
    at_div = np.where(decided, at_div, final[:, None])
    return when, dside, at_div


@dataclass(frozen=True)
class FamilyPairOutcome:
    """One pair after the sequentially rejective procedure.

    decision: "a>b", "b>a" or "undecided". stopped_at: 1-based index, within the pair's own paired
    observations, of the observation at which it was decided (None if undecided); n_pairs: the
    observations used (stopped_at if decided, else all). alpha: the per-pair level at which it was
    decided (for undecided pairs: its level at the end). n_discordant, wins_a, wins_b: counts at
    the decision (at the end if undecided). boundary: the region it was decided with (or its final
    one), k*(n) for n = 1..n_max.
    """

    decision: Decision
    stopped_at: int | None
    n_pairs: int
    n_discordant: int
    wins_a: int
    wins_b: int
    alpha: float
    boundary: npt.NDArray[np.int64]


def run_family(paths: Sequence[tuple[npt.ArrayLike, npt.ArrayLike]], n_max: int | Sequence[int], alpha: float,
               correction: Correction = "holm", mode: Mode = "strict", null: Null = "independent",
               clocks: Sequence[npt.ArrayLike] | None = None, k: int | None = None,
               pairs: Sequence[tuple[int, int]] | None = None,
               ladders: Sequence[Ladder] | None = None) -> list[FamilyPairOutcome]:
    """Run the family's sequential tests (module docstring) on the paired outcomes of every pair.

    paths[p] = (xa, xb): pair p's paired successes in evaluation order. n_max: the budget (one for
    all, or one per pair). clocks[p][i]: the common time of pair p's i-th observation (increasing;
    default: i, i.e. all pairs observed together, as the bundles of a session). k, pairs: the
    number of policies and each pair's two policy indices (needed by ``shaffer``; default: the pairs
    of combinations(range(k), 2) with k inferred from len(paths)). ladders: one per pair, to use
    boundaries frozen elsewhere (a session's Bonferroni plan) instead of calibrating. All pairs share alpha: m =
    len(paths) pairs. ``bonferroni`` gives exactly LaiTest(n_max, alpha/m).run on every pair.

    Parameters
    ----------
    paths : sequence of (xa, xb)
        Per pair, the boolean paired successes of its two policies, in evaluation order.
    n_max : int or sequence of int
        The budget of paired observations (one for all pairs, or one per pair).
    alpha : float
        The family-wise error rate controlled over the ``m = len(paths)`` pairs (strongly, under
        any dependence between pairs; per side in per-direction mode).
    correction : {"bonferroni", "holm", "shaffer"}, default "holm"
        How the per-pair level is set from the pairs decided so far (module docstring).
    mode : {"strict", "per-direction"}, default "strict"
        Whether the level bounds both directions together or each direction.
    null : {"independent", "discordant"}, default "independent"
        The null the boundaries are calibrated under (docs/lai.md).
    clocks : sequence of array_like of int or None, default None
        Per pair, the increasing common time of each observation; None: observation i at time i.
    k : int or None, default None
        The number of policies (for ``shaffer``); inferred with `pairs` when `pairs` is None.
    pairs : sequence of (int, int) or None, default None
        Each pair's two policy indices; default: combinations(range(k), 2).
    ladders : sequence of Ladder or None, default None
        One frozen ladder per pair instead of calibrating (must match `correction` and m).

    Returns
    -------
    list of FamilyPairOutcome
        One per pair, in order: the decision, when it stopped, the counts at that point, and the
        per-pair level and boundary it was decided with.

    Raises
    ------
    ValueError
        The number of budgets or ladders does not match the pairs, ``len(paths)`` is not k(k-1)/2
        for some k while `pairs` is None, a pair's xa and xb (or its clock) differ in length, a
        clock is not increasing, a path is longer than its budget, or the ladder cannot be built
        (see :func:`ladder`, :func:`level_index_fn`).
    """
    m = len(paths)
    if m == 0:
        return []
    n_max_arr = np.asarray(n_max)
    budgets = [int(n_max_arr)] * m if n_max_arr.ndim == 0 else [int(b) for b in n_max_arr]
    if len(budgets) != m:
        raise ValueError("one n_max per pair is needed")
    if pairs is None:
        kk = int(round((1 + math.sqrt(1 + 8 * m)) / 2))
        if kk * (kk - 1) // 2 != m:
            raise ValueError(f"{m} pairs are not all pairs of some k policies; pass k and pairs")
        k, pairs = kk, list(combinations(range(kk), 2))
    if ladders is None:
        ladders = [ladder(b, float(alpha), m, correction, mode, null) for b in budgets]
    elif len(ladders) != m or any(lad.correction != correction or lad.m != m for lad in ladders):
        raise ValueError("one ladder per pair, of this correction and family size, is needed")
    n_levels = ladders[0].n_levels
    tau = np.full((m, n_levels), NEVER, dtype=np.int64)
    side = np.zeros((m, n_levels), dtype=np.int64)
    arrays = []
    for p, (xa, xb) in enumerate(paths):
        xa = np.asarray(xa, dtype=bool)
        xb = np.asarray(xb, dtype=bool)
        if len(xa) != len(xb):
            raise ValueError(f"pair {p}: xa and xb have different lengths")
        t, s = path_crossings(xa, xb, ladders[p])
        clock = np.arange(len(xa)) if clocks is None else np.asarray(clocks[p], dtype=np.int64)
        if len(clock) != len(xa):
            raise ValueError(f"pair {p}: clock length does not match the path")
        if len(clock) > 1 and np.any(np.diff(clock) <= 0):
            raise ValueError(f"pair {p}: clock must be increasing")
        if len(clock):
            tau[p] = np.where(t == NEVER, NEVER, clock[np.minimum(t, len(clock) - 1)])
        side[p] = s
        arrays.append((xa, xb, clock))
    divisor = level_index_fn(correction, m, k, pairs)
    when, dside, at_div = decide_family(tau[None], side[None], m, correction, divisor)
    when, dside, at_div = when[0], dside[0], at_div[0]
    out = []
    for p, (xa, xb, clock) in enumerate(arrays):
        lad = ladders[p]
        row = lad.index_of_divisor(int(at_div[p]))
        if when[p] == NEVER:
            n_used, decision, stopped = len(xa), UNDECIDED, None
        else:
            n_used = int(np.searchsorted(clock, when[p], side="right"))
            decision, stopped = (A_BETTER if dside[p] > 0 else B_BETTER), n_used
        disc = xa[:n_used] != xb[:n_used]
        wa = int(np.sum(disc & xa[:n_used]))
        nd = int(disc.sum())
        out.append(FamilyPairOutcome(decision, stopped, n_used, nd, wa, nd - wa, lad.levels[row],
                                     lad.boundaries[row]))
    return out


def shaffer_adjust(p_values: Sequence[float], alpha: float, k: int,
                   pairs: Sequence[tuple[int, int]]) -> tuple[npt.NDArray[np.bool_], npt.NDArray[np.float64]]:
    """Shaffer's logically restricted step-down for batch p-values of all-pairs hypotheses.

    Ordered p-values p_(1) <= ... are tested in turn; with the set R of pairs rejected so far, the
    next is rejected when p_(i) <= alpha / t(R) (:func:`shaffer_bound`), and testing stops at the
    first non-rejection. FWER <= alpha by the argument of the module docstring (at the first false
    rejection R holds only truly different pairs, so t(R) >= m0). Adjusted p-values: the running
    maximum of min(1, t(R_i) * p_(i)) along the order, with R_i the pairs before i.
    Returns (reject, adjusted p-values) in the input order.

    Parameters
    ----------
    p_values : sequence of float
        One p-value per pair (same order as `pairs`), each testing "the two policies are equal".
    alpha : float
        The family-wise error rate to control.
    k : int
        The number of policies (at most ``MAX_SHAFFER_POLICIES``).
    pairs : sequence of (int, int)
        Each hypothesis's two policy indices.

    Returns
    -------
    reject : ndarray of bool
        Per pair: declared different at family-wise level `alpha`.
    adjusted : ndarray of float64
        Shaffer-adjusted p-values: the running maximum of min(1, t(R_i) * p_(i)) described above.

    Raises
    ------
    ValueError
        ``k > MAX_SHAFFER_POLICIES`` (from :func:`shaffer_bound`).
    """
    p = np.asarray(p_values, dtype=float)
    m = len(p)
    reject = np.zeros(m, dtype=bool)
    adj = np.ones(m)
    decided = np.zeros(m, dtype=bool)
    running = 0.0
    stopped = False
    for idx in np.argsort(p, kind="stable"):
        t = shaffer_bound(k, pairs, decided)
        running = max(running, min(1.0, t * p[idx]))
        adj[idx] = running
        if not stopped and p[idx] <= bonferroni_level(alpha, t):
            reject[idx] = True
        else:
            stopped = True
        decided[idx] = True  # the adjusted p-values follow the order whatever the rejections
    return reject, adj


# --------------------------------------------------------------------------------------------------
# Seeded simulation of whole sessions (power, benchmarks, FWER checks)
# --------------------------------------------------------------------------------------------------
@dataclass(frozen=True)
class FamilySimulation:
    """Simulated sessions of k policies with independent Bernoulli(p_i) outcomes per bundle.

    when[s, q]: 0-based bundle at which pair q (order of combinations(range(k), 2)) was decided in
    session s (NEVER if undecided); side[s, q]: +1 "a>b", -1 "b>a", 0 undecided. The seed and
    everything needed to reproduce the draw are attributes.
    """

    p: tuple[float, ...]
    n_max: int
    alpha: float
    correction: Correction
    mode: Mode
    null: Null
    n_sessions: int
    seed: int
    when: npt.NDArray[np.int64]
    side: npt.NDArray[np.int64]

    @property
    def pairs(self) -> list[tuple[int, int]]:
        return list(combinations(range(len(self.p)), 2))

    def _truth(self) -> npt.NDArray[np.int64]:
        """+1 where a is truly better, -1 where b is, 0 where equal, per pair."""
        return np.array([int(np.sign(self.p[i] - self.p[j])) for i, j in self.pairs])

    def _mean_se(self, x: npt.ArrayLike) -> tuple[float, float]:
        x = np.asarray(x, dtype=float)
        return float(x.mean()), float(x.std(ddof=1) / math.sqrt(len(x))) if len(x) > 1 else 0.0

    def fwer(self) -> tuple[float, float]:
        """(P(some truly equal pair declared different), its standard error)."""
        eq = self._truth() == 0
        if not eq.any():
            return 0.0, 0.0
        return self._mean_se((self.side[:, eq] != 0).any(axis=1))

    def bundles_until_all_decided(self) -> tuple[float, float]:
        """(E[bundles until every pair is decided], SE), counting n_max when some pair is not."""
        done = (self.side != 0).all(axis=1)
        last = np.where(done, self.when.max(axis=1) + 1, self.n_max)
        return self._mean_se(last)

    def p_all_decided(self) -> tuple[float, float]:
        """(P(every pair decided within n_max bundles, in either direction), SE)."""
        return self._mean_se((self.side != 0).all(axis=1))

    def p_full_ranking(self) -> tuple[float, float]:
        """(P(every pair decided, each in its true direction), SE); 0 if two policies are equal."""
        truth = self._truth()
        if (truth == 0).any():
            return 0.0, 0.0
        return self._mean_se((self.side == truth[None, :]).all(axis=1))

    def per_pair(self) -> list[dict[str, float]]:
        """Per pair: P(decide), P(correct direction), P(wrong direction), E[bundles until it stops]
        (n_max when undecided), each with its standard error."""
        truth = self._truth()
        out = []
        for q, (i, j) in enumerate(self.pairs):
            dec = self.side[:, q] != 0
            stop = np.where(dec, self.when[:, q] + 1, self.n_max)
            row = {"a": i, "b": j, "p_a": self.p[i], "p_b": self.p[j]}
            for name, x in (("p_decide", dec), ("p_correct", (self.side[:, q] == truth[q]) & dec & (truth[q] != 0)),
                            ("p_wrong", dec & (self.side[:, q] != truth[q])), ("expected_bundles", stop)):
                row[name], row[name + "_se"] = self._mean_se(x)
            out.append(row)
        return out


def simulate_family(p: Sequence[float], n_max: int, alpha: float = 0.05, correction: Correction = "holm",
                    mode: Mode = "strict", null: Null = "independent", n_sessions: int = 10000,
                    seed: int = 0, chunk: int = 5000) -> FamilySimulation:
    """Seeded simulation of whole sessions: k = len(p) policies, independent Bernoulli(p_i)
    outcomes per bundle, every pair's Lai test under ``correction`` (the same ladder and decision
    rule as :func:`run_family`). Sessions are drawn in chunks from one numpy Generator(seed).

    Parameters
    ----------
    p : sequence of float
        The true success probability of each policy (equal entries make true-null pairs).
    n_max : int
        Bundles per session (each bundle: one rollout of every policy).
    alpha : float, default 0.05
        The family-wise level of the procedure.
    correction : {"bonferroni", "holm", "shaffer"}, default "holm"
        The multiplicity correction of the sequential family.
    mode : {"strict", "per-direction"}, default "strict"
        Whether the level bounds both directions together or each direction.
    null : {"independent", "discordant"}, default "independent"
        The null the boundaries are calibrated under.
    n_sessions : int, default 10000
        The number of simulated sessions.
    seed : int, default 0
        Seed of the numpy Generator; the same arguments give the same draw.
    chunk : int, default 5000
        Sessions drawn per call of the Generator (bounds memory).

    Returns
    -------
    FamilySimulation
        The decision time and side of every pair in every session, with the seed; its methods
        estimate FWER, power and bundles used with standard errors.

    Raises
    ------
    ValueError
        Fewer than 2 policies, or the ladder cannot be built (see :func:`ladder`).
    """
    p = tuple(float(x) for x in p)
    k = len(p)
    if k < 2:
        raise ValueError("a session compares at least 2 policies")
    pairs = list(combinations(range(k), 2))
    m = len(pairs)
    lad = ladder(int(n_max), float(alpha), m, correction, mode, null)
    divisor = level_index_fn(correction, m, k, pairs)
    rng = np.random.default_rng(seed)
    whens, sides = [], []
    left = int(n_sessions)
    pv = np.asarray(p)
    while left > 0:
        n_s = min(chunk, left)
        left -= n_s
        x = rng.random((n_s, int(n_max), k)) < pv
        tau = np.empty((n_s, m, lad.n_levels), dtype=np.int64)
        side = np.empty((n_s, m, lad.n_levels), dtype=np.int64)
        for q, (i, j) in enumerate(pairs):
            tau[:, q], side[:, q] = batch_crossings(x[:, :, i], x[:, :, j], lad)
        when, dside, _ = decide_family(tau, side, m, correction, divisor)
        whens.append(when)
        sides.append(dside)
    return FamilySimulation(p, int(n_max), float(alpha), correction, mode, null, int(n_sessions), int(seed),
                            np.concatenate(whens), np.concatenate(sides))
