"""`compare --against letters.csv` and `compare --summary`: our letters next to published ones.

The reference is any table with a policy column (``policy`` or ``method``), a ``letters`` column
and group columns named like the comparison's (``task`` and any of the outer grouping columns,
e.g. domain, condition, data_fraction); ``lbmstats import dryad --letters`` writes one. Rows
flagged ``is_aggregate`` (and not ``pooled_only``), or with task ``*``, are the reference for the
aggregate that `compare` recomputes. An optional ``metric`` column says which metric the letters
belong to.

A group *matches* when every policy has the same letters; letters that differ only in their names
but separate the same pairs are reported as "same grouping". For every group the line shows both
letter sets and the counts the letters rest on (successes/n, or mean task completion and n), and
for every pair separated by one side only, our test's verdict.
"""

from __future__ import annotations

import os
from itertools import combinations
from pathlib import Path

import numpy as np
import numpy.typing as npt
import pandas as pd

from lbmstats.errors import RolloutTableError, UserError
from lbmstats.results import AGGREGATE_TASK, Comparison, GroupResult
from lbmstats.vocabulary import A_BETTER, UNDECIDED

__all__ = ["Check", "against_text", "check", "read_letters", "summary_text"]


def read_letters(path: str | os.PathLike[str]) -> pd.DataFrame:
    """A reference letters table, normalised to columns policy, letters, task and group columns.

    Parameters
    ----------
    path : str or os.PathLike
        A CSV file with columns ``task``, ``policy`` (or ``method``) and ``letters``, optionally
        group columns, ``metric``, ``is_aggregate`` and ``pooled_only``.

    Returns
    -------
    pandas.DataFrame
        The table with ``method`` renamed to ``policy`` (when there is no ``policy`` column),
        letters stripped, task set to ``*`` on rows flagged ``is_aggregate`` and not
        ``pooled_only``, and ``attrs["source"]`` set to `path`.

    Raises
    ------
    RolloutTableError
        The file does not exist or cannot be parsed, a required column is missing, it has no rows,
        a required value is empty, or a letters value is not a string of a-z (row and line named).
    """
    source = str(path)
    p = Path(path)
    if not p.is_file():
        raise RolloutTableError(source, "no such file")
    try:
        ref = pd.read_csv(p, dtype={"letters": str, "task": str, "policy": str, "method": str})
    except (ValueError, OSError, pd.errors.ParserError, UnicodeDecodeError) as e:
        first = str(e).strip().splitlines()[0] if str(e).strip() else type(e).__name__
        raise RolloutTableError(source, f"cannot read: {first}") from None
    if "policy" not in ref.columns and "method" in ref.columns:
        ref = ref.rename(columns={"method": "policy"})
    for col in ("policy", "letters", "task"):
        if col not in ref.columns:
            raise RolloutTableError(source, f"missing column (a letters table needs task, policy or method, "
                                    f"and letters; have: {', '.join(ref.columns)})", column=col)
    if len(ref) == 0:
        raise RolloutTableError(source, "no rows")
    for col in ("policy", "letters", "task"):
        bad = ref[col].isna() | (ref[col].astype(str).str.strip() == "")
        if bad.any():
            i = int(np.flatnonzero(bad.to_numpy())[0])
            raise RolloutTableError(source, "empty value", row=i + 1, column=col, line=i + 2)
    ref["letters"] = ref["letters"].astype(str).str.strip()
    bad = ~ref["letters"].str.fullmatch(r"[a-z]+")
    if bad.any():
        i = int(np.flatnonzero(bad.to_numpy())[0])
        raise RolloutTableError(source, f"'{ref['letters'].iloc[i]}' is not a letter string (a-z)",
                                row=i + 1, column="letters", line=i + 2)
    if "is_aggregate" in ref.columns:
        agg = ref["is_aggregate"].astype(str).str.lower().isin(["true", "1"])
        if "pooled_only" in ref.columns:
            agg &= ~ref["pooled_only"].astype(str).str.lower().isin(["true", "1"])
        ref.loc[agg.to_numpy(), "task"] = AGGREGATE_TASK
    ref.attrs["source"] = source
    return ref


