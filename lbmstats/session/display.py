"""Blind views of a session: rich tables for the terminal and a JSON-able dict for scripts.

Everything here is a function of the plan (without the code -> policy mapping, which the Plan
object does not even carry) and of the recorded outcomes, listed by code in sorted order, so
nothing printed before `unblind` can tell which code is which policy.
"""

from __future__ import annotations

from typing import TYPE_CHECKING, Any

from lbmstats.session.model import Plan
from lbmstats.session.state import PairState, SessionState, success_columns

if TYPE_CHECKING:  # rich is imported where a table is drawn (`record` prints one only after a bundle)
    from rich.console import Console
    from rich.table import Table

    from lbmstats.dependence import GroupDependence, PairDependence
    from lbmstats.vocabulary import Correction, Null

LEVEL = 0.95  # credible level of the per-code posterior intervals shown
# How far from a printed rounding boundary (or the dependence check's level) the tables trust the
# pure-Python numbers of lbmstats.exact_tails, which agree with scipy's to ~1e-12; nearer, they
# recompute with scipy, so that what a table prints is exactly what scipy's numbers give.
_MARGIN = 1e-9


def _posterior(successes: int, n: int, digits: int | None = None) -> tuple[float, tuple[float, float]]:
    """Posterior mean and equal-tailed LEVEL interval of one code's success rate (uniform prior).

    digits: a table prints the values with this many decimals; its quantiles then come from
    lbmstats.exact_tails (importing scipy would cost each `status` call most of its start-up),
    unless one lies within _MARGIN of a rounding boundary. The JSON view (digits None) is scipy's.
    The table's path does not import lbmstats.posteriors (numpy): it writes out BetaPosterior's
    uniform-prior posterior Beta(s + 1, n - s + 1) and its mean, which a test pins equal to it.
    """
    if digits is not None:
        from lbmstats.exact_tails import beta_ppf

        a, b = successes + 1, n - successes + 1  # BetaPosterior(successes, n): uniform Beta(1, 1) prior
        scale = 10.0 ** digits
        qs = ((1.0 - LEVEL) / 2.0, (1.0 + LEVEL) / 2.0)  # as BetaPosterior.interval
        lo, hi = (beta_ppf(a, b, q) for q in qs)
        if all(abs((v * scale) % 1.0 - 0.5) > _MARGIN * scale for v in (lo, hi)):
            return float(a) / float(a + b), (lo, hi)
    from lbmstats.posteriors import BetaPosterior

    post = BetaPosterior(successes, n)
    lo, hi = post.interval(LEVEL)
    return float(post.mean), (float(lo), float(hi))


def pair_status(p: PairState) -> str:
    """A pair's decision as the operator sees it ("A2 > K7 (decided at bundle 12)" or "undecided").

    Parameters
    ----------
    p : PairState
        One pair's test state.

    Returns
    -------
    str
        The status text.
    """
    if p.decided:
        return f"{p.winner} > {p.loser} (decided at bundle {p.outcome.stopped_at})"
    return "undecided"


def to_stop(p: PairState) -> str:
    """How far from the boundary: discordant wins in a row each side still needs.

    Parameters
    ----------
    p : PairState
        One pair's test state.

    Returns
    -------
    str
        "-" for a decided pair, else each side's need or "out of reach" within the budget.
    """
    if p.decided:
        return "-"
    if p.need_a is None and p.need_b is None:
        return "out of reach in the budget"
    part = []
    for code, need in ((p.a, p.need_a), (p.b, p.need_b)):
        part.append(f"{code} needs {need}" if need is not None else f"{code}: out of reach")
    return ", ".join(part)


