"""Compare all policies of each group of a rollout table: the paper's analysis.

Groups are (outer columns..., task), outer columns = domain, condition by default. For each group:
per-policy posteriors and intervals, all k(k-1)/2 pairwise tests with a family-wise correction
within the group, and Compact Letter Display letters. Each outer group also gets an aggregate
("task": "*") that pools its tasks, pairing rollouts by (task, trial) and ordering the pairs
round-robin over tasks by trial (the first trial of every task, then the second, ...), which is the
order a sequential test would see in an interleaved evaluation.
"""

from __future__ import annotations

import zlib
from dataclasses import dataclass, field, replace
from itertools import combinations
from typing import Any, Iterable, Protocol, Sequence, TypedDict, TypeVar

import numpy as np
import numpy.typing as npt
import pandas as pd

from lbmstats.cld import compact_letters
from lbmstats.dependence import group_dependence, pair_dependences
from lbmstats.errors import UserError
from lbmstats.multiplicity import bonferroni_pair_level
from lbmstats.pairtests import adjust, barnard_p, mcnemar_p, welch_p
from lbmstats.posteriors import (
    TC_PRIORS,
    BetaPosterior,
    DirichletMeanPosterior,
    tc_prior_concentration,
    tc_support,
)
from lbmstats.results import AGGREGATE_TASK, Comparison, GroupResult, PairResult, PolicySummary
from lbmstats.schema import DEFAULT_GROUP, validate_rollouts
from lbmstats.sequential_family import run_family, shaffer_adjust
from lbmstats.vocabulary import (
    CORRECTIONS,
    DEFAULT_TC_PRIOR,
    METRIC_CHOICES,
    METRICS,
    MODES,
    NULLS,
    SUCCESS_TESTS,
    UNDECIDED,
    Correction,
    Decision,
    Interval,
    Metric,
    MetricChoice,
    Mode,
    Null,
    SuccessTest,
    TcPriorName,
)

_T = TypeVar("_T")


class Progress(Protocol):
    """A progress display around the groups' loop: takes the items, yields them back (rich's
    ``track`` with its options bound, e.g.)."""

    def __call__(self, items: Sequence[_T], /) -> Iterable[_T]: ...


@dataclass
class _Arm:
    """The ok rollouts of one policy in one group, sorted by (task, trial)."""

    policy: str
    task_code: npt.NDArray[np.intp]
    trial: npt.NDArray[np.int64]
    success: npt.NDArray[np.bool_]
    tc: npt.NDArray[np.float64] | None
    excluded: int


class _GroupOptions(TypedDict):
    """The settings `_compare_group` takes for every group."""

    alpha: float
    test: SuccessTest
    correction: Correction
    mode: Mode
    null: Null
    level: float
    seed: int
    tc_prior: float | TcPriorName
    n_draws: int