class Check:
    """The comparison of one group: ours vs published letters, and why they differ.

    Parameters
    ----------
    result : GroupResult
        Our result for the group.
    published : dict of str to str
        The reference letters per policy.

    Attributes
    ----------
    exact : bool
        Every policy has the same letters.
    same_grouping : bool
        The same policies, and every pair shares a letter in ours iff it does in the reference
        (the letters may be named differently).
    disputed : list of (str, str)
        Pairs separated (no shared letter) by one side only.
    policies_differ : bool
        The two sides name different sets of policies.
    """

    def __init__(self, result: GroupResult, published: dict[str, str]):
        self.result, self.published = result, published
        self.ours = result.letters
        self.exact = self.ours == published
        same_policies = set(self.ours) == set(published)
        self.policies_differ = not same_policies
        self.disputed = [] if not same_policies else [
            (a, b) for a, b in combinations(list(published), 2)
            if _shares(published, a, b) != _shares(self.ours, a, b)]
        self.same_grouping = same_policies and not self.disputed

    @property
    def verdict(self) -> str:
        if self.exact:
            return "match"
        return "same grouping" if self.same_grouping else "MISMATCH"


def _shares(letters: dict[str, str], a: str, b: str) -> bool:
    return bool(set(letters[a]) & set(letters[b]))


def _matches(col: pd.Series, value: object) -> npt.NDArray[np.bool_]:
    if isinstance(value, (int, float, np.integer, np.floating)) and not isinstance(value, (bool, np.bool_)):
        num: npt.NDArray[np.float64] = pd.to_numeric(col, errors="coerce").to_numpy(dtype=np.float64)
        return np.isclose(num, float(value), rtol=0, atol=1e-9)
    return (col.astype(str) == str(value)).to_numpy(dtype=bool)


def check(comparison: Comparison, ref: pd.DataFrame) -> tuple[list[Check], list[GroupResult]]:
    """Pair every result group with its published letters: (checks, groups without a reference).

    A reference row belongs to a result when its ``metric`` (if the column exists) and every group
    column the reference has equal the result's (numbers compared to within 1e-9).

    Parameters
    ----------
    comparison : Comparison
        Our results.
    ref : pandas.DataFrame
        A letters table from :func:`read_letters`.

    Returns
    -------
    checks : list of Check
        One per result group that has reference rows.
    missing : list of GroupResult
        The result groups without any reference row.

    Raises
    ------
    UserError
        The reference has no ``metric`` column while the comparison has several metrics, or a
        group has several reference rows for one policy (the reference has group columns the
        comparison does not use).
    """
    source = ref.attrs.get("source", "<letters>")
    metrics = {r.metric for r in comparison.results}
    if "metric" not in ref.columns and len(metrics) > 1:
        raise UserError(f"{source}: no metric column, and the comparison has {', '.join(sorted(metrics))}: "
                        "run compare with --metric success or --metric task_completion")
    checks, missing = [], []
    for r in comparison.results:
        sel = np.ones(len(ref), dtype=bool)
        if "metric" in ref.columns:
            sel &= (ref["metric"].astype(str) == r.metric).to_numpy()
        for k, v in r.group.items():
            if k in ref.columns:
                sel &= _matches(ref[k], v)
        rows = ref[sel]
        if rows.empty:
            missing.append(r)
            continue
        if rows["policy"].duplicated().any():
            extra = [c for c in ref.columns if c not in r.group and c not in ("policy", "letters")]
            raise UserError(f"{source}: several letter rows for policy '{rows['policy'][rows['policy'].duplicated()].iloc[0]}' "
                            f"in group {_label(r)}: the table has group columns the comparison does not "
                            f"use ({', '.join(extra[:4])}); add them with --by")
        checks.append(Check(r, dict(zip(rows["policy"].astype(str), rows["letters"]))))
    return checks, missing


def _label(r: GroupResult) -> str:
    parts = [("aggregate" if (k == "task" and v == AGGREGATE_TASK) else _fmt(v)) for k, v in r.group.items()]
    return " / ".join(parts)


def _fmt(v: object) -> str:
    if isinstance(v, (float, np.floating)):
        return f"{float(v):g}"
    return str(v)


