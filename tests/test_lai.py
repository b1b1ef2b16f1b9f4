"""Tests for the exactly calibrated Lai (1988) sequential paired test (lbmstats.lai).

Every guarantee is checked by an independent computation: brute-force enumeration of all outcome
sequences, scipy's binomial law, a direct pair-level DP written here, or seeded Monte Carlo with a
tolerance of 4 standard errors.
"""

from __future__ import annotations

import itertools
import json
import math

import numpy as np
import pytest
from scipy import stats

from lbmstats import calibration_cache, lai
from lbmstats.lai import LaiTest


@pytest.fixture(autouse=True)
def _isolated_cache(tmp_path, monkeypatch):
    """Every test gets its own empty disk cache and a cold in-memory cache."""
    monkeypatch.setenv(calibration_cache.ENV_VAR, str(tmp_path / "cache"))
    lai._calibrate_cached.cache_clear()
    yield
    lai._calibrate_cached.cache_clear()


def _null_error(boundary: np.ndarray, null: str = "independent") -> float:
    return sum(lai.type_one_error_for_boundary(boundary, null))


def _feasible(boundary: np.ndarray, alpha: float, mode: str, null: str = "independent") -> bool:
    pa, pb = lai.type_one_error_for_boundary(boundary, null)
    return pa + pb <= alpha if mode == "strict" else max(pa, pb) <= alpha


# ------------------------------------------------------------------------------------------------
# Lai's g / h
# ------------------------------------------------------------------------------------------------
def _h_spec(t: float) -> float:
    """h(t) typed directly from the spec, piece by piece (independent of lai.py's g-form)."""
    if t < 0.01:
        return math.sqrt(t * (2 * math.log(1 / t) + math.log(math.log(1 / t))
                              - math.log(4 * math.pi) - 3 * math.exp(-0.016 / math.sqrt(t))))
    if t < 0.1:
        return 0.39 - 0.015 / math.sqrt(t)
    if t < 0.8:
        return math.exp(-0.69 * t - 1)
    return 0.25 * math.sqrt(2 / math.pi) * (t**-0.5 - 5 / (48 * math.pi * t**2.5))


@pytest.mark.parametrize("t", [1e-12, 1e-6, 0.003, 0.0099, 0.01, 0.05, 0.0999, 0.1, 0.5, 0.8, 3.0, 1e4])
def test_g_matches_spec_formula(t):
    h = _h_spec(t)
    assert lai.lai_g(t) == pytest.approx(h * h / (2 * t), rel=1e-12)
    assert lai.lai_h(t) == pytest.approx(h, rel=1e-12)


def test_g_pinned_values():
    # Hand-evaluated from the spec's formula (4 significant digits are enough to pin the branch).
    assert float(lai.lai_h(0.1)) == pytest.approx(math.exp(-1.069), rel=1e-12)
    assert float(lai.lai_h(0.04)) == pytest.approx(0.39 - 0.075, rel=1e-12)
    assert float(lai.lai_g(0.04)) == pytest.approx(0.315**2 / 0.08, rel=1e-12)
    assert float(lai.lai_h(1.0)) == pytest.approx(0.25 * math.sqrt(2 / math.pi) * (1 - 5 / (48 * math.pi)))
    assert float(lai.lai_g(0.0)) == math.inf


def test_g_breakpoints_are_nearly_continuous_and_decreasing_within_pieces():
    """Lai's approximation is discontinuous: h jumps up by 0.97% at t=0.01 and 0.23% at t=0.1,
    and down by 0.17% at t=0.8 (g: +1.95%, +0.46%, -0.34%).  We report, not fix, these jumps."""
    eps = 1e-12
    jumps = {}
    for b in (0.01, 0.1, 0.8):
        left, right = float(lai.lai_h(b - eps)), float(lai.lai_h(b))
        jumps[b] = right / left - 1
        assert abs(jumps[b]) < 0.012, (b, jumps[b])
    assert jumps[0.01] > 0.009 and jumps[0.1] > 0.002 and jumps[0.8] < -0.001
    # g is strictly decreasing inside every piece
    for lo, hi in ((1e-9, 0.01), (0.01, 0.1), (0.1, 0.8), (0.8, 50.0)):
        t = np.geomspace(lo, hi, 2000, endpoint=False)
        assert np.all(np.diff(lai.lai_g(t)) < 0)


# ------------------------------------------------------------------------------------------------
# The exact DP against independent computations
# ------------------------------------------------------------------------------------------------
def _brute_force_absorption(boundary: np.ndarray, q: float) -> tuple[np.ndarray, np.ndarray]:
    """Enumerate all 2^n discordant sequences and record where the test stops."""
    n = len(boundary)
    f_a, f_b = np.zeros(n), np.zeros(n)
    for seq in itertools.product((0, 1), repeat=n):
        wins = 0
        for d, x in enumerate(seq, start=1):
            wins += x
            k = boundary[d - 1]
            if k > 0 and (wins >= k or d - wins >= k):
                # each stopping prefix (probability q^w (1-q)^(d-w)) appears once per each of
                # its 2^(n-d) completions in the enumeration
                weight = q**wins * (1 - q) ** (d - wins) / 2 ** (n - d)
                (f_a if wins >= k else f_b)[d - 1] += weight
                break
    return f_a, f_b