@dataclass(frozen=True)
class CompareSettings:
    """Everything `compare` is asked to do, validated on construction (one line per bad value).

    The result carries the settings it ran with (`Comparison.compare_settings`: the correction and
    grouping resolved) and states them (`Comparison.settings`, the JSON keys of docs/json.md).

    Parameters
    ----------
    metric : {"auto", "success", "task_completion", "both"}
        What is compared: the success rate (Beta posteriors, success test), the mean task
        completion (Dirichlet posteriors of the mean, Welch's t-test), both, or "auto" (both when
        the table has task completion).
    alpha : float
        Family-wise error rate per group, in (0, 1): the probability of declaring any truly equal
        pair of a group different is at most alpha (the pairs of a group share it).
    by : sequence of str, optional
        Outer grouping columns (default domain, condition); task is always the innermost level.
    test : {"lai", "barnard", "mcnemar"}
        Success test: "lai" (sequential, paired by trial, exactly calibrated with n_max = the
        number of pairs), "barnard" (exact, unpaired) or "mcnemar" (exact, paired). Task completion
        always uses Welch's t-test.
    correction : {"bonferroni", "holm", "shaffer"}, optional
        Multiplicity correction over a group's m = k(k-1)/2 pairs. None: the `session_correction`
        column of a session export, else bonferroni (alpha/m per pair). For Lai, holm and shaffer
        are the sequentially rejective procedures of lbmstats.sequential_family (a decided pair's
        level passes to the undecided pairs, whose whole paths are re-checked at the larger
        level); strong FWER <= alpha per group (docs/lai.md).
    mode : {"strict", "per-direction"}
        Lai calibration: "strict" bounds P(declare a>b) + P(declare b>a) by the pair's level;
        "per-direction" bounds each side on its own (up to twice the level in total).
    null : {"independent", "discordant"}
        Lai null: "independent" is the worst case over equal policies with independent outcomes
        within a pair (p = 1/2); "discordant" holds whatever the dependence within a pair (more
        conservative).
    level : float
        Credible level of the reported equal-tailed posterior intervals, in (0, 1).
    seed : int
        Base seed of the Dirichlet posterior draws; each (group, policy) derives its own stream
        from it, so results do not depend on processing order.
    n_max : int, optional
        The budget (pairs) the Lai test was planned with. Default: the number of pairs of the two
        policies, or a session export's `session_n_max` column per group, so that compare
        reproduces a live session that stopped early. Aggregates always use their number of pairs.
    aggregate : bool
        Also compare each outer group's tasks pooled ("task": "*"), pairs in round-robin order.
    tc_prior : {"perks", "uniform", "bootstrap"} or float
        Prior of the mean task completion (lbmstats.posteriors.TC_PRIORS): "perks" (default,
        measured frequentist coverage of its 95% interval 0.927-0.963, docs/posteriors.md),
        "uniform" (the paper's, which under-covers), "bootstrap", or a concentration per point.
    n_draws : int
        Posterior draws of each Dirichlet posterior behind its interval.
    source : str
        Name of the table in error messages.
    progress : callable, optional
        Wraps the iteration over outer groups (a progress bar); no effect on the results.
    override_session_correction : bool
        Allow a `correction` that contradicts a session export's `session_correction`.

    Raises
    ------
    UserError
        On construction, one line for the first bad value: alpha or level outside (0, 1), an
        unknown test, correction, metric, mode, null or tc_prior (or a tc_prior value that
        lbmstats.posteriors refuses), or n_max not a positive integer.
    """

    metric: MetricChoice = "auto"
    alpha: float = 0.05
    by: Sequence[str] | None = None  # kept as a tuple
    test: SuccessTest = "lai"
    correction: Correction | None = None
    mode: Mode = "strict"
    null: Null = "independent"
    level: float = 0.95
    seed: int = 0
    n_max: int | None = None
    aggregate: bool = True
    tc_prior: float | TcPriorName = DEFAULT_TC_PRIOR
    n_draws: int = 10000
    source: str = "<table>"
    progress: Progress | None = field(default=None, compare=False, repr=False)
    override_session_correction: bool = False

    def __post_init__(self) -> None:
        if self.by is not None:
            object.__setattr__(self, "by", tuple(self.by))
        if not 0 < self.alpha < 1:
            raise UserError(f"alpha must be in (0, 1), got {self.alpha}")
        if not 0 < self.level < 1:
            raise UserError(f"interval level must be in (0, 1), got {self.level}")
        if self.test not in SUCCESS_TESTS:
            raise UserError(f"unknown test '{self.test}' (use {', '.join(SUCCESS_TESTS)})")
        if self.correction is not None:
            _check_correction(self.correction)
        if self.metric not in METRIC_CHOICES:
            raise UserError(f"unknown metric '{self.metric}' (use success, task_completion or both)")
        if self.mode not in MODES:
            raise UserError(f"unknown mode '{self.mode}' (use {' or '.join(MODES)})")
        if self.null not in NULLS:
            raise UserError(f"unknown null '{self.null}' (use independent or discordant)")
        _check_tc_prior(self.tc_prior)
        if self.n_max is not None and (isinstance(self.n_max, bool) or not isinstance(self.n_max, (int, np.integer))
                                       or self.n_max < 1):
            raise UserError(f"n_max must be a positive integer, got {self.n_max}")

    def stated(self, metrics: Sequence[str]) -> dict[str, Any]:
        """The settings every output states (JSON keys of docs/json.md, in order).

        tc_prior only when task completion was compared.

        Parameters
        ----------
        metrics : sequence of str
            The metrics that were compared; "task_completion" among them adds ``tc_prior``.

        Returns
        -------
        dict
            ``test``, ``correction``, ``mode``, ``null``, ``interval_level``, ``seed``,
            ``group_by`` (the default grouping when `by` is None) and, for task completion,
            ``tc_prior``: the assumptions under which the output's intervals and decisions hold.
        """
        out: dict[str, Any] = {"test": self.test, "correction": self.correction, "mode": self.mode,
                               "null": self.null, "interval_level": self.level, "seed": self.seed,
                               "group_by": list(self.by) if self.by is not None else list(DEFAULT_GROUP)}
        if "task_completion" in metrics:
            out["tc_prior"] = self.tc_prior
        return out


