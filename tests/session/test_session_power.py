"""`power`: exact DP against seeded Monte Carlo of the session's rule; Type-I bound; target search."""

from __future__ import annotations

import json

import numpy as np
import pytest
from session_testutil import make_session, run_cli

from lbmstats.lai import LaiTest
from lbmstats.session.errors import SessionError
from lbmstats.session.power import least_n_max, pair_power

SE_TOL = 4.0  # Monte Carlo tolerance: 4 standard errors


def simulate_pairs(boundary: np.ndarray, p_a: float, p_b: float, n_sims: int, seed: int):
    """Seeded Monte Carlo of the session's pair rule; returns (decision codes, bundles used).

    decision: +1 a>b, -1 b>a, 0 undecided; bundles used counts n_max when undecided.
    """
    rng = np.random.default_rng(seed)
    boundary = np.asarray(boundary, dtype=np.int64)  # a plan keeps it as a tuple of ints
    n_max = len(boundary)
    xa = rng.random((n_sims, n_max)) < p_a
    xb = rng.random((n_sims, n_max)) < p_b
    disc = xa != xb
    n = np.cumsum(disc, axis=1)
    wa = np.cumsum(xa & ~xb, axis=1)
    wb = np.cumsum(xb & ~xa, axis=1)
    k = np.where(n > 0, boundary[np.maximum(n, 1) - 1], 0)
    hit_a = disc & (k > 0) & (wa >= k)
    hit_b = disc & (k > 0) & (wb >= k)
    hit = hit_a | hit_b
    any_hit = hit.any(axis=1)
    t = np.argmax(hit, axis=1)
    rows = np.arange(n_sims)
    decision = np.where(any_hit, np.where(hit_a[rows, t], 1, -1), 0)
    used = np.where(any_hit, t + 1, n_max)
    return decision, used


def _close(p_exact: float, p_mc: float, n: int) -> None:
    se = np.sqrt(max(p_exact * (1 - p_exact), 1e-12) / n)
    assert abs(p_mc - p_exact) <= SE_TOL * se + 1e-12, (p_exact, p_mc, se)


@pytest.mark.parametrize("p_a,p_b,n_max,k", [(0.5, 0.7, 50, 3), (0.8, 0.3, 30, 2), (0.6, 0.6, 40, 4)])
def test_power_matches_monte_carlo_of_the_planned_session(tmp_path, p_a, p_b, n_max, k):
    # the boundary the session actually uses: the one frozen in a planned session file
    store = make_session(tmp_path / "s.lbms", policies=tuple("ABCDE"[:k]), n_max=n_max, seed=1)
    res = pair_power(p_a, p_b, n_max, k=k)
    assert res.alpha_pair == pytest.approx(store.plan.alpha_pair)
    n_sims = 40000
    dec, used = simulate_pairs(store.plan.boundary, p_a, p_b, n_sims, seed=2024)
    _close(res.p_a_better, float(np.mean(dec == 1)), n_sims)
    _close(res.p_b_better, float(np.mean(dec == -1)), n_sims)
    se_mean = used.std(ddof=1) / np.sqrt(n_sims)
    assert abs(used.mean() - res.expected_bundles) <= SE_TOL * se_mean
    # stopping-time law: P(stop within the first half of the budget)
    half = n_max // 2
    _close(float(res.stopping_pmf[:half].sum()), float(np.mean((dec != 0) & (used <= half))), n_sims)


@pytest.mark.parametrize("k,n_max", [(2, 10), (3, 50), (5, 200), (5, 500)])
def test_exact_type_one_bound_of_the_session(k, n_max):
    """Strict calibration per pair at alpha/(k(k-1)/2): the family-wise error is <= alpha (Bonferroni)."""
    m = k * (k - 1) // 2
    res = pair_power(0.5, 0.5, n_max, k=k)
    assert res.type_one_error <= 0.05 / m + 1e-12
    assert m * res.type_one_error <= 0.05 + 1e-12
    # with equal rates the probability of any declaration is bounded by the worst case
    for p in (0.1, 0.5, 0.9):
        assert pair_power(p, p, n_max, k=k).p_wrong <= res.type_one_error + 1e-12


def test_family_wise_error_of_whole_sessions_by_simulation():
    """Three equal policies: a session declares some difference with probability <= alpha (4 SE)."""
    k, n_max, n_sims = 3, 60, 20000
    boundary = LaiTest(n_max, 0.05 / 3).boundary
    rng = np.random.default_rng(99)
    x = rng.random((k, n_sims, n_max)) < 0.5
    any_decl = np.zeros(n_sims, bool)
    for i in range(k):
        for j in range(i + 1, k):
            disc = x[i] != x[j]
            n = np.cumsum(disc, axis=1)
            kk = np.where(n > 0, boundary[np.maximum(n, 1) - 1], 0)
            wa = np.cumsum(x[i] & ~x[j], axis=1)
            wb = n - wa
            any_decl |= (disc & (kk > 0) & ((wa >= kk) | (wb >= kk))).any(axis=1)
    fwer = any_decl.mean()
    assert fwer <= 0.05 + SE_TOL * np.sqrt(0.05 * 0.95 / n_sims)


