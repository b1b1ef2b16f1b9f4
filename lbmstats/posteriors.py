"""Posterior distributions of a policy's performance on one task (or an aggregate of tasks).

Two models, both conjugate and both exact in their parameters:

* `BetaPosterior`: the success rate p of Bernoulli rollouts. With a Beta(a0, b0) prior (uniform
  Beta(1, 1) by default) and s successes in n rollouts the posterior is Beta(a0 + s, b0 + n - s).
  Densities, quantiles and intervals are analytic (scipy.stats.beta); nothing is sampled except
  by `rvs`.

* `DirichletMeanPosterior`: the mean task completion of rollouts whose outcome takes finitely
  many values v_1 < ... < v_K (k/M for a task with M milestones). The outcome distribution w on
  the support gets a Dirichlet(prior, ..., prior) prior; with counts c_j the posterior is
  Dirichlet(prior + c_j), and the quantity of interest is the mean  mu = sum_j w_j v_j.  Its mean
  and variance are analytic; its quantiles and density come from seeded draws.
  The prior is named (`TC_PRIORS`): "perks" (default; 1/K per point, total mass one
  pseudo-rollout, with the boundary convention of Brown, Cai & DasGupta 2001, chosen because its
  95% interval's frequentist coverage was measured at 0.927-0.963 on a grid of true
  distributions, docs/posteriors.md),
  "uniform" (1 per point: the paper's choice) or "bootstrap" (0: the Bayesian bootstrap, Rubin
  1981, Dirichlet(counts) over the observed values only); a number is a concentration per point.

See docs/posteriors.md for the modelling choices (support, shrinkage, HDI conventions).
"""

from __future__ import annotations

import math
from collections.abc import Iterable
from fractions import Fraction
from functools import cached_property
from typing import Any

import numpy as np

from lbmstats.validation import as_int, as_level
from lbmstats.vocabulary import DEFAULT_TC_PRIOR, INTERVAL_KINDS, Interval, IntervalKind, TcPriorName

__all__ = ["BetaPosterior", "DEFAULT_TC_PRIOR", "DirichletMeanPosterior", "Interval", "TC_PRIORS",
           "dirichlet_mean_intervals", "snap_to_support", "tc_prior_concentration", "tc_support"]

_INTERVAL_KINDS = INTERVAL_KINDS


# the shared checks (lbmstats.validation), under the names this module uses
_check_level = as_level


def _check_seed(seed: Any) -> int:
    return as_int(seed, "seed")


def _check_count(name: str, value: Any) -> int:
    # integral floats such as 3.0 (e.g. from a pandas sum) are counts too, fractional ones are not
    return as_int(value, name, whole_floats=True)


# ---------------------------------------------------------------------------------------------
# Beta posterior of a success rate
# ---------------------------------------------------------------------------------------------