def assumptions(plan: Plan) -> dict[str, Any]:
    """What a session's decisions assume (the same statement as `compare`'s, docs/compare.md).

    Read from the plan: its null (the sessions' Lai tests use the default independent null unless
    the plan records another), mode, correction and the exact worst-case error of its frozen boundary.

    Parameters
    ----------
    plan : Plan
        The session's plan.

    Returns
    -------
    dict
        null, mode, family, family_alpha, correction (each with its meaning), the exact worst-case
        false-decision probability per pair (and per side: half each, the boundary is symmetric),
        the intervals (95% equal-tailed Beta posterior credible intervals, uniform prior), letters
        and the dependence check.
    """
    from lbmstats.dependence import LEVEL as DEP_LEVEL
    from lbmstats.meanings import CORRECTION_MEANINGS, LETTERS, MODES, NULLS

    null: Null = getattr(plan, "null", "independent")
    correction: Correction = getattr(plan, "correction", "bonferroni")
    return {
        "null": null, "null_meaning": NULLS.get(null, null),
        "mode": plan.mode, "mode_meaning": MODES.get(plan.mode, plan.mode),
        "family": f"the {len(plan.pairs)} pairs of the session's {plan.k} blind codes",
        "family_alpha": plan.alpha, "correction": correction,
        "correction_meaning": CORRECTION_MEANINGS.get(correction, correction),
        "worst_case_error": plan.type_one_error,
        # the boundary is symmetric, so each side carries exactly half of the error
        "worst_case_error_per_side": [plan.type_one_error / 2, plan.type_one_error / 2],
        "intervals": {"kind": "equal-tailed posterior credible interval (Bayesian; not a confidence interval)",
                      "level": LEVEL, "posterior": "Beta posterior of the success rate, uniform "
                                                             "Beta(1, 1) prior"},
        "letters": LETTERS,
        "dependence_check": {"tests": "per pair of codes: Fisher's exact test of negative dependence and the "
                                      "exact binomial test of discordance above 1/2, on the counted bundles; "
                                      "Holm over the session's 2m tests", "level": DEP_LEVEL},
    }


def plan_lines(plan: Plan) -> list[str]:
    """The plan as the operator sees it: budget, levels, null, mode, intervals, earliest decision, rubric.

    Parameters
    ----------
    plan : Plan
        The session's plan.

    Returns
    -------
    list of str
        Printable lines (names shown literally, no terminal escapes).
    """
    earliest = next((n for n, k in enumerate(plan.boundary, start=1) if k > 0), None)
    a = assumptions(plan)
    lines = [f"task {plan.task}: {plan.k} policies ({', '.join(plan.policies)}), blind codes "
             f"{', '.join(plan.codes)}",
             f"budget {plan.n_max} bundles of {plan.k} rollouts; alpha {plan.alpha:g} family-wise over "
             f"{a['family']}, "
             + (f"{plan.alpha_pair:.4g} per pair (Bonferroni over {len(plan.pairs)} pairs, Lai {plan.mode})"
                if plan.correction == "bonferroni" else
                f"{plan.alpha_pair:.4g} per pair at the start ({plan.correction}: a decided pair's level passes "
                f"to the undecided ones, up to {plan.alpha:g}; Lai {plan.mode})"),
             f"correction: {a['correction_meaning']}",
             f"null ({a['null']}): {a['null_meaning']}",
             f"mode {a['mode_meaning']}",
             f"exact worst-case false-decision probability per pair {plan.type_one_error:.4g} "
             f"({plan.type_one_error / 2:.4g} per side) at the starting level",
             f"intervals: {LEVEL:.0%} {a['intervals']['kind']}, {a['intervals']['posterior']}",
             f"letters: {a['letters']}"]
    if earliest is None:
        lines.append("note: with this budget and alpha no pair can ever be decided (increase --bundles)")
    else:
        lines.append(f"earliest possible decision: {plan.boundary[earliest - 1]} of {earliest} "
                     "discordant pairs for one side")
    if plan.milestones:
        lines.append(f"rubric: {len(plan.milestones)} milestones ({', '.join(plan.milestones)})")
    from lbmstats.entry import printable

    return [printable(line) for line in lines]  # names are shown literally (no terminal escapes)


def pairs_table(state: SessionState) -> Table:
    """The table of every pair: status, discordant count, wins, current boundary k*(n), distance to stop.

    Parameters
    ----------
    state : SessionState
        The session's state (blind: codes only).

    Returns
    -------
    rich.table.Table
        The table.
    """
    from rich.table import Table

    t = Table(title=f"pairs after {state.counted} complete bundle(s)", title_justify="left")
    for col in ("pair", "status", "discordant", "wins", "boundary", "to stop"):
        t.add_column(col)
    for p in state.pairs:
        o = p.outcome
        t.add_row(f"{p.a} vs {p.b}", pair_status(p), str(o.n_discordant),
                  f"{p.a} {o.wins_a} : {o.wins_b} {p.b}", str(p.boundary_now) if p.boundary_now else "-",
                  to_stop(p))
    return t