def compare(df: pd.DataFrame, settings: CompareSettings | None = None, **kwargs: Any) -> Comparison:
    """Run the comparison on a rollout table.

    Parameters
    ----------
    df : pandas.DataFrame
        A rollout table (lbmstats.schema); validated here unless already validated for `by`.
    settings : CompareSettings, optional
        What to compare and how (CompareSettings documents every field and its statistical
        meaning). Default: CompareSettings().
    **kwargs
        Fields of CompareSettings by name (metric=, alpha=, test=, ...), as the keyword arguments
        compare took before the settings object; given with `settings` they override its fields.

    Returns
    -------
    Comparison
        One GroupResult per (metric, group); `compare_settings` is the CompareSettings it ran with
        (correction and grouping resolved, progress dropped), `settings` the stated settings of the
        JSON interface.

    Raises
    ------
    UserError
        Bad settings (see CompareSettings), an unknown correction, a table that breaks the schema
        (RolloutTableError, from validate_rollouts), task completion asked for but absent or
        missing on an ok row, a session export with several `session_correction` or (per group)
        `session_n_max` values, a `correction` that contradicts the session's without
        `override_session_correction`, a Lai pair with more pairs than `n_max`, or a task whose
        task-completion support cannot be built.
    TypeError
        A keyword in `kwargs` that is not a CompareSettings field.
    """
    if settings is None:
        settings = CompareSettings(**kwargs)
    elif kwargs:
        settings = replace(settings, **kwargs)
    correction = _check_correction(
        _session_correction(df, settings.correction, settings.override_session_correction))
    outer = list(settings.by) if settings.by else list(DEFAULT_GROUP)
    if "task" in outer:
        outer.remove("task")  # task is always the innermost level
    settings = replace(settings, correction=correction, by=tuple(outer))
    s, source = settings, settings.source
    if df.attrs.get("lbmstats_validated") != outer:
        df = validate_rollouts(df, source=source, group_by=outer)
    has_tc = "task_completion" in df.columns and df["task_completion"].notna().any()
    if s.metric == "auto":
        metrics: list[Metric] = ["success", "task_completion"] if has_tc else ["success"]
    elif s.metric == "both":
        metrics = list(METRICS)
    else:
        metrics = [s.metric]
    if "task_completion" in metrics:
        if not has_tc:
            raise UserError(f"{source}: no task_completion values; use --metric success")
        missing = (df["status"] == "ok").to_numpy() & df["task_completion"].isna().to_numpy()
        if missing.any():
            i = int(np.flatnonzero(missing)[0])
            raise UserError(f"{source}, row {i + 1}, column 'task_completion': missing value "
                            "(needed for --metric task_completion)")

    n_max = s.n_max
    budgets = _session_budgets(df, outer) if n_max is None and "session_n_max" in df.columns else {}
    groups = _split(df, outer, with_tc="task_completion" in metrics)
    supports = _task_supports(df) if "task_completion" in metrics else {}
    results: list[GroupResult] = []
    opts = _GroupOptions(alpha=s.alpha, test=s.test, correction=correction, mode=s.mode, null=s.null,
                         level=s.level, seed=s.seed, tc_prior=s.tc_prior, n_draws=s.n_draws)
    items = list(groups.items())
    for outer_key, tasks in (s.progress(items) if s.progress else items):
        for task, arms in tasks.items():
            group = dict(zip(outer, outer_key)) | {"task": task}
            budget = n_max if n_max is not None else budgets.get(tuple(outer_key) + (task,))
            for m in metrics:
                sup = supports.get(task) if m == "task_completion" else None
                results.append(_compare_group(m, group, arms, sup, pooled=False, n_max=budget, **opts))
        if s.aggregate and len(tasks) > 1:
            pooled = _pool(tasks)
            group = dict(zip(outer, outer_key)) | {"task": AGGREGATE_TASK}
            for m in metrics:
                sup = None
                if m == "task_completion":
                    sup = np.unique(np.concatenate([supports[t] for t in tasks]))
                results.append(_compare_group(m, group, pooled, sup, pooled=True, n_max=None, **opts))
    # the result keeps what shaped it; the progress display did not (and may hold a console)
    return Comparison(alpha=s.alpha, results=results, settings=settings.stated(metrics),
                      compare_settings=replace(settings, progress=None))


