"""`lbmstats qa`: agreement of a second rater with the first on the rollouts both scored.

Reported (the paper's QA pass found 2.31% discrepant success labels and 6.25% discrepant
milestone answers):
* discrepancy rate of success labels = disagreeing rollouts / rollouts both scored, with an exact
  Clopper-Pearson interval;
* discrepancy rate of milestone answers = disagreeing answers / answers both gave (pooled over
  rollouts; its Clopper-Pearson interval treats answers as independent, which answers of the same
  rollout need not be, so read it as approximate);
* Cohen's kappa of each (chance-corrected agreement), with the large-sample standard error of
  Fleiss, Cohen & Everitt (1969) and a normal interval clipped to [-1, 1];
* the list of rollouts to correct (every rollout with any disagreement).
Only rows with status ok in both tables are compared.
"""

from __future__ import annotations

import math
import os
from dataclasses import dataclass
from typing import TYPE_CHECKING, Any, Sequence

import numpy as np
import numpy.typing as npt
import pandas as pd
from scipy import stats

from lbmstats.session.errors import SessionError
from lbmstats.vocabulary import Interval

if TYPE_CHECKING:
    from rich.console import Console

DEFAULT_KEY = ("domain", "condition", "task", "policy", "trial")


@dataclass(frozen=True)
class Kappa:
    """Cohen's kappa of two raters on binary labels; se: large-sample SE (not under the null)."""

    kappa: float | None  # None when chance agreement is 1 (both raters constant and equal)
    se: float | None
    interval: Interval | None
    observed_agreement: float
    chance_agreement: float
    n: int

    def to_dict(self) -> dict[str, Any]:
        """The kappa as a JSON-ready dict (kappa, se and interval None when undefined)."""
        return {"kappa": self.kappa, "se": self.se,
                "interval": None if self.interval is None else list(self.interval),
                "observed_agreement": self.observed_agreement, "chance_agreement": self.chance_agreement,
                "n": self.n}


def cohens_kappa(x: Sequence[bool] | npt.NDArray[np.bool_], y: Sequence[bool] | npt.NDArray[np.bool_],
                 level: float = 0.95) -> Kappa:
    """Cohen's kappa of paired binary labels x (rater 1) and y (rater 2).

    kappa = (p_o - p_e) / (1 - p_e) with p_o the observed agreement and p_e = sum_i p_i. p_.i the
    agreement expected from the raters' marginals. Var(kappa) from Fleiss, Cohen & Everitt (1969)
    (the large-sample variance, not the variance under the null kappa = 0).

    Parameters
    ----------
    x, y : sequence of bool
        The two raters' labels of the same items, in the same order.
    level : float
        Confidence level of the normal (Wald) interval kappa +- z se, clipped to [-1, 1].

    Returns
    -------
    Kappa
        kappa, se and interval (all None when p_e = 1: both raters constant and equal), p_o, p_e, n.

    Raises
    ------
    SessionError
        No labels, or different numbers of labels.
    """
    xb = np.asarray(x, dtype=bool)
    yb = np.asarray(y, dtype=bool)
    n = len(xb)
    if n == 0 or len(yb) != n:
        raise SessionError("kappa needs the same, non-zero number of labels from both raters")
    table = np.array([[np.sum(~xb & ~yb), np.sum(~xb & yb)], [np.sum(xb & ~yb), np.sum(xb & yb)]],
                     dtype=np.float64) / n
    rows, cols = table.sum(axis=1), table.sum(axis=0)
    po = float(np.trace(table))
    pe = float(rows @ cols)
    if pe >= 1.0 - 1e-15:
        return Kappa(None, None, None, po, pe, n)
    k = (po - pe) / (1 - pe)
    diag = sum(table[i, i] * (1 - (rows[i] + cols[i]) * (1 - k)) ** 2 for i in range(2))
    off = (1 - k) ** 2 * sum(table[i, j] * (cols[i] + rows[j]) ** 2
                             for i in range(2) for j in range(2) if i != j)
    var = (diag + off - (k - pe * (1 - k)) ** 2) / (n * (1 - pe) ** 2)
    se = math.sqrt(max(var, 0.0))
    z = stats.norm.ppf(0.5 + level / 2)
    return Kappa(float(k), se, Interval(max(-1.0, k - z * se), min(1.0, k + z * se)), po, pe, n)


