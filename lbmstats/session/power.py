"""`lbmstats power`: exact operating characteristics of a planned session, before it starts.

For one pair of policies with true success rates p_a, p_b (independent Bernoulli outcomes per
bundle), the exact dynamic program of lbmstats.lai gives the probability that the pair's Lai test
declares a>b, b>a or nothing within n_max bundles, and the expected number of bundles until it
stops (n_max when it does not). With k policies the pair is tested at the session's Bonferroni
level alpha/(k(k-1)/2), exactly as `lbmstats plan` calibrates it; the session as a whole runs
until its slowest pair stops, so the numbers are those of this one pair.

`least_n_max` finds the smallest budget whose probability of declaring the better policy reaches
a target. Power is not exactly monotone in n_max (each n_max has its own calibrated boundary),
so the search brackets by doubling, bisects, and then confirms the answer by checking every
smaller n_max in a window below it (`confirm_window`); docs/operator-guide.md says so.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any, Callable

import numpy as np
import numpy.typing as npt

from lbmstats.multiplicity import bonferroni_pair_level
from lbmstats.session.errors import SessionError
from lbmstats.vocabulary import Correction, Mode


@dataclass(frozen=True)
class PowerResult:
    """Exact behaviour of one pair's test in a planned session.

    p_correct: P(declare the truly better policy better) (for p_a == p_b: 0).
    p_wrong: P(declare the worse one better) (for p_a == p_b: P(any declaration), the Type-I error).
    p_decide = p_correct + p_wrong; expected_bundles = E[bundles until this pair stops], counting
    n_max when undecided; stopping_pmf[i-1] = P(stop at bundle i).
    """

    p_a: float
    p_b: float
    n_max: int
    k: int
    alpha: float
    alpha_pair: float
    c: float
    type_one_error: float
    p_a_better: float
    p_b_better: float
    p_undecided: float
    expected_bundles: float
    stopping_pmf: npt.NDArray[np.float64]

    @property
    def p_correct(self) -> float:
        if self.p_a == self.p_b:
            return 0.0
        return self.p_a_better if self.p_a > self.p_b else self.p_b_better

    @property
    def p_wrong(self) -> float:
        if self.p_a == self.p_b:
            return self.p_a_better + self.p_b_better
        return self.p_b_better if self.p_a > self.p_b else self.p_a_better

    @property
    def p_decide(self) -> float:
        return self.p_a_better + self.p_b_better

    def to_dict(self) -> dict[str, Any]:
        """The result as a JSON-ready dict (the fields, with p_correct, p_wrong and p_decide; no stopping pmf)."""
        return {"p_a": self.p_a, "p_b": self.p_b, "n_max": self.n_max, "policies": self.k,
                "alpha": self.alpha, "alpha_pair": self.alpha_pair, "c": self.c,
                "type_one_error": self.type_one_error, "p_a_better": self.p_a_better,
                "p_b_better": self.p_b_better, "p_undecided": self.p_undecided,
                "p_correct": self.p_correct, "p_wrong": self.p_wrong, "p_decide": self.p_decide,
                "expected_bundles": self.expected_bundles}


def _check(p_a: float, p_b: float, k: int, alpha: float) -> None:
    for name, p in (("--pa", p_a), ("--pb", p_b)):
        if not 0 <= p <= 1:
            raise SessionError(f"{name} must be a probability in [0, 1] (got {p})")
    if k < 2:
        raise SessionError(f"--policies must be at least 2 (got {k})")
    if not 0 < alpha < 1:
        raise SessionError(f"--alpha must be in (0, 1) (got {alpha})")


def pair_power(p_a: float, p_b: float, n_max: int, k: int = 2, alpha: float = 0.05,
               mode: Mode = "strict") -> PowerResult:
    """Exact operating characteristics of one pair in a session of k policies and n_max bundles.

    The pair's Lai test is calibrated exactly as `lbmstats plan` does; the probabilities come from
    the exact dynamic program of `LaiTest.operating_characteristics` (no simulation).

    Parameters
    ----------
    p_a, p_b : float
        True success rates of the two policies (independent Bernoulli outcomes per bundle).
    n_max : int
        The session's budget of bundles (paired trials).
    k : int
        Policies in the session; the pair is tested at the Bonferroni level alpha / (k(k-1)/2).
    alpha : float
        Family-wise error rate of the session's pairwise tests.
    mode : {"strict", "per-direction"}
        Lai calibration: strict bounds P(a>b) + P(b>a) under the null; per-direction bounds each side.

    Returns
    -------
    PowerResult
        P(declare a>b), P(declare b>a), P(undecided) within n_max, E[bundles until the pair stops]
        (n_max when undecided), the stopping-time pmf, the calibrated boundary c and its exact
        Type-I error.

    Raises
    ------
    SessionError
        A rate outside [0, 1], k < 2, alpha outside (0, 1), or n_max < 1.
    """
    from lbmstats.lai import LaiTest

    _check(p_a, p_b, k, alpha)
    if n_max < 1:
        raise SessionError(f"--n-max must be a positive integer (got {n_max})")
    a_pair = bonferroni_pair_level(alpha, k)
    test = LaiTest(int(n_max), alpha=a_pair, mode=mode)
    oc = test.operating_characteristics(p_a, p_b)
    return PowerResult(p_a=float(p_a), p_b=float(p_b), n_max=int(n_max), k=int(k), alpha=float(alpha),
                       alpha_pair=a_pair, c=float(test.c), type_one_error=float(test.type_one_error),
                       p_a_better=float(oc.p_a_better), p_b_better=float(oc.p_b_better),
                       p_undecided=float(oc.p_undecided), expected_bundles=float(oc.expected_pairs),
                       stopping_pmf=np.asarray(oc.stopping_time_pmf))


def least_n_max(p_a: float, p_b: float, target: float, k: int = 2, alpha: float = 0.05,
                mode: Mode = "strict", limit: int = 5000, confirm_window: int = 10,
                progress: Callable[[int], None] | None = None) -> PowerResult:
    """The smallest n_max whose P(declare the truly better policy better) >= target.

    Power is not exactly monotone in n_max (each n_max has its own calibrated boundary): the search
    doubles, bisects, then checks every n_max in the `confirm_window` below the answer.

    Parameters
    ----------
    p_a, p_b : float
        True success rates of the two policies (independent Bernoulli outcomes per bundle).
    target : float
        The power to reach, in (0, 1).
    k : int
        Policies in the session; the pair is tested at the Bonferroni level alpha / (k(k-1)/2).
    alpha : float
        Family-wise error rate of the session's pairwise tests.
    mode : {"strict", "per-direction"}
        Lai calibration: strict bounds P(a>b) + P(b>a) under the null; per-direction bounds each side.
    limit : int
        The largest n_max tried.
    confirm_window : int
        How many smaller n_max are checked below the bisection's answer.
    progress : callable or None
        Called with every n_max evaluated.

    Returns
    -------
    PowerResult
        The operating characteristics at the n_max found (exact, as `pair_power`).

    Raises
    ------
    SessionError
        p_a == p_b (no power to find), bad arguments, or even `limit` bundles do not reach the target.
    """
    _check(p_a, p_b, k, alpha)
    if not 0 < target < 1:
        raise SessionError(f"--target-power must be in (0, 1) (got {target})")
    if p_a == p_b:
        raise SessionError("--pa equals --pb: there is no better policy to detect")
    cache: dict[int, PowerResult] = {}

    def at(n: int) -> PowerResult:
        if n not in cache:
            if progress is not None:
                progress(n)
            cache[n] = pair_power(p_a, p_b, n, k, alpha, mode)
        return cache[n]

    hi = _least_n_reaching(lambda n: at(n).p_correct, target, 1, limit,
                           lambda v: f"even n_max={limit} bundles reach only power {v:.3f} "
                                     f"< {target}; the difference is too small to detect")
    # power is only nearly monotone in n_max: look for an earlier crossing just below
    best = hi
    for n in range(hi - 1, max(0, hi - 1 - confirm_window), -1):
        if at(n).p_correct >= target:
            best = n
    return at(best)


# --------------------------------------------------------------------------------------------------
# A whole k-policy session: every pair and the full ranking
# --------------------------------------------------------------------------------------------------
@dataclass(frozen=True)
class SessionPower:
    """Operating characteristics of a whole session of k = len(p) policies under `correction`.

    pairs: per pair (policy indices a < b into p): p_decide, p_correct (true direction), p_wrong,
        expected_bundles (until that pair stops, n_max when undecided), each with its Monte Carlo
        standard error `*_se` (seeded simulation: `n_sessions` sessions, `seed`); under bonferroni the
        pairs are independent tests and `exact_*` gives the exact DP values as well.
    p_all_decided: P(every pair decided within n_max); p_full_ranking: P(every pair decided in its
        true direction) (0 when two rates are equal); expected_bundles: E[bundles until every pair is
        decided], n_max counted when some pair is not. All with standard errors.
    """

    p: tuple[float, ...]
    n_max: int
    alpha: float
    correction: Correction
    mode: Mode
    n_sessions: int
    seed: int
    pairs: list[dict[str, Any]]
    p_all_decided: float
    p_all_decided_se: float
    p_full_ranking: float
    p_full_ranking_se: float
    expected_bundles: float
    expected_bundles_se: float

    def to_dict(self) -> dict[str, Any]:
        """The result as a JSON-ready dict, with ``method: seeded simulation``, the sessions simulated and the seed."""
        return {"p": list(self.p), "n_max": self.n_max, "alpha": self.alpha, "correction": self.correction,
                "mode": self.mode, "method": "seeded simulation", "sessions": self.n_sessions, "seed": self.seed,
                "pairs": self.pairs, "p_all_decided": self.p_all_decided, "p_all_decided_se": self.p_all_decided_se,
                "p_full_ranking": self.p_full_ranking, "p_full_ranking_se": self.p_full_ranking_se,
                "expected_bundles": self.expected_bundles, "expected_bundles_se": self.expected_bundles_se}


def _check_session(p: Any, alpha: float, correction: str, n_sessions: int) -> tuple[float, ...]:
    from lbmstats.sequential_family import FAMILY_CORRECTIONS, MAX_SHAFFER_POLICIES

    try:
        rates = tuple(float(x) for x in p)
    except (TypeError, ValueError):
        raise SessionError("--p must be comma-separated success rates, e.g. --p 0.5,0.6,0.8") from None
    if len(rates) < 2:
        raise SessionError(f"--p needs at least 2 success rates (got {len(rates)})")
    for x in rates:
        if not 0 <= x <= 1:
            raise SessionError(f"--p values must be probabilities in [0, 1] (got {x:g})")
    if not 0 < alpha < 1:
        raise SessionError(f"--alpha must be in (0, 1) (got {alpha})")
    if correction not in FAMILY_CORRECTIONS:
        raise SessionError(f"--correction must be one of {', '.join(FAMILY_CORRECTIONS)} (got {correction})")
    if correction == "shaffer" and len(rates) > MAX_SHAFFER_POLICIES:
        raise SessionError(f"--correction shaffer supports at most {MAX_SHAFFER_POLICIES} policies")
    if n_sessions < 2:
        raise SessionError(f"--sessions must be at least 2 (got {n_sessions})")
    return rates


def session_power(p: Any, n_max: int, alpha: float = 0.05, correction: Correction = "holm", mode: Mode = "strict",
                  n_sessions: int = 20000, seed: int = 0) -> SessionPower:
    """Per-pair and full-ranking power of a whole session, by seeded simulation.

    Every simulated session runs all pairs' sequential tests under `correction` (lbmstats.sequential_family);
    each estimate comes with its Monte Carlo standard error. Under bonferroni the pairs are
    independent tests and each pair also gets its exact DP values (``exact_*``).

    Parameters
    ----------
    p : sequence of float
        True success rate of each policy (at least 2).
    n_max : int
        The session's budget of bundles.
    alpha : float
        Family-wise error rate of the session's pairwise tests.
    correction : {"bonferroni", "holm", "shaffer"}
        The sequential family-wise correction over the pairs.
    mode : {"strict", "per-direction"}
        Lai calibration: strict bounds P(a>b) + P(b>a) under the null; per-direction bounds each side.
    n_sessions : int
        Sessions simulated (>= 2).
    seed : int
        Seed of the simulation (recorded in the result).

    Returns
    -------
    SessionPower
        Per pair p_decide, p_correct, p_wrong and expected bundles; P(every pair decided),
        P(full ranking: every pair decided in its true direction), E[bundles until every pair is
        decided]; all with standard errors.

    Raises
    ------
    SessionError
        Bad rates, alpha, correction, n_max or n_sessions.
    """
    from lbmstats.sequential_family import simulate_family

    rates = _check_session(p, alpha, correction, n_sessions)
    if isinstance(n_max, bool) or not isinstance(n_max, (int, np.integer)) or n_max < 1:
        raise SessionError(f"--n-max must be a positive integer (got {n_max})")
    sim = simulate_family(rates, int(n_max), alpha, correction, mode, n_sessions=n_sessions, seed=seed)
    pairs = sim.per_pair()
    if correction == "bonferroni":
        k = len(rates)
        for row in pairs:
            exact = pair_power(row["p_a"], row["p_b"], int(n_max), k, alpha, mode)
            row.update(exact_p_decide=exact.p_decide, exact_p_correct=exact.p_correct, exact_p_wrong=exact.p_wrong,
                       exact_expected_bundles=exact.expected_bundles)
    ad, ad_se = sim.p_all_decided()
    fr, fr_se = sim.p_full_ranking()
    eb, eb_se = sim.bundles_until_all_decided()
    return SessionPower(rates, int(n_max), float(alpha), correction, mode, int(n_sessions), int(seed), pairs,
                        ad, ad_se, fr, fr_se, eb, eb_se)


def least_n_max_session(p: Any, target: float, alpha: float = 0.05, correction: Correction = "holm",
                        mode: Mode = "strict", n_sessions: int = 5000, seed: int = 0, limit: int = 2000,
                        progress: Callable[[int], None] | None = None) -> SessionPower:
    """Smallest n_max whose simulated P(full ranking) >= target.

    Doubling, then bisection, every n_max simulated with the same seed (common random numbers).
    The result is a simulation estimate (its SE is reported); P(full ranking) is only nearly
    monotone in n_max, and no window below the answer is checked.

    Parameters
    ----------
    p : sequence of float
        True success rate of each policy (all different).
    target : float
        P(full ranking) to reach, in (0, 1).
    alpha : float
        Family-wise error rate of the session's pairwise tests.
    correction : {"bonferroni", "holm", "shaffer"}
        The sequential family-wise correction over the pairs.
    mode : {"strict", "per-direction"}
        Lai calibration: strict bounds P(a>b) + P(b>a) under the null; per-direction bounds each side.
    n_sessions : int
        Sessions simulated per n_max.
    seed : int
        Seed of every simulation.
    limit : int
        The largest n_max tried.
    progress : callable or None
        Called with every n_max evaluated.

    Returns
    -------
    SessionPower
        The simulated session at the n_max found.

    Raises
    ------
    SessionError
        Equal rates, bad arguments, or even `limit` bundles do not reach the target.
    """
    rates = _check_session(p, alpha, correction, n_sessions)
    if not 0 < target < 1:
        raise SessionError(f"--target-power must be in (0, 1) (got {target})")
    if len(set(rates)) < len(rates):
        raise SessionError("--p has equal success rates: a full ranking cannot be the target")
    cache: dict[int, SessionPower] = {}

    def at(n: int) -> SessionPower:
        if n not in cache:
            if progress is not None:
                progress(n)
            cache[n] = session_power(rates, n, alpha, correction, mode, n_sessions, seed)
        return cache[n]

    hi = _least_n_reaching(lambda n: at(n).p_full_ranking, target, 8, limit,
                           lambda v: f"even n_max={limit} bundles reach only P(full ranking) "
                                     f"{v:.3f} < {target}; the differences are too small")
    return at(hi)


def _least_n_reaching(value: Callable[[int], float], target: float, start: int, limit: int,
                      shortfall: Callable[[float], str]) -> int:
    """The least n_max in 1..limit with value(n_max) >= target, value taken as nondecreasing in n_max:
    doubling from `start` (capped at `limit`) to the first n_max that reaches the target, then
    bisection down to the last one below it. SessionError(shortfall(v)) when the doubling reaches
    `limit` and its value v is still short. The callers cache `value` (each n_max is computed once)."""
    hi = start
    while value(hi) < target:
        if hi >= limit:
            raise SessionError(shortfall(value(hi)))
        hi = min(2 * hi, limit)
    lo = hi // 2 if hi > start else 0  # value(lo) < target (or lo == 0)
    while hi - lo > 1:
        mid = (lo + hi) // 2
        if value(mid) >= target:
            hi = mid
        else:
            lo = mid
    return hi