def _check_correction(correction: str) -> Correction:
    """`correction` as the word of CORRECTIONS it equals, else a UserError naming the choices."""
    for word in CORRECTIONS:
        if correction == word:
            return word
    raise UserError(f"unknown correction '{correction}' (use {', '.join(CORRECTIONS)})")


def _check_tc_prior(tc_prior: Any) -> None:
    if isinstance(tc_prior, str) and tc_prior not in TC_PRIORS:
        raise UserError(f"unknown tc_prior '{tc_prior}' (use {', '.join(TC_PRIORS)})")
    try:
        tc_prior_concentration(tc_prior, 1)
    except ValueError as e:
        raise UserError(f"tc_prior: {e}") from None


def _session_budgets(df: pd.DataFrame, outer: list[str]) -> dict[tuple[Any, ...], int]:
    """{(outer..., task): session_n_max} from a session export; one value per group."""
    out: dict[tuple[Any, ...], int] = {}
    for key, sub in df.groupby(outer + ["task"], sort=False, dropna=False):
        vals = pd.unique(sub["session_n_max"].dropna())
        if len(vals) > 1:
            raise UserError(f"group {key}: several session_n_max values ({', '.join(map(str, vals))})")
        if len(vals) == 1:
            out[tuple(_py(k) for k in key)] = int(vals[0])
    return out