class BetaPosterior:
    """Posterior Beta(a, b) of a Bernoulli success rate p after `successes` out of `n` rollouts.

    a = prior[0] + successes, b = prior[1] + n - successes.  The default prior Beta(1, 1) is
    uniform on [0, 1]; then the posterior mean (s + 1) / (n + 2) is Laplace's rule of succession.
    n = 0 is allowed: the posterior is then the prior.

    Parameters
    ----------
    successes : int
        The number s of successful rollouts (a whole number; 3.0 is accepted), 0 <= s <= n.
    n : int
        The number of rollouts (a whole number >= 0).
    prior : tuple of float
        The Beta(a0, b0) prior of the success rate, a0, b0 positive and finite.

    Raises
    ------
    ValueError
        If a count is not a non-negative whole number, successes exceeds n, or the prior is not
        a pair of positive finite numbers.
    """

    def __init__(self, successes: int, n: int, prior: tuple[float, float] = (1.0, 1.0)) -> None:
        s = _check_count("successes", successes)
        nn = _check_count("n", n)
        if s > nn:
            raise ValueError(f"successes ({s}) cannot exceed the number of rollouts n ({nn})")
        try:
            a0, b0 = (float(x) for x in prior)
        except (TypeError, ValueError):
            raise ValueError(f"prior must be a pair (a0, b0) of positive numbers, got {prior!r}") from None
        if not (math.isfinite(a0) and math.isfinite(b0) and a0 > 0 and b0 > 0):
            raise ValueError(f"prior parameters must be positive and finite, got {prior!r}")
        self.successes: int = s
        self.n: int = nn
        self.prior: tuple[float, float] = (a0, b0)
        self.a: float = a0 + s
        self.b: float = b0 + (nn - s)
        # no frozen scipy distribution here: freezing costs ~0.5 ms and compare builds thousands;
        # cdf/ppf go straight to the incomplete-beta functions scipy.stats.beta itself uses

    @classmethod
    def from_outcomes(cls, outcomes: Iterable[Any], prior: tuple[float, float] = (1.0, 1.0)) -> BetaPosterior:
        """Posterior from per-rollout outcomes: booleans or the numbers 0/1 (anything else raises).

        Parameters
        ----------
        outcomes : iterable
            One outcome per rollout: True/1 for a success, False/0 for a failure (1-D).
        prior : tuple of float
            The Beta(a0, b0) prior of the success rate, a0, b0 positive and finite.

        Returns
        -------
        BetaPosterior
            Beta(a0 + s, b0 + n - s) for s successes among the n outcomes.

        Raises
        ------
        ValueError
            If `outcomes` is not one-dimensional, an outcome is not a boolean or 0/1 (the message
            names its index), or the prior is invalid.
        """
        arr = np.asarray(list(outcomes) if not isinstance(outcomes, np.ndarray) else outcomes)
        if arr.ndim != 1:
            raise ValueError(f"outcomes must be one-dimensional, got shape {arr.shape}")
        if arr.dtype == bool:
            ok = arr
        else:
            try:
                num = arr.astype(float)
            except (TypeError, ValueError):
                bad = next(i for i, x in enumerate(arr) if not _is_number(x))
                raise ValueError(f"outcome at index {bad} is {_show(arr[bad])}, expected a boolean or 0/1") from None
            bad_mask = ~((num == 0.0) | (num == 1.0))
            if bad_mask.any():
                i = int(np.flatnonzero(bad_mask)[0])
                raise ValueError(f"outcome at index {i} is {_show(arr[i])}, expected a boolean or 0/1")
            ok = num == 1.0
        return cls(int(np.count_nonzero(ok)), int(arr.size), prior=prior)

    # -- moments ----------------------------------------------------------------------------

    @property
    def mean(self) -> float:
        """Posterior mean E[p] = a / (a + b)."""
        return self.a / (self.a + self.b)

    @property
    def var(self) -> float:
        """Posterior variance ab / ((a + b)^2 (a + b + 1))."""
        s = self.a + self.b
        return self.a * self.b / (s * s * (s + 1.0))

    @property
    def mode(self) -> float | None:
        """Posterior mode (MAP); None when the density has no unique maximum (a = b = 1, or a, b < 1)."""
        a, b = self.a, self.b
        if a > 1 and b > 1:
            return (a - 1) / (a + b - 2)
        if a <= 1 and b > 1 or a < 1 and b == 1:
            return 0.0
        if b <= 1 and a > 1 or b < 1 and a == 1:
            return 1.0
        return None

    # -- distribution functions --------------------------------------------------------------

    @cached_property
    def dist(self) -> Any:
        """The posterior as a frozen scipy.stats.beta distribution."""
        from scipy import stats

        return stats.beta(self.a, self.b)

    def density(self, grid: Any) -> np.ndarray:
        """Analytic posterior pdf at the points of `grid` (scipy.stats.beta.pdf; 0 outside [0, 1]).

        Parameters
        ----------
        grid : array_like of float
            Values of the success rate p at which to evaluate the density.

        Returns
        -------
        numpy.ndarray of float
            The posterior density of p at `grid`, of its shape.
        """
        from scipy import stats

        return np.asarray(stats.beta.pdf(np.asarray(grid, dtype=float), self.a, self.b), dtype=float)

    def cdf(self, x: Any) -> Any:
        """Posterior probability P(p <= x) (0 below 0, 1 above 1).

        Parameters
        ----------
        x : float or array_like of float
            Value(s) of the success rate p.

        Returns
        -------
        float or numpy.ndarray
            The posterior probability that the success rate is at most x; a float for a scalar
            x, an array of x's shape otherwise.
        """
        from scipy import special  # scipy is imported where used (the session CLI's start-up)

        out = special.betainc(self.a, self.b, np.clip(x, 0.0, 1.0))
        return float(out) if np.ndim(out) == 0 else out

    def ppf(self, q: Any) -> Any:
        """Posterior quantile function (inverse of `cdf`; NaN outside [0, 1]).

        Parameters
        ----------
        q : float or array_like of float
            Posterior probabilities, in [0, 1].

        Returns
        -------
        float or numpy.ndarray
            The success rate below which the posterior puts mass q; a float for a scalar q, an
            array of q's shape otherwise.
        """
        from scipy import special

        out = special.betaincinv(self.a, self.b, q)
        return float(out) if np.ndim(out) == 0 else out

    def _logpdf_unnormalised(self, x: float) -> float:
        # (a-1) log x + (b-1) log(1-x); -inf at an end where the density vanishes
        from scipy import special

        return float(special.xlogy(self.a - 1.0, x) + special.xlog1py(self.b - 1.0, -x))

    def rvs(self, size: int, seed: int) -> np.ndarray:
        """`size` independent draws of p from the posterior, reproducible from `seed`.

        Parameters
        ----------
        size : int
            The number of draws (>= 0).
        seed : int
            The seed of numpy.random.default_rng (>= 0).

        Returns
        -------
        numpy.ndarray of float
            The draws of the success rate p from Beta(a, b).

        Raises
        ------
        ValueError
            If size or seed is not a non-negative integer.
        """
        size = _check_count("size", size)
        rng = np.random.default_rng(_check_seed(seed))
        return rng.beta(self.a, self.b, size=size)

    # -- credible intervals ------------------------------------------------------------------

    def interval(self, level: float = 0.95, kind: IntervalKind = "equal-tailed") -> Interval:
        """Credible interval [lo, hi] holding posterior mass exactly `level`.

        kind="equal-tailed": lo and hi are the (1 - level)/2 and (1 + level)/2 posterior quantiles.
        kind="hdi": the shortest interval with mass `level` (highest density interval).  For a
        unimodal interior posterior (a, b > 1) the density is equal at both ends.  When the density
        is monotone (a <= 1 or b <= 1, e.g. 0/50 or 50/50 with the uniform prior) the HDI touches
        0 or 1.  For the flat Beta(1, 1) every interval of length `level` is shortest; the central
        one is returned.  For a U-shaped posterior (a, b < 1) the highest density *region* is two
        pieces; the shortest single interval (which touches 0 or 1) is returned.

        Parameters
        ----------
        level : float
            The posterior probability that the success rate lies in the interval, in (0, 1).
        kind : {"equal-tailed", "hdi"}
            Equal-tailed quantiles or the highest density interval.

        Returns
        -------
        Interval
            (low, high) of the credible interval of p.

        Raises
        ------
        ValueError
            If level is not strictly between 0 and 1 or kind is not one of its words.
        """
        lv = _check_level(level)
        if kind == "equal-tailed":
            lo, hi = self.ppf(np.array([(1.0 - lv) / 2.0, (1.0 + lv) / 2.0]))
            return Interval(float(lo), float(hi))
        if kind == "hdi":
            return Interval(*self._hdi(lv))
        raise ValueError(f"interval kind must be one of {_INTERVAL_KINDS}, got {kind!r}")

    def _hdi(self, lv: float) -> tuple[float, float]:
        a, b, ppf = self.a, self.b, self.ppf
        if a == 1.0 and b == 1.0:
            return (1.0 - lv) / 2.0, (1.0 + lv) / 2.0
        if a <= 1.0 and b >= 1.0:  # non-increasing density: mass from the left end
            return 0.0, float(ppf(lv))
        if b <= 1.0 and a >= 1.0:  # non-decreasing density: mass from the right end
            return float(ppf(1.0 - lv)), 1.0
        if a < 1.0 and b < 1.0:  # U-shaped: the shorter of the two end intervals
            left, right = float(ppf(lv)), float(ppf(1.0 - lv))
            return (0.0, left) if left <= 1.0 - right else (right, 1.0)
        # a, b > 1: the interval [ppf(t), ppf(t + lv)] is shortest where the density is equal at
        # both ends; d(width)/dt = 1/f(hi) - 1/f(lo) changes sign exactly once on (0, 1 - lv).
        logpdf = self._logpdf_unnormalised  # the normalising constant cancels in the difference

        def gap(t: float) -> float:
            return float(logpdf(ppf(t + lv)) - logpdf(ppf(t)))

        t_max = 1.0 - lv
        # the log-density is -inf at both ends of [0, 1], so gap(0) = +inf and gap(t_max) = -inf;
        # bracket strictly inside to keep brentq on finite values
        eps = min(1e-12, t_max * 1e-6)
        lo_t, hi_t = eps, t_max - eps
        if gap(lo_t) <= 0.0:
            t = lo_t
        elif gap(hi_t) >= 0.0:
            t = hi_t
        else:
            from scipy import optimize

            t = optimize.brentq(gap, lo_t, hi_t, xtol=1e-15, rtol=4 * np.finfo(float).eps, maxiter=200)
        return float(ppf(t)), float(ppf(t + lv))

    def __repr__(self) -> str:
        return (f"BetaPosterior(successes={self.successes}, n={self.n}, prior={self.prior}) "
                f"~ Beta({self.a:g}, {self.b:g})")

    def __eq__(self, other: object) -> bool:
        if not isinstance(other, BetaPosterior):
            return NotImplemented
        return (self.successes, self.n, self.prior) == (other.successes, other.n, other.prior)

    def __hash__(self) -> int:
        return hash((self.successes, self.n, self.prior))