@dataclass(frozen=True)
class Rate:
    """A discrepancy rate with its exact (Clopper-Pearson) interval."""

    discrepant: int
    n: int
    interval: Interval | None

    @property
    def rate(self) -> float | None:
        return self.discrepant / self.n if self.n else None

    def to_dict(self) -> dict[str, Any]:
        """The rate as a JSON-ready dict (discrepant, n, rate and its Clopper-Pearson interval; None when n = 0)."""
        return {"discrepant": self.discrepant, "n": self.n, "rate": self.rate,
                "interval": None if self.interval is None else list(self.interval)}


def _rate(d: int, n: int, level: float) -> Rate:
    if n == 0:
        return Rate(0, 0, None)
    ci = stats.binomtest(d, n).proportion_ci(confidence_level=level, method="exact")
    return Rate(d, n, Interval(float(ci.low), float(ci.high)))


@dataclass(frozen=True)
class QAResult:
    key: list[str]
    n_common: int
    only_primary: int
    only_review: int
    success: Rate
    success_kappa: Kappa
    milestones: Rate
    milestones_kappa: Kappa | None
    corrections: pd.DataFrame
    level: float

    def to_dict(self) -> dict[str, Any]:
        """The QA result as a JSON-ready dict (the `lbmstats qa --format json` document)."""
        corr = []
        for rec in self.corrections.to_dict(orient="records"):
            corr.append({k: (v.item() if isinstance(v, np.generic) else v) for k, v in rec.items()})
        return {"key": self.key, "level": self.level, "rollouts_compared": self.n_common,
                "only_primary": self.only_primary, "only_review": self.only_review,
                "success": {**self.success.to_dict(), "kappa": self.success_kappa.to_dict()},
                "milestones": {**self.milestones.to_dict(),
                               "kappa": None if self.milestones_kappa is None else self.milestones_kappa.to_dict()},
                "corrections": corr}


def read_for_qa(path: str | os.PathLike[str]) -> pd.DataFrame:
    """A rollout table for `compare_raters`, validated (`lbmstats.schema.read_rollouts`).

    Parameters
    ----------
    path : str or os.PathLike
        The rollout table.

    Returns
    -------
    pandas.DataFrame
        The table, with its path in ``attrs["source"]``.
    """
    from lbmstats.schema import read_rollouts

    df = read_rollouts(path)
    df.attrs["source"] = str(path)
    return df