def _split(df: pd.DataFrame, outer: list[str], with_tc: bool) -> dict[tuple[Any, ...], dict[str, list[_Arm]]]:
    """{outer key: {task: [arm per policy]}}, policies and tasks in order of first appearance."""
    policy_codes, policies = pd.factorize(df["policy"], sort=False)
    task_codes, tasks = pd.factorize(df["task"], sort=False)
    outer_codes: npt.NDArray[np.integer[Any]] = np.zeros(len(df), dtype=np.int64)
    outer_keys: list[tuple[Any, ...]] = [()]
    if outer:
        gb = df.groupby(outer, sort=False, dropna=False)
        outer_codes = gb.ngroup().to_numpy()
        # the key of each code, read off the group's first row
        first = pd.Series(np.arange(len(df))).groupby(outer_codes).min().sort_index()
        outer_keys = [tuple(_py(df[c].iloc[i]) for c in outer) for i in first.to_numpy()]
    ok = (df["status"] == "ok").to_numpy()
    trial = df["trial"].to_numpy(dtype=np.int64)
    success = df["success"].to_numpy(dtype=bool)
    tc = df["task_completion"].to_numpy(dtype=float) if with_tc else None

    # excluded (non-ok) rollouts per (outer, task, policy)
    excl: dict[tuple[int, int, int], int] = {}
    if not ok.all():
        bad = ~ok
        keys, counts = np.unique(np.stack([outer_codes[bad], task_codes[bad], policy_codes[bad]]),
                                 axis=1, return_counts=True)
        excl = {(int(keys[0, j]), int(keys[1, j]), int(keys[2, j])): int(c) for j, c in enumerate(counts)}

    idx = np.flatnonzero(ok)
    order = idx[_sort_rows(outer_codes[idx], policy_codes[idx], task_codes[idx], trial[idx],
                           len(policies), len(tasks))]
    o, p, t = outer_codes[order], policy_codes[order], task_codes[order]
    cuts = np.flatnonzero((np.diff(o) != 0) | (np.diff(p) != 0) | (np.diff(t) != 0)) + 1
    starts = np.r_[0, cuts]
    ends = np.r_[cuts, len(order)]

    out: dict[tuple[Any, ...], dict[str, list[_Arm]]] = {}
    # iterate groups in first-appearance order of (outer, task), arms in policy appearance order
    per_group: dict[tuple[int, int], list[tuple[int, int, int]]] = {}
    for s, e in zip(starts, ends):
        per_group.setdefault((int(o[s]), int(t[s])), []).append((int(p[s]), s, e))
    for (oc, tcode), slices in sorted(per_group.items()):
        key = outer_keys[oc]
        arms = []
        for pc, s, e in sorted(slices):
            rows = order[s:e]
            arms.append(_Arm(policy=str(policies[pc]), task_code=task_codes[rows], trial=trial[rows],
                             success=success[rows], tc=None if tc is None else tc[rows],
                             excluded=excl.get((oc, tcode, pc), 0)))
        out.setdefault(key, {})[str(tasks[tcode])] = arms
    return out


def _sort_rows(outer: np.ndarray, policy: np.ndarray, task: np.ndarray, trial: np.ndarray,
               n_policies: int, n_tasks: int) -> np.ndarray:
    """The permutation of np.lexsort((trial, task, policy, outer)), faster: the three codes as one
    int64 key, and trial folded in too when the whole key fits in 62 bits (one stable sort)."""
    if len(trial) == 0:
        return np.zeros(0, dtype=np.int64)
    group = (outer.astype(np.int64) * max(n_policies, 1) + policy) * max(n_tasks, 1) + task
    t_min, t_max = int(trial.min()), int(trial.max())
    span = t_max - t_min + 1
    if float(int(group.max()) + 1) * span < 2.0**62:
        return np.argsort(group * span + (trial - t_min), kind="stable")
    return np.lexsort((trial, group))


def _pool(tasks: dict[str, list[_Arm]]) -> list[_Arm]:
    """Pool a group's tasks per policy; rollouts ordered round-robin over tasks by trial."""
    by_policy: dict[str, list[_Arm]] = {}
    for arms in tasks.values():
        for a in arms:
            by_policy.setdefault(a.policy, []).append(a)
    pooled = []
    for policy, arms in by_policy.items():
        def cat(f: str, arms: list[_Arm] = arms) -> np.ndarray:
            return np.concatenate([getattr(a, f) for a in arms])

        task_code, trial = cat("task_code"), cat("trial")
        rank = _rank_within(task_code)  # position within its task (arms are sorted by trial)
        order = np.lexsort((task_code, rank))
        pooled.append(_Arm(policy=policy, task_code=task_code[order], trial=trial[order],
                           success=cat("success")[order],
                           tc=None if arms[0].tc is None else cat("tc")[order],
                           excluded=sum(a.excluded for a in arms)))
    return pooled


def _task_supports(df: pd.DataFrame) -> dict[str, np.ndarray]:
    """Attainable task-completion values per task: k/M from n_milestones, else the observed values."""
    out: dict[str, np.ndarray] = {}
    has_m = "n_milestones" in df.columns
    for task, sub in df[df["status"] == "ok"].groupby("task", sort=False):
        values = sub["task_completion"].to_numpy(dtype=float)
        try:
            ms = [int(m) for m in sub["n_milestones"].dropna().unique()] if has_m else []
            out[str(task)] = tc_support(ms or None, observed=values)
        except ValueError as e:
            raise UserError(f"task '{task}': {e}") from None
    return out