def _show(x: Any) -> str:
    """repr of a value for an error message, without numpy's scalar wrapper (np.int64(2) -> 2)."""
    return repr(x.item()) if isinstance(x, np.generic) else repr(x)


def _is_number(x: Any) -> bool:
    try:
        float(x)
    except (TypeError, ValueError):
        return False
    return True


# ---------------------------------------------------------------------------------------------
# Support of task-completion values
# ---------------------------------------------------------------------------------------------


def _as_values(values: Any, what: str = "task completion value") -> np.ndarray:
    """1-d float array of values in [0, 1]; ValueError naming the first offending entry."""
    arr = np.asarray(values)
    if arr.ndim == 0:
        arr = arr.reshape(1)
    if arr.ndim != 1:
        raise ValueError(f"{what}s must be one-dimensional, got an array of shape {arr.shape}")
    try:
        out = arr.astype(float)
    except (TypeError, ValueError):
        bad = next(i for i, x in enumerate(arr) if not _is_number(x))
        raise ValueError(f"{what} at index {bad} is {_show(arr[bad])}, not a number") from None
    bad_mask = ~np.isfinite(out) | (out < 0.0) | (out > 1.0)
    if bad_mask.any():
        i = int(np.flatnonzero(bad_mask)[0])
        why = "not a finite number" if not np.isfinite(out[i]) else "outside [0, 1]"
        raise ValueError(f"{what} at index {i} is {_show(arr[i])}, {why}")
    return out


