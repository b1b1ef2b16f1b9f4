"""Result objects of a comparison (what `lbmstats compare` computes and prints).

They are plain frozen dataclasses, in the spirit of scipy.stats result objects: every number a
report shows is an attribute, and `to_dict()` gives the stable JSON interface documented in
docs/json.md.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Any

import numpy as np

# what every output states: the sentences live in lbmstats.meanings (re-exported here)
from lbmstats.meanings import BATCH_NULLS, CORRECTION_MEANINGS, FAMILY, LETTERS, MODES, NULLS  # noqa: F401
from lbmstats.vocabulary import UNDECIDED, Decision, Interval, Metric, PairTest

AGGREGATE_TASK = "*"


@dataclass(frozen=True)
class PolicySummary:
    """One policy within one group.

    mean: the point estimate shown (empirical success rate, or empirical mean task completion).
    interval: the equal-tailed credible interval of the posterior (Beta for success, Dirichlet
        posterior of the mean for task completion) at level `interval_level` of the comparison.
    values: the per-rollout outcomes that entered the statistics (bool or float array).
    posterior: the posterior object (lbmstats.posteriors.BetaPosterior or DirichletMeanPosterior).
    """

    policy: str
    n: int
    mean: float
    interval: Interval
    letters: str
    values: np.ndarray = field(repr=False, compare=False)
    posterior: Any = field(default=None, repr=False, compare=False)
    successes: int | None = None
    excluded: int = 0  # rows with status other than ok, counted and reported

    def to_dict(self) -> dict[str, Any]:
        """The policy's JSON object (docs/json.md): n, successes, mean, interval, letters, excluded.

        ``successes`` only for success, ``excluded`` only when non-zero; NaN becomes None.
        """
        d: dict[str, Any] = {"policy": self.policy, "n": self.n}
        if self.successes is not None:
            d["successes"] = self.successes
        d["mean"] = _clean(self.mean)
        d["interval"] = [_clean(self.interval[0]), _clean(self.interval[1])]
        d["letters"] = self.letters
        if self.excluded:
            d["excluded"] = self.excluded
        return d


@dataclass(frozen=True)
class PairResult:
    """One pairwise test of a group.

    alpha: the per-pair level after the multiplicity correction (Bonferroni: global alpha / pairs).
    decision: "a>b", "b>a" or "undecided" (no significant difference at that level).
    stopped_at: for the sequential Lai test, the pair index (1-based) at which it stopped, else None.
    n_pairs: paired observations available (paired tests) or rollouts of a+b (unpaired tests).
    p_value: for batch tests, the raw p-value; p_adjusted the multiplicity-adjusted one.
    """

    a: str
    b: str
    test: PairTest
    alpha: float
    decision: Decision
    n_pairs: int
    stopped_at: int | None = None
    p_value: float | None = None
    p_adjusted: float | None = None
    unpaired: int = 0  # trials one of the two policies lacks (left out of paired tests)
    n_max: int | None = None  # Lai only: the budget the test was calibrated for
    # Lai only: the exact worst-case probability, under the calibration's null, of any false
    # declaration (LaiCalibration.type_one_error) and of each side (P(a>b), P(b>a)).
    worst_case_error: float | None = None
    worst_case_error_per_side: tuple[float, float] | None = None
    # paired success tests: the 2x2 table and exact tests of the default null (lbmstats.dependence)
    dependence: Any = field(default=None, repr=False, compare=False)

    @property
    def separated(self) -> bool:
        return self.decision != UNDECIDED

    def to_dict(self) -> dict[str, Any]:
        """The pair's JSON object (docs/json.md); optional fields only when set, NaN as None."""
        d: dict[str, Any] = {"a": self.a, "b": self.b, "test": self.test,
                             "alpha": _clean(self.alpha), "decision": self.decision}
        if self.stopped_at is not None:
            d["stopped_at"] = self.stopped_at
        d["n_pairs"] = self.n_pairs
        if self.n_max is not None:
            d["n_max"] = self.n_max
        if self.p_value is not None:
            d["p_value"] = _clean(self.p_value)
        if self.p_adjusted is not None:
            d["p_adjusted"] = _clean(self.p_adjusted)
        if self.unpaired:
            d["unpaired"] = self.unpaired
        if self.worst_case_error is not None:
            d["worst_case_error"] = _clean(self.worst_case_error)
        if self.worst_case_error_per_side is not None:
            d["worst_case_error_per_side"] = [_clean(x) for x in self.worst_case_error_per_side]
        if self.dependence is not None:
            d["dependence"] = self.dependence.to_dict()
        return d