def _pair_key(a: _Arm) -> np.ndarray:
    return a.task_code.astype(np.int64) * (1 << 32) + a.trial


def _paired(a: _Arm, b: _Arm, pooled: bool) -> tuple[np.ndarray, np.ndarray, int]:
    """Indices into a and b of their common (task, trial) pairs in evaluation order, and #unpaired."""
    ka, kb = _pair_key(a), _pair_key(b)
    if len(ka) == len(kb) and np.array_equal(ka, kb):  # the usual case: every trial run by both
        ia = np.arange(len(ka))
        return ia, ia, 0
    if pooled:
        # arms are in round-robin order, not sorted by key: sort, intersect, restore a's order
        sa, sb = np.argsort(ka, kind="stable"), np.argsort(kb, kind="stable")
        _, ia, ib = np.intersect1d(ka[sa], kb[sb], assume_unique=True, return_indices=True)
        ia, ib = sa[ia], sb[ib]
        keep = np.argsort(ia, kind="stable")
        ia, ib = ia[keep], ib[keep]
        # a's order is round-robin over a's tasks; recompute rank on the common pairs only so that
        # a trial missing from b does not shift the interleaving
        rank = _rank_within(a.task_code[ia])
        o = np.lexsort((a.task_code[ia], rank))
        ia, ib = ia[o], ib[o]
    else:
        _, ia, ib = np.intersect1d(ka, kb, assume_unique=True, return_indices=True)
    unpaired = len(ka) + len(kb) - 2 * len(ia)
    return ia, ib, unpaired


def _rank_within(codes: np.ndarray) -> np.ndarray:
    """Position of each element among the elements with the same code, in array order."""
    order = np.argsort(codes, kind="stable")
    sorted_codes = codes[order]
    starts = np.r_[0, np.flatnonzero(np.diff(sorted_codes)) + 1]
    first = np.repeat(starts, np.diff(np.r_[starts, len(codes)]))
    rank = np.empty(len(codes), dtype=np.int64)
    rank[order] = np.arange(len(codes)) - first
    return rank