def _milestone_counts(n_milestones: int | Iterable[int]) -> list[int]:
    if isinstance(n_milestones, (str, bytes)):
        raise ValueError(f"n_milestones must be positive integers, got {n_milestones!r}")
    arr = np.asarray(n_milestones)  # what np.ndim and np.ravel read it as
    ms = [n_milestones] if arr.ndim == 0 else list(arr.ravel())
    if not ms:
        raise ValueError("n_milestones is empty; give at least one milestone count")
    out = [as_int(m, "n_milestones", minimum=1, whole_floats=True, must="positive integers") for m in ms]
    return out


def _fmt_support(support: np.ndarray, limit: int = 8) -> str:
    shown = ", ".join(f"{v:.6g}" for v in support[:limit])
    more = f", ... ({support.size} values)" if support.size > limit else ""
    return "{" + shown + more + "}"


def snap_to_support(values: Any, support: np.ndarray, atol: float = 1e-6) -> np.ndarray:
    """Index into `support` (sorted, unique) of the support point nearest to each value.

    Every value must lie within `atol` of a support point; otherwise ValueError names the value,
    its index and the support.

    Parameters
    ----------
    values : array_like of float
        Per-rollout task completion values in [0, 1] (a scalar is one value).
    support : numpy.ndarray of float
        The attainable values, sorted and unique (see `tc_support`).
    atol : float
        The largest distance allowed between a value and its support point.

    Returns
    -------
    numpy.ndarray of int
        For each value the index of its nearest support point (ties go to the lower point).

    Raises
    ------
    ValueError
        If a value is not a finite number in [0, 1], the values are not 1-D, or a value is more
        than `atol` from every support point.
    """
    vals = _as_values(values)
    sup = np.asarray(support, dtype=float)
    if vals.size == 0:
        return np.zeros(0, dtype=np.intp)
    # nearest support point: compare the neighbours on both sides of the insertion point
    right = np.clip(np.searchsorted(sup, vals), 0, sup.size - 1)
    left = np.clip(right - 1, 0, sup.size - 1)
    use_left = np.abs(vals - sup[left]) <= np.abs(vals - sup[right])
    idx = np.where(use_left, left, right)
    off = np.abs(vals - sup[idx]) > atol
    if off.any():
        i = int(np.flatnonzero(off)[0])
        raise ValueError(f"task completion value {_show(vals[i])} (index {i}) is not on the support "
                         f"{_fmt_support(sup)} within atol={atol:g}")
    return idx


def tc_support(n_milestones: int | Iterable[int] | None = None, observed: Any = None,
               atol: float = 1e-6) -> np.ndarray:
    """Sorted attainable task-completion values.

    With `n_milestones` = M: the values k/M, k = 0..M.  With several M (an aggregate over tasks
    with different milestone counts): the union of those grids (e.g. M = 4 and M = 6 give
    {0, 1/6, 1/4, 1/3, 1/2, 2/3, 3/4, 5/6, 1}).  Without `n_milestones`: the unique `observed`
    values.  When both are given, every observed value must lie within `atol` of the support
    (ValueError naming the offending value otherwise).

    Parameters
    ----------
    n_milestones : int or iterable of int, optional
        The milestone count M of the task (or of each task of an aggregate), >= 1.
    observed : array_like of float, optional
        Observed task completion values in [0, 1].
    atol : float
        The tolerance for an observed value to count as a support point.

    Returns
    -------
    numpy.ndarray of float
        The support v_1 < ... < v_K of the task completion outcome.

    Raises
    ------
    ValueError
        If neither argument is given, `observed` alone is empty, a milestone count is not a
        positive integer (or none is given), an observed value is not a number in [0, 1], or an
        observed value is off the milestone grid.
    """
    if n_milestones is None:
        if observed is None:
            raise ValueError("tc_support needs n_milestones or observed values")
        vals = _as_values(observed)
        if vals.size == 0:
            raise ValueError("no observed task completion values to build a support from")
        return np.unique(vals)
    # exact rationals so that e.g. 2/4 and 1/2 (or 1/3 and 2/6) are one point
    fracs = {Fraction(k, m) for m in _milestone_counts(n_milestones) for k in range(m + 1)}
    support = np.array(sorted(float(f) for f in fracs))
    if observed is not None:
        snap_to_support(observed, support, atol=atol)
    return support