@dataclass(frozen=True)
class GroupResult:
    """All policies of one group (outer grouping columns + task) for one metric."""

    metric: Metric
    group: dict[str, Any]
    policies: list[PolicySummary]
    pairs: list[PairResult]
    # Lai groups: the dependence diagnostic over the group's pairs (lbmstats.dependence.GroupDependence)
    dependence: Any = field(default=None, repr=False, compare=False)

    @property
    def is_aggregate(self) -> bool:
        return self.group.get("task") == AGGREGATE_TASK

    def policy(self, name: str) -> PolicySummary:
        """The summary of one policy of the group.

        Parameters
        ----------
        name : str
            The policy label, as in the table's ``policy`` column.

        Returns
        -------
        PolicySummary
            Its estimate, credible interval and letters within this group.

        Raises
        ------
        KeyError
            No policy of the group has that name.
        """
        for p in self.policies:
            if p.policy == name:
                return p
        raise KeyError(name)

    @property
    def letters(self) -> dict[str, str]:
        return {p.policy: p.letters for p in self.policies}

    def to_dict(self) -> dict[str, Any]:
        """The group's JSON object (docs/json.md): metric, group, policies, pairs, dependence."""
        d = {"metric": self.metric, "group": {k: _clean(v) for k, v in self.group.items()},
             "policies": [p.to_dict() for p in self.policies],
             "pairs": [p.to_dict() for p in self.pairs]}
        if self.dependence is not None:
            d["dependence"] = self.dependence.to_dict()
        return d


@dataclass(frozen=True)
class Comparison:
    """Everything `compare` computed: one GroupResult per (metric, group).

    settings: the stated settings (test, correction, mode, null, interval_level, seed, group_by and,
    with task completion, tc_prior), the keys of the JSON interface; compare_settings: the
    CompareSettings object behind them.
    """

    alpha: float
    results: list[GroupResult]
    settings: dict[str, Any] = field(default_factory=dict)
    # the lbmstats.compare.CompareSettings it ran with (correction and grouping resolved); None for
    # a Comparison built by hand. `settings` is what the outputs state (the JSON keys).
    compare_settings: Any = field(default=None, repr=False, compare=False)

    def select(self, metric: str | None = None, **group: Any) -> list[GroupResult]:
        """The results of one metric whose group matches all given key=value pairs.

        Parameters
        ----------
        metric : str or None, default None
            "success" or "task_completion"; None keeps every metric.
        **group
            Grouping columns and values to match (e.g. ``task="*"`` for the aggregates); a key the
            group lacks matches only the value None.

        Returns
        -------
        list of GroupResult
            The matching results in the comparison's order (possibly empty).
        """
        out = []
        for r in self.results:
            if metric is not None and r.metric != metric:
                continue
            if all(r.group.get(k) == v for k, v in group.items()):
                out.append(r)
        return out

    def to_dict(self) -> dict[str, Any]:
        """The whole JSON interface (docs/json.md): version, alpha, settings, assumptions, results."""
        from lbmstats import __version__

        d: dict[str, Any] = {"lbmstats_version": __version__, "alpha": self.alpha}
        d.update({k: _clean(v) for k, v in self.settings.items()})
        d["assumptions"] = assumptions(self)
        d["results"] = [r.to_dict() for r in self.results]
        return d

    @property
    def flagged_groups(self) -> list[GroupResult]:
        """Groups whose data contradict the independent Lai null (lbmstats.dependence)."""
        return [r for r in self.results if r.dependence is not None and r.dependence.contradicts_null]




def _tc_prior_text(v: Any) -> str:
    if v is None:
        return "Dirichlet posterior of the mean over the attainable values k/M"
    if isinstance(v, str):
        return f"Dirichlet posterior of the mean over the attainable values k/M, prior {v!r}"
    f = float(v)
    if f == 0:
        return "Bayesian bootstrap (Dirichlet(0) prior) over the attainable values k/M"
    if f == 1:
        return "Dirichlet posterior of the mean, uniform Dirichlet(1, ..., 1) prior over the values k/M"
    return f"Dirichlet posterior of the mean, Dirichlet({f:g}, ..., {f:g}) prior over the values k/M"