def compare_raters(primary: pd.DataFrame, review: pd.DataFrame, key: Sequence[str] | None = None,
                   level: float = 0.95, sources: tuple[str, str] = ("primary", "review")) -> QAResult:
    """Agreement of `review` with `primary` on the ok rollouts present in both (see module docstring).

    Parameters
    ----------
    primary, review : pandas.DataFrame
        Rollout tables of the first and second rater; only rows with status ok are compared.
    key : sequence of str or None
        Columns identifying a rollout in both tables; default those of domain, condition, task,
        policy, trial that both have.
    level : float
        Confidence level of every interval, in (0, 1).
    sources : tuple of (str, str)
        Names of the two tables, for messages.

    Returns
    -------
    QAResult
        Discrepancy rates of success labels (exact Clopper-Pearson interval) and of milestone answers
        (pooled over rollouts; the interval treats answers as independent, so it is approximate),
        Cohen's kappa of each, and the rollouts to correct.

    Raises
    ------
    SessionError
        A bad level, a missing key column, a rollout twice in one table, no rollout in common, or
        different numbers of milestone answers for one rollout.
    """
    if not 0 < level < 1:
        raise SessionError(f"--level must be in (0, 1) (got {level})")
    keys = list(key) if key else [c for c in DEFAULT_KEY if c in primary.columns and c in review.columns]
    tables = []
    for df, src in ((primary, sources[0]), (review, sources[1])):
        for c in keys:
            if c not in df.columns:
                raise SessionError(f"{src}: key column '{c}' missing (have: {', '.join(df.columns)})")
        ok = df[df["status"] == "ok"] if "status" in df.columns else df
        dup = ok.duplicated(subset=keys, keep="first").to_numpy()
        if dup.any():
            i = int(ok.index[np.flatnonzero(dup)[0]])
            desc = ", ".join(f"{c}={ok.loc[i, c]!r}" for c in keys)
            raise SessionError(f"{src}: row {i + 1}: rollout ({desc}) appears twice; pass --key to identify rollouts")
        cols = keys + ["success"] + (["milestones"] if "milestones" in df.columns else [])
        tables.append(ok[cols].copy())
    a, b = tables
    merged = a.merge(b, on=keys, how="inner", suffixes=("_primary", "_review"))
    n = len(merged)
    if n == 0:
        raise SessionError(f"{sources[0]} and {sources[1]} have no rollout in common (key: {', '.join(keys)})")
    only_a = len(a) - n
    only_b = len(b) - n

    sa = merged["success_primary"].to_numpy(dtype=bool)
    sb = merged["success_review"].to_numpy(dtype=bool)
    s_diff = sa != sb

    has_ms = "milestones_primary" in merged.columns and "milestones_review" in merged.columns
    m_a: list[bool] = []
    m_b: list[bool] = []
    diff_idx: list[list[int]] = []
    for i in range(n):
        la = merged["milestones_primary"].iloc[i] if has_ms else None
        lb = merged["milestones_review"].iloc[i] if has_ms else None
        if la is None or lb is None or (isinstance(la, float)) or (isinstance(lb, float)):
            diff_idx.append([])
            continue
        la, lb = [bool(v) for v in la], [bool(v) for v in lb]
        if len(la) != len(lb):
            desc = ", ".join(f"{c}={merged[c].iloc[i]!r}" for c in keys)
            raise SessionError(f"rollout ({desc}): {len(la)} milestone answers in {sources[0]} but "
                               f"{len(lb)} in {sources[1]}")
        m_a.extend(la)
        m_b.extend(lb)
        diff_idx.append([j + 1 for j, (u, v) in enumerate(zip(la, lb)) if u != v])
    m_a_arr, m_b_arr = np.asarray(m_a, bool), np.asarray(m_b, bool)
    m_disc = int(np.sum(m_a_arr != m_b_arr))

    bad = s_diff | np.array([bool(d) for d in diff_idx])
    corr = merged.loc[bad, keys].copy()
    corr["success_primary"] = sa[bad]
    corr["success_review"] = sb[bad]
    corr["milestones_differ"] = [",".join(str(j) for j in d) for d, x in zip(diff_idx, bad) if x]
    corr = corr.reset_index(drop=True)
    return QAResult(key=keys, n_common=n, only_primary=only_a, only_review=only_b,
                    success=_rate(int(s_diff.sum()), n, level), success_kappa=cohens_kappa(sa, sb, level),
                    milestones=_rate(m_disc, len(m_a_arr), level),
                    milestones_kappa=cohens_kappa(m_a_arr, m_b_arr, level) if len(m_a_arr) else None,
                    corrections=corr, level=level)


def render_qa(res: QAResult, console: Console) -> None:
    """Print the QA result as tables: rates with intervals, kappas, and the rollouts to correct.

    Parameters
    ----------
    res : QAResult
        From `compare_raters`.
    console : rich.console.Console
        Where to print (table values are printed as data, never markup).
    """
    from rich.table import Table
    from rich.text import Text

    def pct(r: Rate) -> str:
        if r.rate is None or r.interval is None:  # both None exactly when nothing was compared
            return "-"
        lo, hi = r.interval
        return f"{r.rate:.2%} ({r.discrepant}/{r.n}); {res.level:.0%} CI [{lo:.2%}, {hi:.2%}]"

    def kap(k: Kappa | None) -> str:
        if k is None or k.kappa is None or k.se is None or k.interval is None:  # all None together
            return "undefined (no variation in the labels)"
        return f"{k.kappa:.3f} (SE {k.se:.3f}); {res.level:.0%} CI [{k.interval[0]:.3f}, {k.interval[1]:.3f}]"

    from lbmstats.entry import printable

    console.print(printable(f"rollouts scored by both raters: {res.n_common} (key: {', '.join(res.key)}); "
                            f"only in primary: {res.only_primary}; only in review: {res.only_review}"),
                  markup=False)
    t = Table(title="rater agreement", title_justify="left")
    t.add_column("labels")
    t.add_column("discrepancy rate")
    t.add_column("Cohen's kappa")
    t.add_row("success", pct(res.success), kap(res.success_kappa))
    if res.milestones.n:
        t.add_row("milestone answers", pct(res.milestones), kap(res.milestones_kappa))
    console.print(t)
    if len(res.corrections):
        c = Table(title=f"rollouts to correct ({len(res.corrections)})", title_justify="left")
        for col in res.corrections.columns:
            c.add_column(col)
        for rec in res.corrections.itertuples(index=False):
            c.add_row(*[Text(printable(v)) for v in rec])  # table values are data, never markup
        console.print(c)
    else:
        console.print("no rollout to correct: the raters agree everywhere", markup=False)