# ---------------------------------------------------------------------------------------------
# Dirichlet posterior of the mean task completion
# ---------------------------------------------------------------------------------------------


TC_PRIORS: dict[TcPriorName, str] = {
    "perks": "Dirichlet(1/K, ..., 1/K) on the K support points (Perks 1947: one pseudo-rollout in "
             "total); when every rollout sits at the top (bottom) support point the interval's upper "
             "(lower) end is that point (Brown, Cai & DasGupta 2001)",
    "uniform": "Dirichlet(1, ..., 1) on the K support points (uniform over outcome distributions; "
               "the paper's choice)",
    "bootstrap": "Dirichlet(counts) on the observed values only (Bayesian bootstrap, Rubin 1981)",
}
"""The named priors of the mean task completion, with what each one is."""

# DEFAULT_TC_PRIOR (lbmstats.vocabulary) is "perks": its 95% interval's frequentist coverage was
# measured at 0.927-0.963 on a grid of true distributions, 1 at point masses (docs/posteriors.md,
# benchmarks/coverage_tc.py); the paper's "uniform" under-covers badly (down to 0).


def tc_prior_concentration(prior: float | TcPriorName, n_support: int) -> float:
    """Dirichlet concentration per support point of a named prior (or a number >= 0 as is).

    "perks" -> 1/K, "uniform" -> 1, "bootstrap" -> 0, for K = `n_support` points.

    Parameters
    ----------
    prior : float or {"perks", "uniform", "bootstrap"}
        A name from `TC_PRIORS` or a concentration per support point (finite, >= 0).
    n_support : int
        The number K of support points (used by "perks").

    Returns
    -------
    float
        The Dirichlet parameter added to each support point's count: the prior's pseudo-rollouts
        per point.

    Raises
    ------
    ValueError
        If `prior` is an unknown name, or not a finite number >= 0.
    """
    if isinstance(prior, str):
        if prior not in TC_PRIORS:
            raise ValueError(f"unknown task-completion prior {prior!r} (use {', '.join(TC_PRIORS)} or a number >= 0)")
        return {"perks": 1.0 / n_support, "uniform": 1.0, "bootstrap": 0.0}[prior]
    try:
        pr = float(prior)
    except (TypeError, ValueError):
        raise ValueError(f"prior concentration must be a number >= 0, got {prior!r}") from None
    if not (math.isfinite(pr) and pr >= 0.0):
        raise ValueError(f"prior concentration must be finite and >= 0, got {prior!r}")
    return pr