def assumptions(comparison: Comparison) -> dict[str, Any]:
    """The statement every output carries: null, mode, family, correction, intervals, letters.

    Read from ``comparison.settings`` (test, null, mode, correction, interval_level, tc_prior), so
    that it always describes what was run. The exact achieved error of each pair is in the pairs
    (``worst_case_error``); here is its largest value per test.

    Parameters
    ----------
    comparison : Comparison
        The result whose assumptions are stated; missing settings read as the defaults (test
        "lai", correction "bonferroni", null "independent", mode "strict", level 0.95).

    Returns
    -------
    dict
        The ``assumptions`` object of docs/json.md: the family and its alpha, the correction and
        its meaning; per metric the test and the null it tests (for Lai also the mode, the largest
        exact worst-case error over the pairs, and the dependence check's level and counts); the
        interval kind (equal-tailed posterior credible interval), level and prior; the meaning of
        the letters.
    """
    s = comparison.settings
    metrics = sorted({r.metric for r in comparison.results})
    test = s.get("test", "lai")
    correction = s.get("correction", "bonferroni")
    out: dict[str, Any] = {
        "family": FAMILY, "family_alpha": _clean(comparison.alpha),
        "correction": correction, "correction_meaning": CORRECTION_MEANINGS.get(correction, correction),
    }
    if "success" in metrics:
        if test == "lai":
            null, mode = s.get("null", "independent"), s.get("mode", "strict")
            errs = [p.worst_case_error for r in comparison.results for p in r.pairs
                    if p.worst_case_error is not None]
            out["success"] = {"test": "lai", "null": null, "null_meaning": NULLS.get(null, null),
                              "mode": mode, "mode_meaning": MODES.get(mode, mode),
                              "worst_case_error_max": _clean(max(errs)) if errs else None,
                              "worst_case_error_source": "exact dynamic programming of each pair's "
                                                         "calibrated boundary (per pair: worst_case_error)"}
            from lbmstats.dependence import LEVEL

            checked = [r for r in comparison.results if r.dependence is not None]
            out["dependence_check"] = {
                "tests": "per pair: Fisher's exact test of negative dependence and the exact binomial test "
                         "of discordance above 1/2; Holm over each group's 2m tests",
                "level": LEVEL, "groups_checked": len(checked),
                "groups_contradicting_independent_null": len(comparison.flagged_groups)}
        else:
            out["success"] = {"test": test, "null": BATCH_NULLS.get(test, test)}
    if "task_completion" in metrics:
        out["task_completion"] = {"test": "welch", "null": BATCH_NULLS["welch"]}
    level = s.get("interval_level", 0.95)
    priors = {}
    if "success" in metrics:
        priors["success"] = "Beta posterior of the success rate, uniform Beta(1, 1) prior"
    if "task_completion" in metrics:
        priors["task_completion"] = _tc_prior_text(s.get("tc_prior"))
    out["intervals"] = {"kind": "equal-tailed posterior credible interval (Bayesian; not a confidence "
                                "interval)", "level": level, "posterior": priors}
    out["letters"] = LETTERS
    return out


def assumption_lines(comparison: Comparison, short: bool = False) -> list[str]:
    """The statement as text lines (terminal header; `short` for plot subtitles).

    Parameters
    ----------
    comparison : Comparison
        The result whose assumptions (:func:`assumptions`) are written out.
    short : bool, default False
        Leave out the largest worst-case error and the dependence-check line, and state the family
        briefly (for plot subtitles).

    Returns
    -------
    list of str
        One line each: the success test and its null (and Lai's mode), the task-completion null,
        the family-wise alpha and correction, the intervals, the letters and (unless `short`, Lai
        only) the dependence check's result.
    """
    a = assumptions(comparison)
    lines = []
    fam = f"family-wise alpha {a['family_alpha']:g} per family = {a['family']}"
    corr = a["correction_meaning"]
    succ = a.get("success")
    if succ is not None and succ["test"] == "lai":
        lines.append(f"success: Lai sequential paired test; null ({succ['null']}): {succ['null_meaning']}")
        err = succ["worst_case_error_max"]
        lines.append(f"mode {succ['mode_meaning']}"
                     + (f"; exact worst-case error of each pair is printed with it (largest {err:.4g})"
                        if err is not None and not short else ""))
    elif succ is not None:
        lines.append(f"success: null: {succ['null']}")
    if "task_completion" in a:
        lines.append(f"task completion: null: {a['task_completion']['null']}")
    lines.append(f"{fam}; {corr}" if not short else
                 f"family-wise alpha {a['family_alpha']:g} over the pairs of each group; {corr}")
    iv = a["intervals"]
    lines.append(f"intervals: {iv['level']:.0%} {iv['kind']}: " + "; ".join(iv["posterior"].values()))
    lines.append(f"letters: {a['letters']}")
    dep = a.get("dependence_check")
    if dep is not None and not short:
        lines.append(f"dependence check ({dep['tests']}, level {dep['level']:g}): "
                     f"{dep['groups_contradicting_independent_null']} of {dep['groups_checked']} groups "
                     "contradict the independent null"
                     + ("" if not dep["groups_contradicting_independent_null"] or succ is None
                        or succ["null"] != "independent"
                        else " (see the warnings below; remedy: --null discordant)"))
    return lines


def _clean(v: Any) -> Any:
    """JSON-friendly scalars (numpy -> python; NaN -> None)."""
    if isinstance(v, (np.floating, float)):
        f = float(v)
        return None if np.isnan(f) else f
    if isinstance(v, np.integer):
        return int(v)
    if isinstance(v, np.bool_):
        return bool(v)
    return v