def _compare_group(metric: Metric, group: dict[str, Any], arms: list[_Arm],
                   support: npt.NDArray[np.float64] | None, pooled: bool, *,
                   alpha: float, test: SuccessTest, correction: Correction, mode: Mode, null: Null, level: float,
                   seed: int, tc_prior: float | TcPriorName, n_draws: int, n_max: int | None) -> GroupResult:
    k = len(arms)
    summaries: dict[str, dict[str, Any]] = {}
    post: BetaPosterior | DirichletMeanPosterior
    for a in arms:
        if metric == "success":
            s, n = int(a.success.sum()), len(a.success)
            post = BetaPosterior(s, n)
            summaries[a.policy] = dict(n=n, successes=s, mean=s / n if n else float("nan"),
                                       posterior=post, values=a.success)
        else:
            assert a.tc is not None  # task-completion arms carry tc (_split with_tc)
            post = DirichletMeanPosterior(a.tc, support=support, prior=tc_prior, n_draws=n_draws,
                                          seed=_derived_seed(seed, group, a.policy))
            summaries[a.policy] = dict(n=len(a.tc), successes=None, mean=float(np.mean(a.tc)),
                                       posterior=post, values=a.tc)

    pairs: list[PairResult] = []
    raw_p: list[float] = []
    pending: list[dict[str, Any]] = []
    paired_outcomes: dict[tuple[str, str], tuple[np.ndarray, np.ndarray]] = {}  # for the diagnostic
    if metric == "success" and test == "lai":
        pairs, paired_outcomes = _lai_family(group, arms, pooled, alpha=alpha, correction=correction,
                                             mode=mode, null=null, n_max=n_max)
    for a, b in combinations(arms, 2):
        if metric == "success" and test == "lai":
            break
        ia, ib, unpaired = _paired(a, b, pooled)
        if metric == "success" and test == "mcnemar":
            p = mcnemar_p(a.success[ia], b.success[ib])
            n_used, diff = len(ia), a.success[ia].mean() - b.success[ib].mean() if len(ia) else 0.0
        elif metric == "success":  # barnard, unpaired: every rollout counts
            p = barnard_p(a.success, b.success)
            n_used, diff, unpaired = len(a.success) + len(b.success), a.success.mean() - b.success.mean(), 0
        else:  # welch, unpaired
            assert a.tc is not None and b.tc is not None  # task-completion arms carry tc
            p = welch_p(a.tc, b.tc)
            n_used, diff, unpaired = len(a.tc) + len(b.tc), float(np.mean(a.tc) - np.mean(b.tc)), 0
        raw_p.append(p)
        pending.append(dict(a=a.policy, b=b.policy, test="welch" if metric != "success" else test,
                            n_pairs=n_used, diff=diff, p=p, unpaired=unpaired))
    if pending:
        if correction == "shaffer":
            reject, p_adj = shaffer_adjust(raw_p, alpha, k, list(combinations(range(k), 2)))
        else:
            reject, p_adj = adjust(raw_p, alpha, correction)
        level_per_pair = bonferroni_pair_level(alpha, k) if correction == "bonferroni" else alpha
        for d, rej, pa in zip(pending, reject, p_adj):
            decision: Decision = "undecided" if not rej or d["diff"] == 0 else ("a>b" if d["diff"] > 0 else "b>a")
            pairs.append(PairResult(d["a"], d["b"], d["test"], level_per_pair, decision, d["n_pairs"],
                                    p_value=d["p"], p_adjusted=float(pa), unpaired=d["unpaired"]))

    # the dependence diagnostic of the Lai null (lbmstats.dependence), one scipy call per test
    checks = dict(zip(paired_outcomes, pair_dependences(list(paired_outcomes.values()))))
    pairs = [replace(p, dependence=checks[(p.a, p.b)]) if (p.a, p.b) in checks else p for p in pairs]

    names = [a.policy for a in arms]
    means = [summaries[n]["mean"] for n in names]
    separated = [(p.a, p.b) for p in pairs if p.separated]
    letters = compact_letters(names, [(-1.0 if np.isnan(x) else x) for x in means], separated)
    policies = []
    for a in arms:
        summary = summaries[a.policy]
        lo, hi = summary["posterior"].interval(level)
        policies.append(PolicySummary(policy=a.policy, n=summary["n"], mean=summary["mean"],
                                      interval=Interval(float(lo), float(hi)), letters=letters[a.policy],
                                      values=summary["values"], posterior=summary["posterior"],
                                      successes=summary["successes"], excluded=a.excluded))
    return GroupResult(metric=metric, group=group, policies=policies, pairs=pairs,
                       dependence=group_dependence(checks, decided={(p.a, p.b) for p in pairs if p.separated})
                       if checks else None)