class DirichletMeanPosterior:
    """Posterior of the mean task completion mu = sum_j w_j v_j under a Dirichlet model.

    Parameters
    ----------
    values : array_like of float
        Per-rollout task completion in [0, 1] (non-empty).
    support : array_like of float, optional
        The attainable values v_j (see `tc_support`), sorted without duplicates; default: the
        unique observed values. Observed values are snapped to the nearest support point within
        `atol`.
    prior : float or {"perks", "uniform", "bootstrap"}
        A name from `TC_PRIORS` or a Dirichlet concentration per support point (>= 0).
        "perks" (default) is 1/K per point for K support points: one pseudo-rollout in total,
        spread over the support; its 95% interval's frequentist coverage was measured at
        0.927-0.963 on a grid of true distributions (docs/posteriors.md).  "uniform" (= 1.0) is
        uniform over the outcome distributions on the support (the paper's choice), which pulls the
        posterior of mu towards the support mean (0.5 for k/M grids): the posterior mean is
        (n * xbar + K * vbar) / (n + K).  "bootstrap" (= 0.0) is the Bayesian bootstrap:
        Dirichlet(counts) over the observed values only (the support is reduced to them).
    n_draws, seed : int
        The number of posterior draws of mu behind `interval`/`density`/`draws` (>= 1), taken
        lazily on first use from numpy.random.default_rng(seed) (seed >= 0) and cached.
    atol : float
        The snapping tolerance (default 1e-6).
    boundary : bool, optional
        The interval convention of Brown, Cai & DasGupta (2001) for the Jeffreys interval,
        carried over: when every rollout sits at the top support point the interval's upper end is
        that point, and when every rollout sits at the bottom point its lower end is.  Default: on
        for "perks", off otherwise (so "uniform" gives the paper's plain equal-tailed interval).

    Raises
    ------
    ValueError
        If there are no values, a value or support point is not a finite number in [0, 1], the
        support is empty or not increasing, a value is off the support, n_draws < 1, seed is not
        a non-negative integer, or the prior is invalid.
    """

    def __init__(self, values: Any, support: Any = None, prior: float | TcPriorName = DEFAULT_TC_PRIOR,
                 n_draws: int = 10000, seed: int = 0, *, atol: float = 1e-6,
                 boundary: bool | None = None) -> None:
        vals = _as_values(values)
        if vals.size == 0:
            raise ValueError("no task completion values: the Dirichlet posterior needs at least one rollout")
        n_draws = _check_count("n_draws", n_draws)
        if n_draws < 1:
            raise ValueError("n_draws must be at least 1")
        self.seed: int = _check_seed(seed)
        self.n_draws: int = n_draws
        self.n: int = int(vals.size)

        if support is None:
            sup = np.unique(vals)
        else:
            sup = _as_values(support, what="support value")
            if sup.size == 0:
                raise ValueError("support is empty")
            if np.any(np.diff(sup) <= 0):
                raise ValueError("support must be sorted in increasing order without duplicates")
        pr = tc_prior_concentration(prior, sup.size)
        self.prior_name: str | None = prior if isinstance(prior, str) else None
        self.prior: float = pr
        self.boundary: bool = (self.prior_name == "perks") if boundary is None else bool(boundary)
        idx = snap_to_support(vals, sup, atol=atol)
        counts = np.bincount(idx, minlength=sup.size).astype(float)
        if pr == 0.0:  # Bayesian bootstrap: only the observed points carry mass
            keep = counts > 0
            sup, counts = sup[keep], counts[keep]
        self.support: np.ndarray = sup
        self.counts: np.ndarray = counts
        self.concentration: np.ndarray = counts + pr

    # -- analytic moments -------------------------------------------------------------------

    @property
    def mean(self) -> float:
        """Posterior mean of mu: sum(alpha_j v_j) / sum(alpha_j)."""
        alpha = self.concentration
        return float(alpha @ self.support / alpha.sum())

    @property
    def var(self) -> float:
        """Posterior variance of mu: (sum(alpha_j v_j^2)/A - mean^2) / (A + 1), A = sum(alpha_j)."""
        alpha, v = self.concentration, self.support
        total = alpha.sum()
        m = alpha @ v / total
        second = alpha @ (v * v) / total
        return float(max(second - m * m, 0.0) / (total + 1.0))

    @property
    def empirical_mean(self) -> float:
        """Sample mean of the (snapped) observed values."""
        return float(self.counts @ self.support / self.counts.sum())

    @property
    def is_degenerate(self) -> bool:
        """True when the posterior of mu is a point mass (a single support point carries mass)."""
        return int(np.count_nonzero(self.concentration > 0)) <= 1

    # -- sampled quantities -----------------------------------------------------------------

    @cached_property
    def draws(self) -> np.ndarray:
        """`n_draws` posterior draws of mu (read-only array), reproducible from `seed`.

        A Dirichlet vector is independent Gamma(alpha_j) variates divided by their sum, so
        mu = (G @ v) / G.sum(axis=1) for a (n_draws, K) matrix G of gamma variates.
        """
        alpha, v = self.concentration, self.support
        pos = alpha > 0
        if np.count_nonzero(pos) <= 1:
            out = np.full(self.n_draws, float(v[pos][0]))
        else:
            rng = np.random.default_rng(self.seed)
            a, vp = alpha[pos], v[pos]
            out = np.empty(self.n_draws)
            # row blocks bound the memory of G; the generator fills consecutive blocks with the
            # same stream as one big call, so the draws do not depend on the block size
            rows = max(1, _DRAW_BLOCK // a.size)
            for start in range(0, self.n_draws, rows):
                stop = min(start + rows, self.n_draws)
                g = rng.standard_gamma(a, size=(stop - start, a.size))
                out[start:stop] = (g @ vp) / g.sum(axis=1)
            # rounding can leave a draw an ulp outside the convex hull of the support
            np.clip(out, v[pos][0], v[pos][-1], out=out)
        out.setflags(write=False)
        return out

    def interval(self, level: float = 0.95) -> Interval:
        """Equal-tailed credible interval of mu: the (1-level)/2 and (1+level)/2 quantiles of the draws.

        With `boundary` (default for the "perks" prior) an end is moved to the support's top
        (bottom) point when every rollout sits there, so that a policy that completed every
        rollout is not excluded from its own interval (the posterior mass is then (1+level)/2).

        Parameters
        ----------
        level : float
            The posterior probability the interval is to hold, in (0, 1).

        Returns
        -------
        Interval
            (low, high) of the credible interval of the mean task completion mu.

        Raises
        ------
        ValueError
            If level is not strictly between 0 and 1.
        """
        lv = _check_level(level)
        lo, hi = _interval_from_draws(self.draws[None, :], self.counts[None, :], lv, self.boundary,
                                      self.support)
        return Interval(float(lo[0]), float(hi[0]))

    def density(self, grid: Any, reflect: bool = True) -> np.ndarray:
        """Posterior density of mu at `grid`: Gaussian KDE (scipy.stats.gaussian_kde) of the draws.

        mu lies between the smallest and largest support point carrying mass; with reflect=True
        (default) the KDE is reflected at those bounds, so no mass leaks outside them and the
        density integrates to 1 over them (0 outside).  reflect=False gives the plain KDE.
        A degenerate posterior (point mass) returns zeros.

        Parameters
        ----------
        grid : array_like of float
            Values of the mean task completion mu at which to evaluate the density.
        reflect : bool
            Reflect the KDE at the smallest and largest support point carrying mass.

        Returns
        -------
        numpy.ndarray of float
            The estimated posterior density of mu at `grid`, of its shape.
        """
        x = np.asarray(grid, dtype=float)
        if self.is_degenerate or np.ptp(self.draws) == 0.0:
            return np.zeros_like(x)
        # scipy's gaussian_kde fixes the bandwidth (Scott's rule); the 1-d sum itself is
        # evaluated by _gaussian_kde_1d, which skips draws too far away to matter
        from scipy import stats

        h = float(np.sqrt(stats.gaussian_kde(self.draws).covariance[0, 0]))
        if reflect:
            pos = self.concentration > 0
            lo, hi = float(self.support[pos][0]), float(self.support[pos][-1])
            return reflected_gaussian_kde(self._sorted_draws, h, x, lo, hi, assume_sorted=True)
        return _gaussian_kde_1d(self._sorted_draws, h, x.ravel()).reshape(x.shape)

    @cached_property
    def _sorted_draws(self) -> np.ndarray:
        return np.sort(self.draws)

    def __repr__(self) -> str:
        prior = self.prior_name if self.prior_name is not None else f"{self.prior:g}"
        return (f"DirichletMeanPosterior(n={self.n}, support_size={self.support.size}, prior={prior}, "
                f"mean={self.mean:.4g}, seed={self.seed})")


def _interval_from_draws(draws: np.ndarray, counts: np.ndarray, lv: float, boundary: bool,
                         support: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Equal-tailed intervals from rows of draws (R, D), with the boundary convention on counts (R, K)."""
    lo, hi = np.quantile(draws, [(1.0 - lv) / 2.0, (1.0 + lv) / 2.0], axis=1)
    if boundary:
        n = counts.sum(axis=1)
        hi = np.where(counts[:, -1] == n, support[-1], hi)
        lo = np.where(counts[:, 0] == n, support[0], lo)
    return lo, hi


def dirichlet_mean_intervals(counts: Any, support: Any, prior: float | TcPriorName = DEFAULT_TC_PRIOR,
                             level: float = 0.95, n_draws: int = 10000, seed: int = 0,
                             boundary: bool | None = None) -> tuple[np.ndarray, np.ndarray]:
    """Intervals of `DirichletMeanPosterior` for many count vectors at once (coverage studies).

    The intervals have the same boundary convention and interval rule as
    `DirichletMeanPosterior.interval`.  All rows share one generator, default_rng(seed), consumed
    row after row, so row 0 equals `DirichletMeanPosterior(..., seed=seed).interval(level)` exactly
    when every support point has positive concentration (true for "perks" and "uniform").

    Parameters
    ----------
    counts : array_like, shape (R, K)
        Rollout counts on the K points of `support` (rows: independent data sets), non-negative
        integers with at least one rollout per row.
    support : array_like of float
        The K attainable task completion values, in [0, 1].
    prior : float or {"perks", "uniform", "bootstrap"}
        As in `DirichletMeanPosterior`.
    level : float
        The posterior probability each interval is to hold, in (0, 1).
    n_draws : int
        Posterior draws of mu per row (>= 1).
    seed : int
        The seed of the one generator (>= 0).
    boundary : bool, optional
        The boundary convention; default: on for "perks", off otherwise.

    Returns
    -------
    lo, hi : numpy.ndarray of float
        The ends of the R equal-tailed credible intervals of the mean task completion at `level`
        under `prior`.

    Raises
    ------
    ValueError
        If counts does not have shape (R, K), holds a negative or fractional count or an empty
        row, or a support value, level, n_draws, seed or prior is invalid.
    """
    c = np.asarray(counts, dtype=float)
    sup = _as_values(support, what="support value")
    if c.ndim != 2 or c.shape[1] != sup.size:
        raise ValueError(f"counts must have shape (R, {sup.size}), got {c.shape}")
    if np.any(c < 0) or np.any(c != np.round(c)) or np.any(c.sum(axis=1) < 1):
        raise ValueError("counts must be non-negative integers with at least one rollout per row")
    lv = _check_level(level)
    n_draws = _check_count("n_draws", n_draws)
    if n_draws < 1:
        raise ValueError("n_draws must be at least 1")
    pr = tc_prior_concentration(prior, sup.size)
    use_boundary = (isinstance(prior, str) and prior == "perks") if boundary is None else bool(boundary)
    alpha = c + pr  # zero concentration (bootstrap, unobserved point): numpy's Gamma(0) is 0, no draw
    rng = np.random.default_rng(_check_seed(seed))
    lo = np.empty(c.shape[0])
    hi = np.empty(c.shape[0])
    rows = max(1, _DRAW_BLOCK // (n_draws * sup.size))
    for start in range(0, c.shape[0], rows):
        stop = min(start + rows, c.shape[0])
        a = alpha[start:stop]
        g = rng.standard_gamma(np.broadcast_to(a[:, None, :], (stop - start, n_draws, sup.size)))
        mu = (g @ sup) / g.sum(axis=2)
        pos = a > 0  # clip to the hull of the points carrying mass, as DirichletMeanPosterior.draws
        first = sup[np.argmax(pos, axis=1)]
        last = sup[sup.size - 1 - np.argmax(pos[:, ::-1], axis=1)]
        np.clip(mu, first[:, None], last[:, None], out=mu)
        lo[start:stop], hi[start:stop] = _interval_from_draws(mu, c[start:stop], lv, use_boundary, sup)
    return lo, hi


_DRAW_BLOCK = 1 << 21  # gamma variates generated at once for DirichletMeanPosterior.draws
_KDE_CUTOFF = 8.0  # kernel truncated at 8 bandwidths: each omitted term is below exp(-32) = 1.3e-14
_KDE_CHUNK = 1 << 21  # elements of the (points x draws) block evaluated at once


def reflected_gaussian_kde(values: Any, h: float, points: Any, low: float, high: float, *,
                           assume_sorted: bool = False) -> np.ndarray:
    """Gaussian kernel density of `values` with bandwidth `h`, reflected at `low` and `high`.

    f(x) = (1/n) sum_i [phi_h(x - v_i) + phi_h(2 low - x - v_i) + phi_h(2 high - x - v_i)] for x
    in [low, high], 0 outside: the reflections return the mass a plain KDE of values in
    [low, high] would leak past the bounds, so f integrates to 1 over [low, high] up to the
    second reflections (mass more than one interval width away). The one reflected KDE of lbmstats:
    the Dirichlet-mean posterior's density (its draws, reflected at the support points carrying
    mass) and the raw task-completion violins of lbmstats.plots (reflected at 0 and 1).

    Parameters
    ----------
    values : array_like
        The sample (1-d); `assume_sorted` when it is already in ascending order.
    h : float
        Kernel standard deviation, > 0.
    points : array_like
        Where to evaluate; the result has its shape.
    low, high : float
        The bounds of the sample's range, low <= high.
    assume_sorted : bool
        Trust that `values` is already in ascending order (skip the sort).

    Returns
    -------
    numpy.ndarray
        f at `points` (kernel truncated at 8 h: see `_gaussian_kde_1d`).
    """
    x = np.asarray(points, dtype=float)
    v = np.asarray(values, dtype=float) if assume_sorted else np.sort(np.asarray(values, dtype=float).ravel())
    flat = x.ravel()
    dens = _gaussian_kde_1d(v, h, flat)
    dens += _gaussian_kde_1d(v, h, 2.0 * low - flat)
    dens += _gaussian_kde_1d(v, h, 2.0 * high - flat)
    dens[(flat < low) | (flat > high)] = 0.0
    return dens.reshape(x.shape)


def _gaussian_kde_1d(sorted_draws: np.ndarray, h: float, points: np.ndarray) -> np.ndarray:
    """Gaussian KDE with bandwidth h of `sorted_draws` (ascending) at `points`.

    Equal to scipy.stats.gaussian_kde with the same bandwidth up to the kernel truncation at
    8 h (absolute error below 1.3e-14 times the kernel's peak 1/(h sqrt(2 pi))); points with
    no draw within 8 h get exactly 0.  Points are processed in sorted order so that each block
    only touches the contiguous range of draws within reach.
    """
    n = sorted_draws.size
    out = np.zeros(points.size)
    order = np.argsort(points, kind="stable")
    pts = points[order]
    first = np.searchsorted(sorted_draws, pts - _KDE_CUTOFF * h, side="left")
    last = np.searchsorted(sorted_draws, pts + _KDE_CUTOFF * h, side="right")
    active = np.flatnonzero(last > first)
    if active.size == 0:
        return out
    block = max(1, _KDE_CHUNK // n)  # bounds memory even if a block spans all draws
    res = np.zeros(pts.size)
    for start in range(0, active.size, block):
        idx = active[start:start + block]
        d = sorted_draws[first[idx[0]]:last[idx[-1]]]
        z = (pts[idx, None] - d[None, :]) / h
        res[idx] = np.exp(-0.5 * z * z).sum(axis=1)
    out[order] = res / (n * h * math.sqrt(2.0 * math.pi))
    return out