def codes_table(state: SessionState, letters: dict[str, str] | None = None) -> Table:
    """The table of every blind code over the counted bundles: rollouts, successes, Beta posterior
    mean and 95% equal-tailed credible interval (uniform Beta(1, 1) prior), task completion.

    Parameters
    ----------
    state : SessionState
        The session's state (blind: codes only).
    letters : dict of str to str or None
        Compact letter display per code, shown once the session is stopped.

    Returns
    -------
    rich.table.Table
        The table.
    """
    from rich.table import Table

    t = Table(title=f"blind codes (Beta posterior, {LEVEL:.0%} interval)", title_justify="left")
    cols = ["code", "rollouts", "successes", "posterior mean", "interval"]
    if state.plan.milestones:
        cols.append("task completion")
    if letters is not None:
        cols.append("letters")
    for col in cols:
        t.add_column(col)
    for s in state.summaries:
        mean, (lo, hi) = _posterior(s.successes, s.n, digits=3)
        row = [s.code, str(s.n), str(s.successes), f"{mean:.3f}", f"[{lo:.3f}, {hi:.3f}]"]
        if state.plan.milestones:
            row.append("-" if s.task_completion is None else f"{s.task_completion:.3f}")
        if letters is not None:
            row.append(letters[s.code])
        t.add_row(*row)
    return t


def stop_lines(state: SessionState) -> list[str]:
    """The announcement once the session is finished (still blind).

    Parameters
    ----------
    state : SessionState
        The session's state (blind: codes only).

    Returns
    -------
    list of str
        STOP (every pair decided, with the letters) or END (budget spent, the undecided pairs);
        empty while the session runs.
    """
    if state.stopped:
        letters = state.letters()
        order = sorted(state.plan.codes, key=lambda c: (letters[c], c))
        return [f"STOP: all {len(state.pairs)} pairs decided after bundle {state.stop_bundle}.",
                "letters (codes sharing a letter are not shown different): "
                + ", ".join(f"{c} {letters[c]}" for c in order),
                "Run `lbmstats unblind` to reveal which code is which policy."]
    if state.budget_spent:
        undecided = [f"{p.a} vs {p.b}" for p in state.pairs if not p.decided]
        return [f"END: budget of {state.plan.n_max} bundles spent; undecided: {', '.join(undecided)}.",
                "Run `lbmstats unblind` to reveal which code is which policy."]
    return []


def dependence(state: SessionState, exact: bool = False) -> tuple[dict[tuple[str, str], PairDependence],
                                                                   GroupDependence]:
    """The dependence diagnostic (lbmstats.dependence) of every pair of codes on the counted bundles.

    Per pair, Fisher's exact test of negative dependence and the exact binomial test of discordance
    above 1/2 (the checks of the independent null), Holm over the session's tests.

    Parameters
    ----------
    state : SessionState
        The session's state (blind: codes only).
    exact : bool, default False
        Take the p-values from lbmstats.exact_tails (``pair_dependences(exact=True)``; no scipy
        import) instead of scipy.stats.

    Returns
    -------
    checks : dict of (str, str) to PairDependence
        Per pair of codes.
    group : GroupDependence
        The session-wide verdict.
    """
    from lbmstats.dependence import group_dependence, pair_dependences

    columns = success_columns(state.plan.codes, state.done, state.counted)
    keys = [(p.a, p.b) for p in state.pairs]
    checks = dict(zip(keys, pair_dependences([(columns[a], columns[b]) for a, b in keys], exact=exact)))
    return checks, group_dependence(checks, decided={(p.a, p.b) for p in state.pairs if p.decided})


def dependence_line(state: SessionState) -> str:
    """One line on the dependence check: whether any pair contradicts the session's null, and what to do.

    Parameters
    ----------
    state : SessionState
        The session's state (blind: codes only).

    Returns
    -------
    str
        The line.
    """
    # the line gives the verdict and counts, no p-value: exact_tails' p-values decide it, or scipy's
    # where a Holm-adjusted p-value lies within _MARGIN of the level
    checks, group = dependence(state, exact=True)
    if any(abs(p - group.level) <= _MARGIN * group.level for ps in group.p_adjusted.values() for p in ps):
        checks, group = dependence(state)
    msg = group.message()
    if msg is None:
        return (f"dependence check: no pair contradicts the {assumptions(state.plan)['null']} null "
                f"(exact tests, Holm at {group.level:g} over the session's pairs)")
    if assumptions(state.plan)["null"] != "independent":
        return msg.split(": use ")[0].replace("warning: ", "note: ") + "; this session's null holds under any dependence"
    return msg.replace(": use --null discordant, which", ": analyse the export with `lbmstats compare --null discordant`, which")


def render_status(state: SessionState, console: Console, unblinded: bool = False) -> None:
    """Print `lbmstats status`: plan lines, progress, dependence check, pairs and codes tables, stop lines.

    Parameters
    ----------
    state : SessionState
        The session's state (blind: codes only).
    console : rich.console.Console
        Where to print.
    unblinded : bool
        Note that the session has been unblinded.
    """
    for line in plan_lines(state.plan):
        console.print(line, markup=False, highlight=False)
    console.print(progress_line(state), markup=False, highlight=False)
    if unblinded:
        console.print("note: this session has been unblinded", markup=False, highlight=False)
    if state.counted:
        console.print(dependence_line(state), markup=False, highlight=False, soft_wrap=True)
    console.print(pairs_table(state))
    console.print(codes_table(state, state.letters() if state.stopped else None))
    for line in stop_lines(state):
        console.print(line, markup=False, highlight=False)