def _counts(r: GroupResult) -> str:
    if r.metric == "success":
        return ", ".join(f"{p.policy} {p.successes}/{p.n}" for p in r.policies)
    return ", ".join(f"{p.policy} TC {p.mean:.3f} (n={p.n})" for p in r.policies)


def _pair_verdict(r: GroupResult, a: str, b: str) -> str:
    for p in r.pairs:
        if {p.a, p.b} == {a, b}:
            if p.decision == UNDECIDED:
                how = (f"undecided after {p.n_pairs} pairs" if p.test == "lai"
                       else f"undecided, p={p.p_value:.3g}" if p.p_value is not None else "undecided")
            else:
                winner, loser = (p.a, p.b) if p.decision == A_BETTER else (p.b, p.a)
                how = f"{winner} > {loser}" + (f" at pair {p.stopped_at}/{p.n_pairs}" if p.stopped_at
                                                else f", p={p.p_value:.3g}" if p.p_value is not None else "")
            return f"{p.test} at alpha={p.alpha:.3g}: {how}"
    return "no test"


def _letters(letters: dict[str, str], order: list[str]) -> str:
    return " ".join(f"{p}={letters.get(p, '-')}" for p in order)


def against_text(comparison: Comparison, ref: pd.DataFrame, summary: bool = False) -> str:
    """Per group: verdict, both letter sets and the deciding counts; then the total.

    Parameters
    ----------
    comparison : Comparison
        Our results.
    ref : pandas.DataFrame
        A letters table from :func:`read_letters`.
    summary : bool, default False
        One line per group (verdict and both letter sets) instead of the detailed block with the
        counts and, for each disputed pair, our test's verdict at its per-pair level.

    Returns
    -------
    str
        The report, newline-terminated; its last line counts the groups that match, separate the
        same pairs under other letter names, mismatch, or have no published letters.

    Raises
    ------
    UserError
        As :func:`check`.
    """
    checks, missing = check(comparison, ref)
    multi = len({r.metric for r in comparison.results}) > 1
    lines = []
    for c in checks:
        r = c.result
        order = list(c.published) + [p for p in c.ours if p not in c.published]
        tag = f"[{r.metric}] " if multi else ""
        if summary:
            lines.append(f"{c.verdict:<13} {tag}{_label(r)}: {_letters(c.ours, order)} | published "
                         f"{_letters(c.published, order)}")
            continue
        lines.append(f"{c.verdict:<13} {tag}{_label(r)}")
        lines.append(f"    ours      {_letters(c.ours, order)}")
        lines.append(f"    published {_letters(c.published, order)}")
        lines.append(f"    counts    {_counts(r)}")
        if c.policies_differ:
            lines.append(f"    policies differ: ours {sorted(c.ours)}, published {sorted(c.published)}")
        for a, b in c.disputed:
            side = "published separates, ours does not" if _shares(c.ours, a, b) else \
                "ours separates, published does not"
            lines.append(f"    {a} vs {b}: {side} ({_pair_verdict(r, a, b)})")
    n = len(checks)
    exact = sum(c.exact for c in checks)
    same = sum(c.same_grouping and not c.exact for c in checks)
    total = f"total: {exact} of {n} groups match ({100.0 * exact / n:.1f} %)" if n else "total: 0 groups checked"
    if same:
        total += f", {same} more separate the same pairs under other letter names"
    total += f"; {n - exact - same} mismatch"
    if missing:
        total += f"; {len(missing)} group(s) without published letters"
    lines.append(total)
    return "\n".join(lines) + "\n"


def summary_text(comparison: Comparison) -> str:
    """One line per group: ``group / task: A=a B=ab C=b``.

    Parameters
    ----------
    comparison : Comparison
        The results whose letters are listed (prefixed by ``[metric]`` when there are several
        metrics).

    Returns
    -------
    str
        The lines, newline-terminated.
    """
    multi = len({r.metric for r in comparison.results}) > 1
    lines = []
    for r in comparison.results:
        tag = f"[{r.metric}] " if multi else ""
        lines.append(f"{tag}{_label(r)}: " + " ".join(f"{p.policy}={p.letters}" for p in r.policies))
    return "\n".join(lines) + "\n"