def test_least_n_max_is_the_least():
    res = least_n_max(0.2, 0.8, 0.8, k=2)
    assert res.p_correct >= 0.8
    for n in range(1, res.n_max):  # exhaustive check below the answer
        assert pair_power(0.2, 0.8, n).p_correct < 0.8
    res3 = least_n_max(0.2, 0.8, 0.8, k=3)
    assert res3.n_max >= res.n_max  # a stricter per-pair level needs at least as many bundles


def test_least_n_max_refusals():
    with pytest.raises(SessionError, match="no better policy"):
        least_n_max(0.5, 0.5, 0.8)
    with pytest.raises(SessionError, match="too small to detect"):
        least_n_max(0.5, 0.51, 0.9, limit=64)


def test_power_cli(tmp_path):
    r = run_cli("power", "--pa", "0.5", "--pb", "0.7", "--n-max", "50", "--policies", "3", "--format", "json")
    assert r.code == 0, r.err
    d = json.loads(r.out)
    ref = pair_power(0.5, 0.7, 50, k=3)
    assert d["p_b_better"] == pytest.approx(ref.p_b_better) and d["expected_bundles"] == pytest.approx(
        ref.expected_bundles)
    assert d["alpha_pair"] == pytest.approx(0.05 / 3)
    r = run_cli("power", "--pa", "0.2", "--pb", "0.8", "--target-power", "0.8")
    assert r.code == 0 and f"{least_n_max(0.2, 0.8, 0.8).n_max} bundles" in r.out
    for args in (["--pa", "0.5", "--pb", "0.7"], ["--pa", "1.5", "--pb", "0.7", "--n-max", "5"],
                 ["--pa", "0.5", "--pb", "0.7", "--n-max", "5", "--target-power", "0.8"]):
        r = run_cli("power", *args)
        assert r.code == 2 and r.err.startswith("lbmstats: error: ") and len(r.err.strip().splitlines()) == 1


# ------------------------------------------------------------------ a whole k-policy session
def test_session_power_bonferroni_pairs_match_exact_dp():
    from lbmstats.session.power import session_power

    res = session_power([0.5, 0.6, 0.8], 80, correction="bonferroni", n_sessions=4000, seed=2)
    for row in res.pairs:
        assert abs(row["p_decide"] - row["exact_p_decide"]) <= 4 * max(row["p_decide_se"], 1e-3)
        assert abs(row["expected_bundles"] - row["exact_expected_bundles"]) <= 4 * max(row["expected_bundles_se"], 0.05)
    assert res.p_full_ranking <= min(r["p_correct"] for r in res.pairs) + 1e-12


def test_session_power_holm_decides_faster_than_bonferroni_same_draws():
    from lbmstats.session.power import session_power

    h = session_power([0.3, 0.5, 0.8], 100, correction="holm", n_sessions=3000, seed=1)
    b = session_power([0.3, 0.5, 0.8], 100, correction="bonferroni", n_sessions=3000, seed=1)
    assert h.expected_bundles < b.expected_bundles and h.p_full_ranking > b.p_full_ranking


def test_session_target_power_and_bad_input():
    from lbmstats.session.power import least_n_max_session

    res = least_n_max_session([0.2, 0.8, 0.5], 0.5, n_sessions=1000, seed=0)
    assert res.p_full_ranking >= 0.5
    for args, msg in [(["--p", "0.5,x", "--n-max", "5"], "--p '0.5,x'"),
                      (["--p", "0.5,1.5", "--n-max", "5"], "--p values must be probabilities"),
                      (["--p", "0.5", "--n-max", "5"], "at least 2"),
                      (["--p", "0.5,0.5", "--target-power", "0.8"], "equal success rates"),
                      (["--p", "0.5,0.6", "--pa", "0.5", "--n-max", "5"], "not both"),
                      (["--p", "0.5,0.6", "--n-max", "5", "--correction", "foo"], "'foo' is not one of")]:
        r = run_cli("power", *args)
        assert r.code == 2 and len(r.err.strip().splitlines()) == 1 and msg in r.err, (args, r.err)
    r = run_cli("power", "--p", "0.5,0.9", "--n-max", "40", "--sessions", "500", "--format", "json")
    d = json.loads(r.out)
    assert d["correction"] == "holm" and d["sessions"] == 500 and len(d["pairs"]) == 1


def test_least_n_reaching_is_the_least_n_of_a_nondecreasing_curve():
    """The one doubling-then-bisection search of both n_max planners, against brute force."""
    from lbmstats.session.errors import SessionError
    from lbmstats.session.power import _least_n_reaching

    rng = np.random.default_rng(3)
    for _ in range(200):
        limit = int(rng.integers(1, 300))
        curve = np.sort(rng.random(limit + 1))  # value(n) = curve[n], nondecreasing
        target = float(rng.random())
        start = int(rng.choice([1, 8]))
        reach = [n for n in range(1, limit + 1) if curve[n] >= target]
        if not reach or start > limit:
            continue
        assert _least_n_reaching(curve.__getitem__, target, start, limit, str) == reach[0]
    with pytest.raises(SessionError, match="^short 0.5$"):
        _least_n_reaching(lambda n: 0.5, 0.9, 1, 40, lambda v: f"short {v}")