def progress_line(state: SessionState) -> str:
    """One line of progress: complete bundles, outcomes, failed rollouts, the next slot.

    Parameters
    ----------
    state : SessionState
        The session's state (blind: codes only).

    Returns
    -------
    str
        The line (with the undecidable note when no pair can still be decided).
    """
    plan = state.plan
    failed = sum(1 for e in state.active if e.status != "ok")
    text = f"complete bundles: {state.counted} of {plan.n_max}; outcomes recorded: {len(state.done)}"
    if failed:
        text += f"; rollouts marked invalid/infra failure: {failed}"
    nxt = state.next_slot()
    if nxt is not None and not state.finished:
        text += (f"; next: bundle {nxt.bundle} (initial condition {plan.initial_conditions[nxt.bundle - 1]}),"
                 f" rollout {nxt.position} of {plan.k}, code {nxt.code}")
    if state.undecidable:
        text += "; " + undecidable_line(state)
    return text


def undecidable_line(state: SessionState) -> str:
    """What an operator needs when no undecided pair can be decided any more (docs/operator-guide.md).

    Parameters
    ----------
    state : SessionState
        The session's state (blind: codes only).

    Returns
    -------
    str
        The note: the remaining bundles would only narrow the intervals, not change any decision.
    """
    left = state.plan.n_max - state.counted
    return (f"no undecided pair can still be decided within the budget: the evaluation may stop now "
            f"(`lbmstats unblind --force`); the {left} remaining bundle(s) would only narrow the success-rate "
            "intervals, they cannot change any decision or letter")


def status_dict(state: SessionState, unblinded: bool = False) -> dict[str, Any]:
    """The stable JSON view of `lbmstats status --format json` (docs/session-format.md).

    Parameters
    ----------
    state : SessionState
        The session's state (blind: codes only).
    unblinded : bool
        Whether the session has been unblinded (recorded in the view).

    Returns
    -------
    dict
        Plan values, progress, per-code posterior mean and 95% credible interval, per-pair decisions,
        the dependence check and the assumptions.
    """
    plan = state.plan
    nxt = state.next_slot()
    letters = state.letters() if state.stopped else None
    codes = []
    for s in state.summaries:
        mean, (lo, hi) = _posterior(s.successes, s.n)
        d: dict[str, Any] = {"code": s.code, "n": s.n, "successes": s.successes,
                             "posterior_mean": mean, "interval": [lo, hi]}
        if plan.milestones:
            d["task_completion"] = s.task_completion
        if letters is not None:
            d["letters"] = letters[s.code]
        codes.append(d)
    checks, group = dependence(state)
    return {
        "task": plan.task, "policies": list(plan.policies), "codes": list(plan.codes),
        "n_max": plan.n_max, "alpha": plan.alpha, "alpha_pair": plan.alpha_pair, "mode": plan.mode,
        "correction": plan.correction,
        "milestones": list(plan.milestones), "interval_level": LEVEL,
        "bundles_complete": state.counted, "outcomes_recorded": len(state.done),
        "invalid_rollouts": sum(1 for e in state.active if e.status != "ok"),
        "next": None if (nxt is None or state.finished) else {
            "bundle": nxt.bundle, "position": nxt.position, "code": nxt.code,
            "initial_condition": plan.initial_conditions[nxt.bundle - 1]},
        "stopped": state.stopped, "stop_bundle": state.stop_bundle, "budget_spent": state.budget_spent,
        "finished": state.finished, "undecidable": state.undecidable, "unblinded": unblinded,
        "pairs": [{"a": p.a, "b": p.b, "decision": p.outcome.decision, "winner": p.winner,
                   "stopped_at": p.outcome.stopped_at, "n_pairs": p.outcome.n_pairs,
                   "n_discordant": p.outcome.n_discordant, "wins_a": p.outcome.wins_a,
                   "wins_b": p.outcome.wins_b, "boundary_now": p.boundary_now,
                   "need_a": p.need_a, "need_b": p.need_b, "alpha": p.alpha,
                   "dependence": checks[(p.a, p.b)].to_dict()} for p in state.pairs],
        "code_summaries": codes,
        "assumptions": assumptions(plan),
        "dependence": group.to_dict(),
    }