@pytest.mark.parametrize("seed", [0, 1, 2])
@pytest.mark.parametrize("q", [0.5, 0.3])
def test_dp_equals_brute_force_enumeration(seed, q):
    rng = np.random.default_rng(seed)
    n = 11
    boundary = np.zeros(n, dtype=np.int64)
    for d in range(1, n + 1):
        if rng.random() < 0.6:
            boundary[d - 1] = rng.integers(d // 2 + 1, d + 1)
    f_a, f_b = lai.absorption_probabilities(boundary, q)
    g_a, g_b = _brute_force_absorption(boundary, q)
    np.testing.assert_allclose(f_a, g_a, rtol=1e-12, atol=1e-15)
    np.testing.assert_allclose(f_b, g_b, rtol=1e-12, atol=1e-15)


@pytest.mark.parametrize("n,k", [(10, 8), (25, 18), (200, 115)])
def test_dp_single_look_equals_scipy_binomial(n, k):
    boundary = np.zeros(n, dtype=np.int64)
    boundary[-1] = k
    pa, pb = lai.type_one_error_for_boundary(boundary, "discordant")
    assert pa == pytest.approx(stats.binom.sf(k - 1, n, 0.5), rel=1e-10)
    assert pb == pytest.approx(pa, rel=1e-12)


@pytest.mark.parametrize("n_max,d,k", [(10, 6, 5), (40, 25, 18), (300, 140, 85)])
def test_independent_null_single_look_equals_scipy(n_max, d, k):
    """One look at the d-th discordant pair: P(a>b) = P(Bin(d,1/2) >= k) * P(Bin(n_max,1/2) >= d)."""
    boundary = np.zeros(n_max, dtype=np.int64)
    boundary[d - 1] = k
    pa, pb = lai.type_one_error_for_boundary(boundary)  # default null: independent
    expected = stats.binom.sf(k - 1, d, 0.5) * stats.binom.sf(d - 1, n_max, 0.5)
    assert pa == pytest.approx(expected, rel=1e-10)
    assert pb == pytest.approx(pa, rel=1e-12)


def test_dp_no_boundary_and_full_boundary():
    assert lai.type_one_error_for_boundary(np.zeros(30, dtype=np.int64)) == (0.0, 0.0)
    full = lai.boundary_for_c(math.inf, 30)
    np.testing.assert_array_equal(full, np.arange(1, 31) // 2 + 1)
    assert _null_error(full, "discordant") == pytest.approx(1.0, rel=1e-14)
    # independent null: rejects at the first discordant pair, which exists w.p. 1 - 2^-30
    assert _null_error(full) == pytest.approx(1.0 - 2.0**-30, rel=1e-14)


def test_unknown_null_is_rejected():
    with pytest.raises(ValueError, match="null"):
        lai.type_one_error_for_boundary(np.zeros(3, dtype=np.int64), "dependent")
    with pytest.raises(ValueError, match="r must be"):
        lai.null_errors_for_boundary(np.zeros(3, dtype=np.int64), 1.5)


# ------------------------------------------------------------------------------------------------
# The pair-level ("independent") null against independent computations
# ------------------------------------------------------------------------------------------------
def _brute_force_pair_level_null(boundary: np.ndarray) -> tuple[float, float]:
    """Enumerate all 3^n pair sequences (concordant 1/2, A-wins 1/4, B-wins 1/4) at p_A = p_B = 1/2."""
    n = len(boundary)
    pa = pb = 0.0
    for seq in itertools.product((0, 1, 2), repeat=n):  # 0 concordant, 1 A wins, 2 B wins
        d = wins = 0
        for x in seq:
            if x == 0:
                continue
            d += 1
            wins += x == 1
            k = boundary[d - 1]
            if k > 0 and (wins >= k or d - wins >= k):
                # exact probability of the whole sequence (completions are counted separately)
                weight = math.prod(0.5 if y == 0 else 0.25 for y in seq)
                if wins >= k:
                    pa += weight
                else:
                    pb += weight
                break
    return pa, pb


@pytest.mark.parametrize("seed", [0, 1, 2])
def test_independent_null_equals_brute_force_enumeration(seed):
    rng = np.random.default_rng(100 + seed)
    n = 8
    boundary = np.zeros(n, dtype=np.int64)
    for d in range(1, n + 1):
        if rng.random() < 0.6:
            boundary[d - 1] = rng.integers(d // 2 + 1, d + 1)
    pa, pb = lai.type_one_error_for_boundary(boundary, "independent")
    ga, gb = _brute_force_pair_level_null(boundary)
    assert pa == pytest.approx(ga, rel=1e-12, abs=1e-15)
    assert pb == pytest.approx(gb, rel=1e-12, abs=1e-15)


def test_calibrated_test_equals_enumeration_of_all_4n_joint_outcomes():
    """The calibrated default test, run on every one of the 4^7 (A, B) outcome sequences at
    p = 1/2 (each of probability 4^-7), rejects with exactly the reported type-I error."""
    n_max = 7
    test = LaiTest(n_max, 0.3)
    assert np.count_nonzero(test.boundary) > 0
    hits = {"a>b": 0, "b>a": 0, "undecided": 0}
    for seq in itertools.product(((0, 0), (0, 1), (1, 0), (1, 1)), repeat=n_max):
        hits[test.run([s[0] for s in seq], [s[1] for s in seq]).decision] += 1
    total = 4**n_max
    assert test.calibration.p_a_null == pytest.approx(hits["a>b"] / total, rel=1e-12)
    assert test.calibration.p_b_null == pytest.approx(hits["b>a"] / total, rel=1e-12)
    assert test.type_one_error <= 0.3


@pytest.mark.parametrize("r", [0.05, 0.3, 0.5, 0.9])
def test_null_errors_equal_operating_characteristics(r):
    test = LaiTest(150, 0.05)
    p = 0.5 * (1 - math.sqrt(1 - 2 * r)) if r <= 0.5 else None
    pa, pb = lai.null_errors_for_boundary(test.boundary, r)
    if p is not None:  # equal independent policies with 2p(1-p) = r
        oc = test.operating_characteristics(p, p)
        assert pa == pytest.approx(oc.p_a_better, rel=1e-11)
        assert pb == pytest.approx(oc.p_b_better, rel=1e-11)
    # general r: binomial mixture of the first-passage law, computed here term by term
    f_a, _ = lai.absorption_probabilities(test.boundary, 0.5)
    mix = sum(f_a[d - 1] * stats.binom.sf(d - 1, 150, r) for d in range(1, 151))
    assert pa == pytest.approx(mix, rel=1e-11)


def test_p_one_half_is_the_worst_case_over_equal_independent_policies():
    """Type-I = E[F(D)], D ~ Bin(n_max, 2p(1-p)), F nondecreasing => nondecreasing in r = 2p(1-p),
    maximal at p = 1/2, and never above the all-discordant value."""
    for n_max, alpha in ((60, 0.05), (200, 0.01)):
        test = LaiTest(n_max, alpha)
        ps = np.linspace(0.0, 0.5, 41)
        errs = []
        for p in ps:
            oc = test.operating_characteristics(float(p), float(p))
            errs.append(oc.p_a_better + oc.p_b_better)
        errs = np.array(errs)
        assert np.all(np.diff(errs) >= -1e-15)  # r = 2p(1-p) increases on [0, 1/2]
        assert errs[-1] == pytest.approx(test.type_one_error, rel=1e-12)
        assert errs.max() <= alpha
        for p in (0.6, 0.75, 0.99):  # symmetric in p <-> 1-p
            oc = test.operating_characteristics(p, p)
            assert oc.p_a_better + oc.p_b_better <= test.type_one_error + 1e-15
        # the same boundary under the all-discordant null (r = 1) errs more
        assert _null_error(test.boundary, "discordant") > test.type_one_error
        rs = np.linspace(0, 1, 21)
        by_r = [sum(lai.null_errors_for_boundary(test.boundary, float(r))) for r in rs]
        assert np.all(np.diff(by_r) >= -1e-15)


def test_boundary_is_least_w_above_half_that_crosses():
    n_max, c = 120, 3e-4
    b = lai.boundary_for_c(c, n_max)
    for n in range(1, n_max + 1):
        thr = float(lai.lai_g(c * n))
        crossing = [w for w in range(n // 2 + 1, n + 1)
                    if w / n > 0.5 and n * stats.entropy([w / n, 1 - w / n], [0.5, 0.5]) >= thr]
        assert b[n - 1] == (min(crossing) if crossing else 0), n


# ------------------------------------------------------------------------------------------------
# Calibration: validity and maximality
# ------------------------------------------------------------------------------------------------
def _check_calibration(n_max: int, alpha: float, mode: str,
                       null: str = "independent") -> lai.LaiCalibration:
    cal = lai.calibrate(n_max, alpha, mode, null)
    assert cal.null == null
    # the stored region is the one of c, and its exact error satisfies the constraint
    np.testing.assert_array_equal(lai.boundary_for_c(cal.c, n_max), cal.boundary)
    pa, pb = lai.type_one_error_for_boundary(cal.boundary, null)
    assert cal.type_one_error == pytest.approx(pa + pb, rel=1e-14, abs=1e-300)
    if mode == "strict":
        assert pa + pb <= alpha
    else:
        assert max(pa, pb) <= alpha
    # maximality: the next step of the boundary (c_sup, within 1e-12 relative) violates it
    assert cal.c < cal.c_sup <= cal.c * (1 + 1e-12)
    nxt = lai.boundary_for_c(cal.c_sup, n_max)
    # exactly one more rejecting state per side (k*(n) drops by one at a single n)
    assert _n_states(nxt) == _n_states(cal.boundary) + 1
    assert not _feasible(nxt, alpha, mode, null)
    pa_next, pb_next = lai.type_one_error_for_boundary(nxt, null)
    assert max(pa_next, pb_next) > (alpha / 2 if mode == "strict" else alpha)
    return cal


def _n_states(boundary: np.ndarray) -> int:
    """Number of rejecting (n, w) states on one side: w in [k*(n), n]."""
    n = np.arange(1, len(boundary) + 1)
    return int(np.where(boundary > 0, n - boundary + 1, 0).sum())


@pytest.mark.parametrize("null", lai.NULLS)
@pytest.mark.parametrize("n_max", [1, 2, 5, 10, 50, 200])
@pytest.mark.parametrize("alpha", [0.05, 0.01, 0.001])
def test_strict_type_one_error_and_maximality(n_max, alpha, null):
    cal = _check_calibration(n_max, alpha, "strict", null)
    assert cal.type_one_error <= alpha


@pytest.mark.parametrize("alpha", [0.05, 0.001])
def test_default_null_n_max_1000(alpha):
    """The default (independent) null at the largest budget of the grid, in the fast suite."""
    cal = _check_calibration(1000, alpha, "strict")
    assert 0.999 * alpha < cal.type_one_error <= alpha
    assert LaiTest(1000, alpha).boundary is cal.boundary  # the default everywhere


@pytest.mark.slow
@pytest.mark.parametrize("null", lai.NULLS)
@pytest.mark.parametrize("n_max", [500, 1000])
@pytest.mark.parametrize("alpha", [0.05, 0.05 / 3, 0.01, 0.005, 0.001])
@pytest.mark.parametrize("mode", ["strict", "per-direction"])
def test_type_one_error_and_maximality_large_grid(n_max, alpha, mode, null):
    _check_calibration(n_max, alpha, mode, null)


@pytest.mark.parametrize("n_max,alpha", [(50, 0.05), (200, 0.05), (200, 0.01)])
def test_independent_null_is_less_conservative_than_discordant(n_max, alpha):
    ind = lai.calibrate(n_max, alpha)
    dis = lai.calibrate(n_max, alpha, null="discordant")
    assert ind.null == "independent" and dis.null == "discordant"
    assert ind.c > dis.c
    assert np.all(ind.boundary[dis.boundary > 0] <= dis.boundary[dis.boundary > 0])
    # the discordant calibration, judged under the pair-level null, wastes most of alpha
    assert _null_error(dis.boundary) < 0.6 * alpha


@pytest.mark.parametrize("n_max,alpha", [(50, 0.05), (200, 0.01)])
def test_per_direction_bounds_each_side_and_is_less_conservative(n_max, alpha):
    per = _check_calibration(n_max, alpha, "per-direction")
    strict = lai.calibrate(n_max, alpha, "strict")
    assert max(per.p_a_null, per.p_b_null) <= alpha
    assert per.c >= strict.c and per.type_one_error >= strict.type_one_error
    # symmetric region => both sides equal, and strict(2 alpha) == per-direction(alpha) region
    assert per.p_a_null == pytest.approx(per.p_b_null, rel=1e-12)
    np.testing.assert_array_equal(lai.calibrate(n_max, 2 * alpha, "strict").boundary, per.boundary)


def _dense_scan_best_feasible(n_max: int, alpha: float, mode: str, lo: float, hi: float,
                              points: int, null: str = "independent") -> float:
    best, memo = 0.0, {}
    for c in np.geomspace(lo, hi, points):
        b = lai.boundary_for_c(float(c), n_max)
        key = b.tobytes()
        if key not in memo:
            memo[key] = _feasible(b, alpha, mode, null)
        if memo[key]:
            best = max(best, float(c))
    return best


@pytest.mark.parametrize("n_max,alpha,mode", [(20, 0.05, "strict"), (60, 0.2, "strict"),
                                              (40, 0.1, "per-direction")])
def test_no_feasible_c_above_the_calibrated_one(n_max, alpha, mode):
    cal = lai.calibrate(n_max, alpha, mode)
    best = _dense_scan_best_feasible(n_max, alpha, mode, cal.c / 20, cal.c * 20, 1500)
    assert cal.c * (1 - 0.01) < best < cal.c_sup


def test_non_monotone_error_is_handled_exactly():
    """Lai's h jumps up at t=0.01, so states can *leave* the region as c grows and the error is not
    monotone in c.  For n_max=150, per-direction alpha=0.03 (all-discordant null) the feasible set
    has a gap just below the returned c: plain bisection from below would stop too early, our c is
    the true supremum."""
    n_max, alpha, mode, null = 150, 0.03, "per-direction", "discordant"
    cal = _check_calibration(n_max, alpha, mode, null)
    assert cal.n_segments_scanned >= 2
    grid = np.geomspace(cal.c / 1.03, cal.c, 600)
    infeasible_below = [c for c in grid
                        if not _feasible(lai.boundary_for_c(float(c), n_max), alpha, mode, null)]
    assert infeasible_below, "expected a gap in the feasible set below c"
    best = _dense_scan_best_feasible(n_max, alpha, mode, cal.c / 1.5, cal.c * 1.5, 3000, null)
    assert cal.c * (1 - 0.01) < best < cal.c_sup


def test_alpha_too_small_never_rejects():
    test = LaiTest(3, alpha=0.001)
    np.testing.assert_array_equal(test.boundary, np.zeros(3))
    assert test.type_one_error == 0.0
    for xa in itertools.product((0, 1), repeat=3):
        for xb in itertools.product((0, 1), repeat=3):
            assert test.run(xa, xb).decision == "undecided"
    oc = test.operating_characteristics(1.0, 0.0)
    assert oc.p_undecided == 1.0 and oc.expected_pairs == 3
    # the least c with a rejecting state really is infeasible
    assert not _feasible(lai.boundary_for_c(test.calibration.c_sup, 3), 0.001, "strict")


def test_boundary_is_read_only_and_lai_boundary_matches():
    test = LaiTest(50, 0.05)
    with pytest.raises(ValueError):
        test.boundary[0] = 3
    np.testing.assert_array_equal(lai.lai_boundary(50, 0.05, "strict"), test.boundary)
    assert lai.lai_boundary(50, 0.05) is lai.lai_boundary(50, 0.05)  # memory cache


# ------------------------------------------------------------------------------------------------
# Operating characteristics
# ------------------------------------------------------------------------------------------------
def _pair_level_dp(boundary: np.ndarray, p_a: float, p_b: float):
    """Direct DP over pairs with state (discordant count, wins for A) -- O(n^3), for checking."""
    n_max = len(boundary)
    da, db = p_a * (1 - p_b), p_b * (1 - p_a)
    conc = 1 - da - db
    state = np.zeros((n_max + 1, n_max + 1))
    state[0, 0] = 1.0
    stop_a, stop_b = np.zeros(n_max), np.zeros(n_max)
    for i in range(1, n_max + 1):
        new = conc * state
        new[1:, 1:] += da * state[:-1, :-1]
        new[1:, :] += db * state[:-1, :]
        for d in range(1, n_max + 1):
            k = boundary[d - 1]
            if k > 0:
                stop_a[i - 1] += new[d, k:].sum()
                new[d, k:] = 0
                stop_b[i - 1] += new[d, : d - k + 1].sum()
                new[d, : d - k + 1] = 0
        state = new
    return stop_a, stop_b


@pytest.mark.parametrize("p_a,p_b", [(0.7, 0.4), (0.5, 0.5), (0.2, 0.9), (1.0, 0.3)])
def test_operating_characteristics_equal_pair_level_dp(p_a, p_b):
    test = LaiTest(40, 0.2)
    oc = test.operating_characteristics(p_a, p_b)
    sa, sb = _pair_level_dp(test.boundary, p_a, p_b)
    np.testing.assert_allclose(oc.stopping_time_pmf, sa + sb, rtol=1e-10, atol=1e-15)
    assert oc.p_a_better == pytest.approx(sa.sum(), rel=1e-10, abs=1e-15)
    assert oc.p_b_better == pytest.approx(sb.sum(), rel=1e-10, abs=1e-15)
    assert oc.p_a_better + oc.p_b_better + oc.p_undecided == pytest.approx(1.0, abs=1e-12)
    n = np.arange(1, 41)
    assert oc.expected_pairs == pytest.approx(n @ (sa + sb) + 40 * (1 - sa.sum() - sb.sum()))


def test_operating_characteristics_brute_force_small():
    """All 4^n joint outcome sequences for n_max=6, weighted by their probability."""
    n_max, p_a, p_b = 6, 0.8, 0.35
    test = LaiTest(n_max, 0.5)
    assert np.count_nonzero(test.boundary) > 0
    probs = {(1, 1): p_a * p_b, (1, 0): p_a * (1 - p_b), (0, 1): (1 - p_a) * p_b,
             (0, 0): (1 - p_a) * (1 - p_b)}
    acc = {"a>b": 0.0, "b>a": 0.0, "undecided": 0.0}
    exp_pairs = 0.0
    for seq in itertools.product(probs, repeat=n_max):
        w = math.prod(probs[s] for s in seq)
        res = test.run([s[0] for s in seq], [s[1] for s in seq])
        acc[res.decision] += w
        exp_pairs += w * res.stopped_at
    oc = test.operating_characteristics(p_a, p_b)
    assert oc.p_a_better == pytest.approx(acc["a>b"], rel=1e-12)
    assert oc.p_b_better == pytest.approx(acc["b>a"], rel=1e-12, abs=1e-15)
    assert oc.p_undecided == pytest.approx(acc["undecided"], rel=1e-12)
    assert oc.expected_pairs == pytest.approx(exp_pairs, rel=1e-12)


def test_equal_policies_error_bounded_by_worst_case():
    test = LaiTest(200, 0.05)
    for p in (0.1, 0.5, 0.9):
        oc = test.operating_characteristics(p, p)
        assert oc.p_a_better == pytest.approx(oc.p_b_better, rel=1e-9)
        assert oc.p_a_better + oc.p_b_better <= test.type_one_error + 1e-15
    degenerate = test.operating_characteristics(1.0, 1.0)  # never discordant
    assert degenerate.p_undecided == 1.0 and degenerate.expected_pairs == 200


# ------------------------------------------------------------------------------------------------
# Seeded Monte Carlo cross-checks (tolerance: 4 standard errors)
# ------------------------------------------------------------------------------------------------
def test_monte_carlo_type_one_error_pair_level_null():
    """Default null: A, B independent Bernoulli(1/2) per pair, simulated at the pair level."""
    test = LaiTest(200, 0.05)
    rng = np.random.default_rng(20261213)
    sims = 20000
    xa = rng.random((sims, 200)) < 0.5
    xb = rng.random((sims, 200)) < 0.5
    res = [test.run(ra, rb).decision for ra, rb in zip(xa, xb)]
    for side, p in (("a>b", test.calibration.p_a_null), ("b>a", test.calibration.p_b_null)):
        p_hat = sum(d == side for d in res) / sims
        assert abs(p_hat - p) < 4 * math.sqrt(p * (1 - p) / sims)
    p_hat = sum(d != "undecided" for d in res) / sims
    se = math.sqrt(test.type_one_error * (1 - test.type_one_error) / sims)
    assert abs(p_hat - test.type_one_error) < 4 * se
    assert 0.045 < test.type_one_error <= 0.05


def test_monte_carlo_type_one_error_worst_case():
    test = LaiTest(200, 0.05, null="discordant")
    rng = np.random.default_rng(20260101)
    sims = 20000
    # worst case: every pair discordant, fair coin
    a = rng.random((sims, 200)) < 0.5
    hits = sum(test.run(row, ~row).decision != "undecided" for row in a)
    p_hat = hits / sims
    se = math.sqrt(test.type_one_error * (1 - test.type_one_error) / sims)
    assert abs(p_hat - test.type_one_error) < 4 * se


def test_monte_carlo_power_and_expected_stopping_time():
    test = LaiTest(100, 0.05)
    p_a, p_b = 0.75, 0.45
    oc = test.operating_characteristics(p_a, p_b)
    rng = np.random.default_rng(7)
    sims = 10000
    xa = rng.random((sims, 100)) < p_a
    xb = rng.random((sims, 100)) < p_b
    results = [test.run(ra, rb) for ra, rb in zip(xa, xb)]
    dec_a = np.array([r.decision == "a>b" for r in results])
    used = np.array([r.stopped_at for r in results], dtype=float)
    se_p = math.sqrt(oc.p_a_better * (1 - oc.p_a_better) / sims)
    assert abs(dec_a.mean() - oc.p_a_better) < 4 * se_p
    sd_t = math.sqrt(float(np.arange(1, 101) ** 2 @ oc.stopping_time_pmf)
                     + 100**2 * oc.p_undecided - oc.expected_pairs**2)
    assert abs(used.mean() - oc.expected_pairs) < 4 * sd_t / math.sqrt(sims)
    # stopping-time distribution: chi-square-free check of the CDF at a few points (4 SE each)
    for m in (10, 30, 60):
        p = float(oc.stopping_time_pmf[:m].sum())
        emp = float(np.mean([(r.decision != "undecided") and r.stopped_at <= m for r in results]))
        assert abs(emp - p) < 4 * math.sqrt(p * (1 - p) / sims) + 1e-12


# ------------------------------------------------------------------------------------------------
# run / update
# ------------------------------------------------------------------------------------------------
def test_run_equals_sequential_updates():
    rng = np.random.default_rng(11)
    test = LaiTest(80, 0.1)
    for rep in range(200):
        m = int(rng.integers(0, 81))
        pa, pb = rng.uniform(0.2, 0.9, size=2)
        xa = rng.random(m) < pa
        xb = rng.random(m) < pb
        test.reset()
        decisions = [test.update(bool(x), int(y)) for x, y in zip(xa, xb)]
        assert test.result == test.run(xa, xb), rep
        # once decided, stays decided
        first = next((i for i, d in enumerate(decisions) if d != "undecided"), None)
        if first is not None:
            assert set(decisions[first:]) == {decisions[first]}


def test_concordant_pairs_never_move_the_state():
    rng = np.random.default_rng(3)
    test = LaiTest(300, 0.05)
    xa = rng.random(60) < 0.8
    xb = ~xa | (rng.random(60) < 0.2)
    disc = xa != xb
    base = test.run(xa[disc], xb[disc])
    # interleave concordant (1,1)/(0,0) pairs: decision and counts are unchanged
    ya, yb = [], []
    for a, b in zip(xa[disc], xb[disc]):
        for _ in range(int(rng.integers(0, 4))):
            c = bool(rng.random() < 0.5)
            ya.append(c)
            yb.append(c)
        ya.append(a)
        yb.append(b)
    padded = test.run(ya, yb)
    assert (padded.decision, padded.n_discordant, padded.wins_a, padded.wins_b) == (
        base.decision, base.n_discordant, base.wins_a, base.wins_b)
    test.reset()
    for _ in range(5):
        assert test.update(1, 1) == "undecided" and test.update(0, 0) == "undecided"
    assert (test.result.n_discordant, test.result.wins_a, test.result.n_pairs) == (0, 0, 10)


def test_result_fields():
    test = LaiTest(20, 0.05)
    k1 = int(test.boundary[test.boundary > 0][0])
    n1 = int(np.argmax(test.boundary > 0)) + 1
    # A wins every discordant pair: stops exactly at the first n with k*(n) <= n
    xa = [1] * 20
    xb = [0] * 20
    res = test.run(xa, xb)
    assert res.decision == "a>b" and res.stopped_at == n1 and k1 <= n1
    assert (res.n_pairs, res.n_discordant, res.wins_a, res.wins_b) == (20, n1, n1, 0)
    assert (res.n_max, res.alpha, res.c, res.mode) == (20, 0.05, test.c, "strict")
    assert test.run(xb, xa).decision == "b>a"
    assert test.run([1, 0], [1, 0]) == lai.LaiResult("undecided", 2, 2, 0, 0, 0, 20, 0.05, test.c)
    with pytest.raises(AttributeError):
        res.decision = "b>a"


# ------------------------------------------------------------------------------------------------
# Validation
# ------------------------------------------------------------------------------------------------
@pytest.mark.parametrize("kwargs,match", [
    ({"n_max": 0}, "n_max"), ({"n_max": 2.5}, "n_max"), ({"n_max": True}, "n_max"),
    ({"n_max": 10, "alpha": 0.0}, "alpha"), ({"n_max": 10, "alpha": 1.0}, "alpha"),
    ({"n_max": 10, "alpha": float("nan")}, "alpha"), ({"n_max": 10, "alpha": "0.05"}, "alpha"),
    ({"n_max": 10, "mode": "two-sided"}, "mode"), ({"n_max": 10, "null": "dependent"}, "null"),
    ({"n_max": 10, "null": None}, "null"),
])
def test_constructor_validation(kwargs, match):
    with pytest.raises(ValueError, match=match):
        LaiTest(**kwargs)


@pytest.mark.parametrize("xa,xb,match", [
    ([1, 0], [1], "same length"), ([1] * 11, [0] * 11, "exceed"), ([1, 2], [0, 0], r"xa\[1\] = 2"),
    ([0, 0], [0.5, 1], r"xb\[0\] = 0.5"), ([0, float("nan")], [0, 0], r"xa\[1\]"),
    (["1", "0"], [0, 0], "dtype"), ([[1, 0]], [[1, 0]], "1-D"), ([1, None], [0, 0], r"xa\[1\]"),
])
def test_run_validation(xa, xb, match):
    with pytest.raises(ValueError, match=match):
        LaiTest(10).run(xa, xb)


def test_update_validation_and_budget():
    test = LaiTest(3, 0.5)
    with pytest.raises(ValueError, match="boolean-like"):
        test.update(2, 0)
    for _ in range(3):
        test.update(np.True_, 0.0)
    with pytest.raises(ValueError, match="n_max=3"):
        test.update(1, 0)
    with pytest.raises(ValueError, match="p_a"):
        test.operating_characteristics(1.5, 0.5)


# ------------------------------------------------------------------------------------------------
# Disk cache
# ------------------------------------------------------------------------------------------------
def _cache_file(n_max, alpha, mode, null="independent"):
    return calibration_cache.cache_path("lai", lai._cache_key(n_max, alpha, mode, null))


def test_second_construction_reads_disk_cache(monkeypatch, tmp_path):
    first = LaiTest(120, 0.01)
    path = _cache_file(120, 0.01, "strict")
    assert path.is_file() and path.parent.parent == tmp_path / "cache"
    assert not [p for p in path.parent.iterdir() if p.name.startswith(".tmp-")]  # atomic write
    lai._calibrate_cached.cache_clear()

    def boom(*args):
        raise AssertionError("recomputed although a valid cache file exists")

    monkeypatch.setattr(lai, "_calibrate_uncached", boom)
    second = LaiTest(120, 0.01)
    np.testing.assert_array_equal(second.boundary, first.boundary)
    assert (second.c, second.type_one_error) == (first.c, first.type_one_error)


@pytest.mark.parametrize("corruption",
                         ["garbage", "truncated", "wrong_boundary", "wrong_key", "consistent_but_invalid"])
def test_corrupt_cache_is_ignored_and_recomputed(monkeypatch, corruption):
    ref = LaiTest(60, 0.05)
    path = _cache_file(60, 0.05, "strict")
    payload = json.loads(path.read_text())
    if corruption == "garbage":
        path.write_bytes(b"\x00\xffnot json")
    elif corruption == "truncated":
        path.write_text(path.read_text()[:40])
    elif corruption == "wrong_boundary":
        # a boundary that rejects more (would violate alpha) must not be trusted
        payload["value"]["boundary"] = [max(k - 1, n // 2 + 1) if k else 0
                                        for n, k in enumerate(payload["value"]["boundary"], 1)]
        path.write_text(json.dumps(payload))
    elif corruption == "consistent_but_invalid":
        # c and boundary agree with each other, but the region violates alpha: error is re-checked
        big_c = payload["value"]["c"] * 10
        payload["value"]["c"] = big_c
        payload["value"]["boundary"] = [int(k) for k in lai.boundary_for_c(big_c, 60)]
        path.write_text(json.dumps(payload))
    else:
        payload["key"]["n_max"] = 61
        path.write_text(json.dumps(payload))
    lai._calibrate_cached.cache_clear()
    calls = []
    real = lai._calibrate_uncached
    monkeypatch.setattr(lai, "_calibrate_uncached", lambda *a: calls.append(a) or real(*a))
    again = LaiTest(60, 0.05)
    assert calls == [(60, 0.05, "strict", "independent")]
    np.testing.assert_array_equal(again.boundary, ref.boundary)
    assert json.loads(path.read_text())["value"]["boundary"] == [int(k) for k in ref.boundary]


def test_cache_key_separates_parameters():
    keys = {_cache_file(n, a, m, z) for n in (10, 11) for a in (0.05, 0.01) for m in lai.MODES
            for z in lai.NULLS}
    assert len(keys) == 16
    assert lai._cache_key(10, 0.05, "strict")["format"] == lai.CACHE_FORMAT_VERSION >= 2


def test_each_null_has_its_own_cache_entry_and_format_1_files_are_not_reused(monkeypatch):
    dis = LaiTest(80, 0.05, null="discordant")
    assert _cache_file(80, 0.05, "strict", "discordant").is_file()
    assert not _cache_file(80, 0.05, "strict").is_file()
    # a format-1 file (no null in the key, all-discordant calibration) must not be picked up
    old_key = {"format": 1, "n_max": 80, "alpha": (0.05).hex(), "mode": "strict"}
    calibration_cache.store("lai", old_key, {"c": dis.c, "c_sup": dis.calibration.c_sup,
                                             "boundary": [int(k) for k in dis.boundary]})
    lai._calibrate_cached.cache_clear()
    ind = LaiTest(80, 0.05)
    assert ind.null == "independent" and ind.c > dis.c
    np.testing.assert_array_equal(ind.boundary, lai.calibrate(80, 0.05, use_cache=False).boundary)
    lai._calibrate_cached.cache_clear()
    again = LaiTest(80, 0.05, null="discordant")  # from disk, under its own null
    np.testing.assert_array_equal(again.boundary, dis.boundary)
    assert again.type_one_error == dis.type_one_error


def test_unwritable_cache_still_calibrates(monkeypatch, tmp_path):
    blocker = tmp_path / "file"
    blocker.write_text("x")
    monkeypatch.setenv(calibration_cache.ENV_VAR, str(blocker / "sub"))
    assert LaiTest(30, 0.05).type_one_error <= 0.05


def test_large_n_max_with_progress_display():
    """n_max >= 2000 runs under a transient rich progress display; same guarantees."""
    assert 2000 >= lai._PROGRESS_FROM_N_MAX
    cal = _check_calibration(2000, 0.01, "strict")
    assert 0.0099 < cal.type_one_error <= 0.01


def test_per_direction_alpha_above_half_rejects_everything():
    """Per-direction with alpha >= 1/2: every w > n/2 may reject (each side has probability 1/2)."""
    test = LaiTest(10, 0.6, "per-direction")
    assert test.c == math.inf
    np.testing.assert_array_equal(test.boundary, np.arange(1, 11) // 2 + 1)
    # declares at the first discordant pair, which exists unless all 10 pairs are concordant
    assert test.type_one_error == pytest.approx(1.0 - 2.0**-10, rel=1e-14)
    assert LaiTest(10, 0.6, "per-direction", "discordant").type_one_error == pytest.approx(1.0)
    assert test.run([1], [0]).decision == "a>b"
    lai._calibrate_cached.cache_clear()  # reload from the disk cache (JSON Infinity round trip)
    assert LaiTest(10, 0.6, "per-direction").c == math.inf


def test_failed_envelope_certificate_under_the_independent_null():
    """n_max=342, per-direction alpha=0.04, default null: the envelope certificate fails at the
    bisection's crossing (states near t = 0.01 leave the region), so the segment scan runs; its
    answer is still the supremum of a dense scan of c."""
    n_max, alpha, mode = 342, 0.04, "per-direction"
    cal = _check_calibration(n_max, alpha, mode)
    assert cal.n_segments_scanned >= 2
    best = _dense_scan_best_feasible(n_max, alpha, mode, cal.c / 1.2, cal.c * 1.2, 1200)
    assert cal.c * (1 - 0.01) < best < cal.c_sup


# ------------------------------------------------------------------------------------------------
# The fast machinery against the former implementation (tests/lai_reference.py, commit e1e394d)
# ------------------------------------------------------------------------------------------------
def _reference():
    import lai_reference  # tests/ is on sys.path (pytest rootdir-relative import)

    return lai_reference


def _compare_with_reference(n_max: int, alpha: float, mode: str, null: str) -> None:
    ref = _reference()
    old = ref._search(ref._Calibrator(n_max, alpha, mode, null))
    new = lai.calibrate(n_max, alpha, mode, null, use_cache=False)
    np.testing.assert_array_equal(new.boundary, old.boundary)
    assert new.type_one_error == pytest.approx(old.type_one_error, rel=1e-12, abs=1e-300)
    assert new.p_a_null == pytest.approx(old.p_a_null, rel=1e-12, abs=1e-300)
    # the rigorous bound is above the exact value and tight
    assert new.type_one_error <= new.type_one_error_bound <= new.type_one_error * (1 + 1e-9) + 1e-39
    assert new.c == pytest.approx(old.c, rel=1e-12) and new.c_sup == pytest.approx(old.c_sup, rel=1e-12)


@pytest.mark.parametrize("null", lai.NULLS)
@pytest.mark.parametrize("mode", lai.MODES)
@pytest.mark.parametrize("n_max,alpha", [(1, 0.05), (7, 0.2), (60, 0.05), (150, 0.03), (342, 0.04),
                                         (400, 0.005), (1000, 0.05 / 3)])
def test_calibration_equals_reference_implementation(n_max, alpha, mode, null):
    """Same boundary, error (to 1e-12) and c as the former numpy implementation, including the
    cases whose envelope certificate fails (150/0.03 and 342/0.04 per direction)."""
    _compare_with_reference(n_max, alpha, mode, null)


@pytest.mark.slow
@pytest.mark.parametrize("null", lai.NULLS)
@pytest.mark.parametrize("n_max,alpha,mode", [(4000, 0.05, "strict"), (5000, 0.005, "strict"),
                                              (6000, 0.01, "per-direction"),
                                              (10000, 0.05 / 3, "strict")])
def test_large_calibration_equals_reference_implementation(n_max, alpha, mode, null):
    """From n_max = 4000 on the search starts from the n_max/8 calibration (regula falsi): still
    the same boundary as the reference's bisection from [1e-300, 1e6]."""
    _compare_with_reference(n_max, alpha, mode, null)


@pytest.mark.parametrize("q", [0.5, 0.3, 0.9])
@pytest.mark.parametrize("n_max,c", [(1, 1.0), (30, 1e-3), (500, 1e-5), (3000, 1e-7), (2000, 1e-300)])
def test_compiled_and_numpy_dp_equal_the_reference_bit_for_bit(n_max, c, q):
    ref = _reference()
    b = ref.boundary_for_c(c, n_max)
    np.testing.assert_array_equal(lai.boundary_for_c(c, n_max), b)
    fa, fb = ref.absorption_probabilities(b, q)
    from lbmstats import _lai_dp

    ka, kb, dropped, _ = _lai_dp.absorb(b, q, n_max, 0.0)
    na, nb, dropped_np, _ = lai._absorb_numpy(b, q, n_max, 0.0)
    assert dropped == dropped_np == 0.0
    for x in (ka, na):
        np.testing.assert_array_equal(x, fa)
    for x in (kb, nb):
        np.testing.assert_array_equal(x, fb)


@pytest.mark.parametrize("n_max", [300, 3000])
def test_truncated_dp_is_bounded_by_what_it_drops(n_max):
    """With a drop threshold, the absorption probabilities fall short of the exact ones by at most
    the dropped mass (the guarantee the error bound relies on), in both implementations."""
    from lbmstats import _lai_dp

    b = lai.boundary_for_c(1e-300, n_max)  # far boundary: much mass below the threshold
    fa, fb = lai.absorption_probabilities(b, 0.5)
    for ta, tb, dropped, _ in (_lai_dp.absorb(b, 0.5, n_max, 1e-12),
                               lai._absorb_numpy(b, 0.5, n_max, 1e-12)):
        assert dropped > 0
        short = (fa.sum() + fb.sum()) - (ta.sum() + tb.sum())
        assert -1e-15 <= short <= dropped * (1 + 1e-9) + 1e-15
        assert np.all(ta <= fa * (1 + 1e-12) + 1e-300)


@pytest.mark.parametrize("n", [1, 2, 3, 50, 51, 999, 4999, 5000, 5001, 12345])
def test_binomial_window_against_exact_integers(n):
    """P(Bin(n, 1/2) >= d) on the window, within the stated relative bound of exact arithmetic."""
    j0, j1, s, eps = lai._half_binomial_survival(n)
    assert eps < 1e-11
    total = 1 << n
    # exact upper tails from integers, compared at a few points of the window
    for d in sorted({j0, (j0 + j1) // 2, n // 2, j1, max(j0, j1 - 3)}):
        exact = sum(math.comb(n, j) for j in range(d, j1 + 1)) / total
        assert abs(s[d - j0] - exact) <= eps * exact + 1e-300, d
    # the tails outside the window are below _TAIL (Hoeffding), checked exactly where cheap
    if n <= 5001:
        assert sum(math.comb(n, j) for j in range(j1 + 1, n + 1)) / total <= lai._TAIL
        assert sum(math.comb(n, j) for j in range(0, j0)) / total <= lai._TAIL


def test_error_bound_covers_the_untruncated_error():
    """Independent null: the bound is >= the full (untruncated) sum over all d with scipy's
    binomial survival, and the point value agrees with it."""
    for n_max, alpha in ((800, 0.01), (3000, 0.05)):
        cal = lai.calibrate(n_max, alpha)
        fa, fb = lai.absorption_probabilities(cal.boundary, 0.5)
        full = float((fa + fb) @ stats.binom.sf(np.arange(n_max), n_max, 0.5))
        assert cal.type_one_error == pytest.approx(full, rel=1e-12)
        assert full <= cal.type_one_error_bound <= alpha
        ua, ub, ut = lai.type_one_error_bound_for_boundary(cal.boundary)
        assert ut == cal.type_one_error_bound and ua == ub


def test_lai_rule_has_one_implementation_shared_by_sessions_and_the_family_runner() -> None:
    """LaiTest.run, the session's pair test and sequential_family's batch runner agree path by path."""
    from lbmstats import stopping_rule
    from lbmstats.sequential_family import NEVER, Ladder, path_crossings
    from lbmstats.session.state import sequential_pair_test

    test = LaiTest(n_max=60, alpha=0.05)
    lad = Ladder.frozen(test.boundary, 0.05, 1, test.mode, test.null, test.type_one_error)
    rng = np.random.default_rng(11)
    decided = 0
    for _ in range(300):
        pa, pb = rng.uniform(0.05, 0.95, size=2)
        m = int(rng.integers(1, 61))
        xa, xb = rng.random(m) < pa, rng.random(m) < pb
        i, decision, nd, wa = stopping_rule.first_crossing(xa, xb, test.boundary)
        # numpy arrays are walked with cumulative sums, lists pair by pair: the same answer
        assert stopping_rule.first_crossing(xa.tolist(), xb.tolist(), tuple(test.boundary.tolist())) == \
            (i, decision, nd, wa)
        stop = None if i is None else i + 1
        decided += stop is not None
        r = test.run(xa, xb)
        assert (r.decision, r.stopped_at, r.n_discordant, r.wins_a) == (decision, stop or m, nd, wa)
        s = sequential_pair_test(xa, xb, test.boundary)
        assert (s.decision, s.stopped_at, s.n_discordant, s.wins_a) == (decision, stop, nd, wa)
        tau, side = path_crossings(xa, xb, lad)
        assert (None if tau[0] == NEVER else int(tau[0]) + 1) == stop
        assert {1: "a>b", -1: "b>a", 0: "undecided"}[int(side[0])] == decision
    assert 50 < decided < 300  # both outcomes are exercised
