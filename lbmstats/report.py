"""Render a Comparison as a rich table, JSON or CSV text."""

from __future__ import annotations

import io
import json

import pandas as pd
from rich.console import Console
from rich.table import Table

from lbmstats.entry import markup_safe, printable
from lbmstats.results import Comparison, GroupResult, PairResult, assumption_lines, assumptions
from lbmstats.vocabulary import A_BETTER, B_BETTER, UNDECIDED


def to_json(comparison: Comparison) -> str:
    """The comparison as the JSON document of ``--format json`` (docs/json.md).

    Parameters
    ----------
    comparison : Comparison
        The result of `lbmstats.compare.compare`.

    Returns
    -------
    str
        Indented JSON with a final newline (NaN refused).
    """
    return json.dumps(comparison.to_dict(), indent=2, allow_nan=False) + "\n"


def to_frame(comparison: Comparison) -> pd.DataFrame:
    """One row per (metric, group, policy): the flat view behind --format csv.

    Besides the numbers, every row carries what they assume (docs/compare.md): the test, its null
    and mode, the family-wise alpha and correction, the largest exact worst-case error of the
    policy's pairs (Lai), the interval kind and prior, what a shared letter means, and whether
    the group's data contradict the independent Lai null.

    Parameters
    ----------
    comparison : Comparison
        The result of `lbmstats.compare.compare`.

    Returns
    -------
    pandas.DataFrame
        n, successes, posterior mean, equal-tailed credible interval, letters and the assumptions.
    """
    a = assumptions(comparison)
    iv = a["intervals"]
    rows = []
    for r in comparison.results:
        stated = a.get(r.metric, {})
        flagged = None if r.dependence is None else bool(r.dependence.contradicts_null)
        for p in r.policies:
            errs = [q.worst_case_error for q in r.pairs
                    if q.worst_case_error is not None and p.policy in (q.a, q.b)]
            rows.append({"metric": r.metric, **r.group, "policy": p.policy, "n": p.n,
                         "successes": p.successes, "mean": p.mean, "interval_lo": p.interval[0],
                         "interval_hi": p.interval[1], "letters": p.letters, "excluded": p.excluded,
                         "test": stated.get("test"), "null": stated.get("null"), "mode": stated.get("mode"),
                         "family_alpha": comparison.alpha, "family": "pairs of this group",
                         "correction": a["correction"], "pair_error_max": max(errs) if errs else None,
                         "interval": f"{iv['level']:g} equal-tailed posterior credible",
                         "prior": iv["posterior"].get(r.metric),
                         "letters_meaning": "shared letter = not shown different (not equivalent)",
                         "dependence_contradicts_null": flagged})
    return pd.DataFrame(rows)


def to_csv(comparison: Comparison) -> str:
    """The flat view (`to_frame`) as CSV; text cells a spreadsheet would run as a formula are guarded
    (lbmstats.safecsv: a leading apostrophe), numbers are written as numbers.

    Parameters
    ----------
    comparison : Comparison
        The result of `lbmstats.compare.compare`.

    Returns
    -------
    str
        The CSV text.
    """
    from lbmstats.safecsv import guard_frame

    buf = io.StringIO()
    guard_frame(to_frame(comparison)).to_csv(buf, index=False)
    return buf.getvalue()


def _title(r: GroupResult) -> str:
    g = ", ".join(f"{k}={'aggregate' if (k == 'task' and v == '*') else v}" for k, v in r.group.items())
    return markup_safe(f"{r.metric.replace('_', ' ')} · {g}")  # names are data, never markup


def _pair_line(p: PairResult) -> str:
    verdict = {A_BETTER: f"{p.a} > {p.b}", B_BETTER: f"{p.b} > {p.a}", UNDECIDED: f"{p.a} ~ {p.b}"}[p.decision]
    extra = []
    if p.test == "lai":
        extra.append(f"stopped at pair {p.stopped_at}/{p.n_pairs}" if p.decision != UNDECIDED
                     else f"undecided after {p.n_pairs} pairs")
    if p.p_value is not None:
        extra.append(f"p={p.p_value:.3g}")
    if p.worst_case_error is not None:
        extra.append(f"exact worst-case error {p.worst_case_error:.4g}")
    if p.dependence is not None:
        d = p.dependence
        extra.append(f"discordant {d.discordant}/{d.n}, {d.expected_discordant:.1f} if independent")
    if p.unpaired:
        extra.append(f"{p.unpaired} unpaired left out")
    return f"{verdict}  ({p.test}, α={p.alpha:.3g}; {', '.join(extra)})"


def to_table_text(comparison: Comparison, width: int | None = None, color: bool = False) -> str:
    """The human view: a table per group, with intervals, letters and the pairwise verdicts.

    Parameters
    ----------
    comparison : Comparison
        The result of `lbmstats.compare.compare`.
    width : int or None
        Console width in characters (default 110).
    color : bool
        Keep terminal colours.

    Returns
    -------
    str
        The rendered text.
    """
    console = Console(record=True, width=width or 110, file=io.StringIO(), color_system=None if not color else "auto")
    render(comparison, console)
    return console.export_text()


def render(comparison: Comparison, console: Console) -> None:
    """Print the human view: the assumptions, then per group a table of posterior means, credible
    intervals and letters, and one line per pair with its test's verdict.

    Parameters
    ----------
    comparison : Comparison
        The result of `lbmstats.compare.compare`.
    console : rich.console.Console
        Where to print (policy names printed literally).
    """
    level = comparison.settings.get("interval_level", 0.95)
    console.print("What these results assume:", highlight=False, markup=False)
    for line in assumption_lines(comparison):
        console.print("  " + line, highlight=False, markup=False)
    console.print()
    null = comparison.settings.get("null", "independent")
    for r in comparison.results:
        t = Table(title=_title(r), title_justify="left", show_edge=False, pad_edge=False)
        t.add_column("policy")
        t.add_column("n", justify="right")
        if r.metric == "success":
            t.add_column("successes", justify="right")
            t.add_column("rate", justify="right")
        else:
            t.add_column("mean TC", justify="right")
        t.add_column(f"{level:.0%} interval", justify="center")
        t.add_column("letters")
        if any(p.excluded for p in r.policies):
            t.add_column("excluded", justify="right")
        for p in r.policies:
            row = [markup_safe(p.policy), str(p.n)]
            if r.metric == "success":
                row += [str(p.successes), f"{p.mean:.3f}"]
            else:
                row += [f"{p.mean:.3f}"]
            row += [f"[{p.interval[0]:.3f}, {p.interval[1]:.3f}]", p.letters]
            if any(q.excluded for q in r.policies):
                row.append(str(p.excluded))
            t.add_row(*row)
        console.print(t)
        for pair in r.pairs:
            console.print("  " + printable(_pair_line(pair)), highlight=False, markup=False)
        msg = None if r.dependence is None else r.dependence.message()
        if msg is not None:
            if null != "independent":
                msg = msg.split(": use ")[0].replace("warning: ", "note: ") + (
                    f"; the {null} null used here holds under any dependence")
            console.print("  " + printable(msg), highlight=False, markup=False, soft_wrap=True)
        console.print()