def _lai_family(group: dict[str, Any], arms: list[_Arm], pooled: bool, *, alpha: float, correction: Correction,
                mode: Mode, null: Null, n_max: int | None
                ) -> tuple[list[PairResult], dict[tuple[str, str], tuple[np.ndarray, np.ndarray]]]:
    """All pairs' Lai tests of one group under the family correction (one call: sequential_family),
    and each pair's paired outcomes (for the dependence check of the null)."""
    k = len(arms)
    idx_pairs = list(combinations(range(k), 2))
    paths, budgets, unpaired_counts, clocks, lengths = [], [], [], [], []
    keys = [_pair_key(a) for a in arms]
    for i, j in idx_pairs:
        a, b = arms[i], arms[j]
        ia, ib, unpaired = _paired(a, b, pooled)
        if n_max is not None and len(ia) > n_max:
            raise UserError(f"group {_describe(group)}: {a.policy} and {b.policy} have {len(ia)} pairs, "
                            f"more than the Lai budget n_max={n_max}")
        paths.append((a.success[ia], b.success[ib]))
        budgets.append(n_max if n_max is not None else max(len(ia), 1))
        unpaired_counts.append(unpaired)
        lengths.append(len(ia))
        clocks.append(keys[i][ia])
    # One clock for the group: trial order (task, trial) when not pooled. Pooled aggregates (and any
    # pair whose keys do not increase) use each pair's own position; the FWER does not depend on
    # the clock (docs/lai.md), only which of two crossings comes first does.
    if not pooled and all(len(c) < 2 or np.all(np.diff(c) > 0) for c in clocks):
        union = np.unique(np.concatenate(clocks)) if clocks else np.zeros(0, np.int64)
        clocks = [np.searchsorted(union, c) for c in clocks]
    else:
        clocks = [np.arange(len(c)) for c in clocks]
    outcomes = run_family(paths, budgets, alpha, correction=correction, mode=mode, null=null,
                          clocks=clocks, k=k, pairs=idx_pairs)
    out, paired = [], {}
    for (i, j), o, n_pairs, unpaired, budget, path in zip(idx_pairs, outcomes, lengths, unpaired_counts, budgets,
                                                          paths):
        a, b = arms[i], arms[j]
        if n_pairs == 0:
            out.append(PairResult(a.policy, b.policy, "lai", o.alpha, UNDECIDED, 0, stopped_at=0,
                                  unpaired=unpaired))
            continue
        paired[(a.policy, b.policy)] = path
        pa, pb = _null_errors(o.boundary, budget, o.alpha, mode, null)
        stopped = o.stopped_at if o.stopped_at is not None else n_pairs
        out.append(PairResult(a.policy, b.policy, "lai", o.alpha, o.decision, n_pairs, stopped_at=int(stopped),
                              unpaired=unpaired, n_max=budget, worst_case_error=pa + pb,
                              worst_case_error_per_side=(pa, pb)))
    return out, paired


def _null_errors(boundary: np.ndarray, n_max: int, level: float, mode: Mode, null: Null) -> tuple[float, float]:
    """Exact worst-case (P(a>b), P(b>a)) under `null` of the region a pair was decided with (or its
    final one): the calibration's own numbers when the region is the calibrated one at that level
    (always so under Bonferroni), else one exact DP on the region."""
    from lbmstats.lai import calibrate, type_one_error_for_boundary

    cal = calibrate(int(n_max), float(level), mode, null)
    if np.array_equal(cal.boundary, boundary):
        return float(cal.p_a_null), float(cal.p_b_null)
    pa, pb = type_one_error_for_boundary(np.asarray(boundary), null)
    return float(pa), float(pb)


def _session_correction(df: pd.DataFrame, correction: Correction | None, override: bool) -> str:
    """The correction to use: ours, else the session's (`session_correction`), else bonferroni."""
    vals = []
    if "session_correction" in df.columns:
        vals = [str(v) for v in pd.unique(df["session_correction"].dropna())]
    if len(vals) > 1:
        raise UserError(f"column 'session_correction': several values ({', '.join(vals)}); "
                        "analyse one session at a time")
    planned = vals[0] if vals else None
    if correction is None:
        return planned or "bonferroni"
    if planned is not None and correction != planned and not override:
        raise UserError(f"--correction {correction}: the session was planned with --correction {planned} "
                        "(column 'session_correction'); pass --override-session-correction to analyse it "
                        "under another correction on purpose")
    return correction


def _derived_seed(seed: int, group: dict[str, Any], policy: str) -> int:
    """A per-(group, policy) seed from the base seed, independent of processing order."""
    key = repr(sorted((k, str(v)) for k, v in group.items())) + "|" + policy
    return int(np.random.SeedSequence([int(seed), zlib.crc32(key.encode())]).generate_state(1)[0])


def _describe(group: dict[str, Any]) -> str:
    return ", ".join(f"{k}={v}" for k, v in group.items())


def _py(x: object) -> object:
    """A numpy scalar as its Python value (group keys of plain values); anything else as it is."""
    return x.item() if isinstance(x, np.generic) else x
