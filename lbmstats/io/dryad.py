"""Import the per-rollout data the LBM paper published on Dryad (doi:10.5061/dryad.xd2547dxc).

Each published CSV row is one (panel, task, method) with the outcome of every rollout in
evaluation order and the Compact Letter Display letters the paper printed for that group.
`read_dryad` turns a file into a rollout table (one row per rollout, see lbmstats.schema);
`published_letters` returns the printed letters, one row per (panel, [fraction,] task, method),
as the reference a re-analysis is checked against.

Statistical meaning of the imported columns:

* ``trial`` is the index of the rollout in its published array.  Rollouts of different methods
  with the same (domain, condition[, architecture, variant, data_fraction], task, trial) form a
  pair (`grouping` gives the outer columns); the paper's A/B protocol ran the policies on the same initial conditions in the same order, and index
  alignment is the only pairing the files allow (where a method lost a rollout, e.g. 199 vs 200,
  the pairs past the gap may be shifted; the files do not say where the gap is).
* ``success`` for the binary schemas A/B is the published outcome.  For the task-completion
  schemas C/D it is defined as ``task_completion == 1.0`` (every milestone reached), which is
  how the paper relates the two metrics.
* ``task_completion`` values are published rounded to 8 decimals (``0.53846154``); they are
  snapped to the exact milestone fraction k/M (|error| < 1e-6 is required, else the row is
  rejected).  ``n_milestones`` = M of the task.  Pooled rows (see below) mix tasks with
  different M, so their ``n_milestones`` is missing and their values are snapped to the
  published bins (the union of the tasks' k/M grids).

Aggregate rows (Task starting with ``Aggregate``): where a panel also has per-task rows, the
aggregate arrays are pooled copies of those rows in an undocumented order, so they are *not*
imported as data (a re-analysis recomputes the aggregate from the per-task rows); their letters
are kept in `published_letters` with ``is_aggregate=True``.  Panels that publish only pooled
arrays (the data-scaling figures, one group per data fraction) are imported as one task with
the published name, and ``data_fraction`` must be part of the grouping
(``lbmstats compare --by domain,condition,data_fraction``).

Quirks of the real files that are accepted: a stray ``'`` after an array's closing bracket,
numpy-style floats (``1.``, ``0.``) and unequal rollout counts between methods.  Anything else
that does not fit is rejected with `lbmstats.errors.RolloutTableError`, one line naming the
file, the row (with its CSV line number) and the column.
"""

from __future__ import annotations

import csv
import math
import os
import re
from collections.abc import Iterator
from dataclasses import dataclass
from fractions import Fraction

import numpy as np
import numpy.typing as npt
import pandas as pd

from lbmstats.errors import RolloutTableError
from lbmstats.io._common import open_csv

__all__ = [
    "AGGREGATE_PREFIX",
    "SCHEMAS",
    "NO_VARIANT",
    "PanelInfo",
    "UNSPECIFIED",
    "grouping",
    "looks_like_dryad",
    "parse_panel",
    "published_letters",
    "read_dryad",
]

AGGREGATE_PREFIX = "Aggregate"

#: Column order of each supported schema (README of the Dryad dataset).
SCHEMAS: dict[str, tuple[str, ...]] = {
    "A": ("Panel", "Task", "Method", "Success/Failure", "Num_Successes", "Num_Rollouts",
          "Success_Rate", "CLD_Letter"),
    "B": ("Panel", "Fraction", "Task", "Method", "Success/Failure", "Num_Successes",
          "Num_Rollouts", "Success_Rate", "CLD_Letter"),
    "C": ("Panel", "Task", "Method", "Task_Progress_Results", "Task_Progress_Bins",
          "Avg_Task_Progress", "Num_Rollouts", "Num_Milestones", "CLD_Letter"),
    "D": ("Panel", "Fraction", "Task", "Method", "Task_Progress_Results", "Task_Progress_Bins",
          "Avg_Task_Progress", "Num_Rollouts", "Num_Milestones", "CLD_Letter"),
}
_SCHEMA_E = ("Panel", "Task", "Method", "Num_Successes", "Num_Rollouts", "Success_Rate",
             "CLD_Letter")

_DOMAINS = {"HW": "real", "Sim": "sim"}
_SEEN = {"Seen": True, "Unseen": False}
# NovelStation is not in the README's naming convention but appears in Fig2B (real robot at a
# station it was not trained on); the rollout schema calls that condition station_shift.
_CONDITIONS = {"Nominal": "nominal", "DistShift": "distribution_shift",
               "NovelStation": "station_shift"}
# Variants that name the metric or the figure type (README); they add no column.
_METRIC_VARIANTS = {"Scaling", "Progress", "MeanProgress"}
# Variants that name a different experiment (FigS32: low-motion filtering of the pretraining
# data); they become the `variant` column, so that such panels are groups of their own.
_DATA_VARIANTS = {"Filtered", "Unfiltered"}
_VARIANTS = _METRIC_VARIANTS | _DATA_VARIANTS
# Architecture tokens of the supplementary comparison (FigS14-S16, README "Methods": DiT with
# flow matching, UNet with diffusion denoising); they become the `architecture` column.
_ARCHITECTURES = {"DiT-FP", "UNet-DP"}
#: Value of `architecture` / `variant` for panels whose name has no such token.
UNSPECIFIED = "unspecified"
NO_VARIANT = "none"
_PANEL_RE = re.compile(r"^Fig(?P<figure>S?[0-9]+[A-Za-z]*)(?:_(?P<arch>[^_]+-[^_]+))?"
                       r"_(?P<env>[^_]+)_(?P<taskset>[^_]+)_(?P<cond>[^_]+)(?P<variants>(?:_[^_]+)*)$")
_LETTERS_RE = re.compile(r"^[a-z]+$")
_FLOAT_RE = re.compile(r"^[+-]?(?:[0-9]+\.?[0-9]*|\.[0-9]+)(?:[eE][+-]?[0-9]+)?$")
# Published task-completion values carry 8 decimals; anything farther than this from a milestone
# fraction is not a rounding of one.
_SNAP_ATOL = 1e-6
# Published Success_Rate / Avg_Task_Progress carry ~10 significant digits.
_SUMMARY_ATOL = 1e-6


@dataclass(frozen=True)
class PanelInfo:
    """What a panel name encodes.

    ``Fig{N}{panel}[_{Architecture}]_{HW|Sim}_{Seen|Unseen}_{Condition}[_Variant...]``; the
    panel letter may be lower case (``FigS16b``).
    """

    name: str
    figure: str
    domain: str  # "real" or "sim"
    seen: bool
    condition: str  # nominal, distribution_shift or station_shift
    variants: tuple[str, ...]
    architecture: str | None = None  # DiT-FP or UNet-DP (FigS14-S16), else None

    @property
    def variant(self) -> str | None:
        """The experiment variant (e.g. ``Filtered``), joined by ``_``; None for none."""
        data = [v for v in self.variants if v in _DATA_VARIANTS]
        return "_".join(data) if data else None


def parse_panel(name: str) -> PanelInfo:
    """Decode a Dryad panel name (``Fig<N><panel>[_<Architecture>]_<HW|Sim>_<Seen|Unseen>_<Condition>[_Variant]``).

    Parameters
    ----------
    name : str
        The panel name of the CSV's Panel column.

    Returns
    -------
    PanelInfo
        Figure, domain, seen/unseen task set, condition, data variants and architecture (None
        when the name has no architecture token).

    Raises
    ------
    ValueError
        One line, if the name does not follow the convention or has an unknown token.
    """
    m = _PANEL_RE.match(name)
    if m is None:
        raise ValueError(f"panel '{name}' does not follow Fig<N><panel>[_<Architecture>]_<HW|Sim>"
                         "_<Seen|Unseen>_<Condition>[_Variant]")
    arch, env, taskset, cond = m["arch"], m["env"], m["taskset"], m["cond"]
    if arch is not None and arch not in _ARCHITECTURES:
        raise ValueError(f"panel '{name}': unknown architecture '{arch}' "
                         f"(expected {', '.join(sorted(_ARCHITECTURES))})")
    if env not in _DOMAINS:
        raise ValueError(f"panel '{name}': unknown environment '{env}' (expected HW or Sim)")
    if taskset not in _SEEN:
        raise ValueError(f"panel '{name}': unknown task set '{taskset}' (expected Seen or Unseen)")
    if cond not in _CONDITIONS:
        raise ValueError(f"panel '{name}': unknown condition '{cond}' "
                         f"(expected {', '.join(_CONDITIONS)})")
    variants = tuple(v for v in m["variants"].split("_") if v)
    unknown = [v for v in variants if v not in _VARIANTS]
    if unknown:
        raise ValueError(f"panel '{name}': unknown variant '{unknown[0]}' "
                         f"(expected {', '.join(sorted(_VARIANTS))})")
    return PanelInfo(name, m["figure"], _DOMAINS[env], _SEEN[taskset], _CONDITIONS[cond], variants,
                     arch)


# ---------------------------------------------------------------------------------------------
# Parsing one file into validated records
# ---------------------------------------------------------------------------------------------

@dataclass(frozen=True)
class _Record:
    """One validated CSV row."""

    line: int
    row: int
    panel: PanelInfo
    fraction: float | None
    task: str
    method: str
    letters: str
    metric: str  # "success" or "task_completion"
    success: npt.NDArray[np.bool_]  # bool per rollout
    completion: npt.NDArray[np.float64] | None  # float per rollout (schemas C/D)
    n_milestones: int | None
    published_mean: float

    @property
    def is_aggregate(self) -> bool:
        return self.task.startswith(AGGREGATE_PREFIX)


class _Row:
    """Field access for one CSV row that turns any problem into a located RolloutTableError."""

    def __init__(self, source: str, fields: dict[str, str], row: int, line: int):
        self.source, self.fields, self.row, self.line = source, fields, row, line

    def fail(self, message: str, column: str | None = None) -> RolloutTableError:
        return RolloutTableError(self.source, message, row=self.row, column=column, line=self.line)

    def text(self, column: str) -> str:
        value = self.fields[column].strip()
        if not value:
            raise self.fail("empty value", column)
        return value

    def integer(self, column: str, minimum: int = 0) -> int:
        value = self.text(column)
        if not re.fullmatch(r"[0-9]+", value):
            raise self.fail(f"'{value}' is not a non-negative integer", column)
        n = int(value)
        if n < minimum:
            raise self.fail(f"{n} is less than {minimum}", column)
        return n

    def number(self, column: str) -> float:
        value = self.text(column)
        if not _FLOAT_RE.match(value):
            raise self.fail(f"'{value}' is not a number", column)
        return float(value)

    def array(self, column: str) -> list[str]:
        """Items of a JSON/numpy-style array ``[x,y,...]`` (a stray trailing ``'`` is tolerated)."""
        value = self.text(column)
        if value.endswith("]'"):  # known quirk of the published files
            value = value[:-1]
        if not (value.startswith("[") and value.endswith("]")):
            raise self.fail(f"'{_short(value)}' is not an array [..]", column)
        body = value[1:-1].strip()
        if not body:
            raise self.fail("empty array (no rollouts)", column)
        return [item.strip() for item in body.split(",")]

    def bools(self, column: str) -> npt.NDArray[np.bool_]:
        items = self.array(column)
        out = np.empty(len(items), dtype=bool)
        for i, item in enumerate(items):
            if item == "True":
                out[i] = True
            elif item == "False":
                out[i] = False
            else:
                raise self.fail(f"item {i} is '{_short(item)}', not True or False", column)
        return out

    def floats(self, column: str) -> npt.NDArray[np.float64]:
        items = self.array(column)
        out = np.empty(len(items), dtype=float)
        for i, item in enumerate(items):
            if not _FLOAT_RE.match(item):  # also rejects nan/inf
                raise self.fail(f"item {i} is '{_short(item)}', not a number", column)
            out[i] = float(item)
        return out


def _short(s: str, limit: int = 40) -> str:
    return s if len(s) <= limit else s[:limit] + "..."


def _exact_levels(bins: npt.NDArray[np.float64], row: _Row, column: str) -> npt.NDArray[np.float64]:
    """Exact rational values of published (rounded) milestone levels, as floats.

    Each level must be within 1e-6 of a fraction k/d with d <= 1000; the published bins are
    k/M grids (or unions of them) rounded to 8 decimals.
    """
    out = np.empty(bins.size)
    for i, b in enumerate(bins):
        f = Fraction(float(b)).limit_denominator(1000)
        if abs(float(f) - b) > _SNAP_ATOL:
            raise row.fail(f"bin {i} = {float(b)!r} is not a milestone fraction k/M", column)
        out[i] = float(f)
    return out


def _snap(values: npt.NDArray[np.float64], levels: npt.NDArray[np.float64], row: _Row, column: str) -> npt.NDArray[np.float64]:
    """Replace each value by the nearest level; reject values that are not a rounding of one."""
    right = np.clip(np.searchsorted(levels, values), 0, levels.size - 1)
    left = np.clip(right - 1, 0, levels.size - 1)
    idx = np.where(np.abs(values - levels[left]) <= np.abs(values - levels[right]), left, right)
    off = np.abs(values - levels[idx]) > _SNAP_ATOL
    if off.any():
        i = int(np.flatnonzero(off)[0])
        raise row.fail(f"item {i} = {float(values[i])!r} is not one of the task's milestone levels", column)
    return levels[idx]


def _parse_record(r: _Row, schema: str) -> _Record:
    try:
        panel = parse_panel(r.text("Panel"))
    except ValueError as e:
        raise r.fail(str(e), "Panel") from None
    fraction = None
    if "Fraction" in r.fields:
        fraction = r.number("Fraction")
        if not 0.0 <= fraction <= 1.0:
            raise r.fail(f"fraction {fraction} outside [0, 1]", "Fraction")
    task, method = r.text("Task"), r.text("Method")
    letters = r.text("CLD_Letter")
    if not _LETTERS_RE.match(letters):
        raise r.fail(f"'{letters}' is not a CLD letter string (lower-case letters a-z)", "CLD_Letter")
    n = r.integer("Num_Rollouts", minimum=1)
    aggregate = task.startswith(AGGREGATE_PREFIX)

    if schema in ("A", "B"):
        success = r.bools("Success/Failure")
        if success.size != n:
            raise r.fail(f"array has {success.size} rollouts but Num_Rollouts is {n}", "Success/Failure")
        k = r.integer("Num_Successes")
        if k != int(success.sum()):
            raise r.fail(f"Num_Successes is {k} but the array has {int(success.sum())} True", "Num_Successes")
        rate = r.number("Success_Rate")
        if abs(rate - k / n) > _SUMMARY_ATOL:
            raise r.fail(f"Success_Rate {rate} differs from {k}/{n}", "Success_Rate")
        return _Record(r.line, r.row, panel, fraction, task, method, letters, "success",
                       success, None, None, rate)

    values = r.floats("Task_Progress_Results")
    if values.size != n:
        raise r.fail(f"array has {values.size} rollouts but Num_Rollouts is {n}", "Task_Progress_Results")
    m = r.integer("Num_Milestones", minimum=1)
    bins = r.floats("Task_Progress_Bins")
    if bins.size != m + 1:
        raise r.fail(f"{bins.size} bins but Num_Milestones is {m} (expected {m + 1} bins)", "Task_Progress_Bins")
    if np.any(np.diff(bins) <= 0) or abs(bins[0]) > _SNAP_ATOL or abs(bins[-1] - 1) > _SNAP_ATOL:
        raise r.fail("bins must increase strictly from 0 to 1", "Task_Progress_Bins")
    if aggregate:
        # pooled over tasks with different milestone counts: the bins are the union of their grids
        levels = _exact_levels(bins, r, "Task_Progress_Bins")
        n_milestones = None
    else:
        levels = np.arange(m + 1) / m
        off = np.abs(bins - levels) > _SNAP_ATOL
        if off.any():
            i = int(np.flatnonzero(off)[0])
            raise r.fail(f"bin {i} = {float(bins[i])!r} is not {i}/{m}", "Task_Progress_Bins")
        n_milestones = m
    completion = _snap(values, levels, r, "Task_Progress_Results")
    avg = r.number("Avg_Task_Progress")
    if abs(avg - float(values.mean())) > _SUMMARY_ATOL:
        raise r.fail(f"Avg_Task_Progress {avg} differs from the array mean {values.mean():.10g}",
                     "Avg_Task_Progress")
    return _Record(r.line, r.row, panel, fraction, task, method, letters, "task_completion",
                   completion == 1.0, completion, n_milestones, avg)


def _records(path: str | os.PathLike[str]) -> Iterator[_Record]:
    source = str(path)
    with open_csv(path) as f:
        reader = csv.reader(f, strict=True)
        try:
            header = tuple(h.strip() for h in next(reader))
        except StopIteration:
            raise RolloutTableError(source, "empty file (no header)") from None
        schema = _schema_of(source, header)
        seen: dict[tuple[str, float | None, str, str], int] = {}
        count = 0
        for row_no, fields in enumerate(reader, start=1):
            line = reader.line_num
            if not fields or all(not x.strip() for x in fields):
                continue  # blank line
            if len(fields) != len(header):
                raise RolloutTableError(source, f"{len(fields)} fields, expected {len(header)} "
                                        f"(schema {schema})", row=row_no, line=line)
            r = _Row(source, dict(zip(header, fields)), row_no, line)
            rec = _parse_record(r, schema)
            key = (rec.panel.name, rec.fraction, rec.task, rec.method)
            if key in seen:
                raise r.fail(f"duplicate row for panel {rec.panel.name}, task {rec.task}, method "
                             f"{rec.method} (first on line {seen[key]})", "Method")
            seen[key] = line
            count += 1
            yield rec
        if count == 0:
            raise RolloutTableError(source, "no data rows")


def _schema_of(source: str, header: tuple[str, ...]) -> str:
    for name, cols in SCHEMAS.items():
        if header == cols:
            return name
    if header == _SCHEMA_E:
        raise RolloutTableError(source, "schema E (pre-aggregated counts) has no per-rollout outcomes "
                                "and cannot be imported as rollouts")
    raise RolloutTableError(source, f"header {','.join(header)} matches none of the Dryad schemas A-D",
                            row=None, line=None)


def _load(path: str | os.PathLike[str]) -> list[_Record]:
    """All validated records of a file, in file order."""
    return list(_records(path))


# ---------------------------------------------------------------------------------------------
# Public API
# ---------------------------------------------------------------------------------------------

def _pooled_only_panels(recs: list[_Record]) -> set[tuple[str, float | None]]:
    """(panel, fraction) groups that publish only Aggregate rows: there the pooled array is the data."""
    has_tasks: dict[tuple[str, float | None], bool] = {}
    for rec in recs:
        key = (rec.panel.name, rec.fraction)
        has_tasks[key] = has_tasks.get(key, False) or not rec.is_aggregate
    return {k for k, v in has_tasks.items() if not v}


def read_dryad(path: str | os.PathLike[str]) -> pd.DataFrame:
    """The rollouts of one Dryad CSV (schemas A-D) as a rollout table, one row per rollout.

    Aggregate rows of panels that also have per-task rows are left out (they are pooled copies;
    see the module docstring); pooled-only panels are kept as one task.

    Parameters
    ----------
    path : str or os.PathLike
        A CSV of the paper's Dryad deposit.

    Returns
    -------
    pandas.DataFrame
        Columns: policy, task, trial, success, condition, domain, seen, panel, status ("ok"), plus
        data_fraction (schemas B, D), task_completion, n_milestones (schemas C, D), architecture
        (when a panel name has an architecture token, FigS14-S16) and variant (a data variant such
        as ``Filtered``, FigS32).

    Raises
    ------
    RolloutTableError
        On bad input (one line naming the file and where in it).
    """
    recs = _load(path)
    pooled_only = _pooled_only_panels(recs)
    has_fraction = recs[0].fraction is not None
    has_tc = recs[0].completion is not None
    has_arch = any(rec.panel.architecture is not None for rec in recs)
    has_variant = any(rec.panel.variant is not None for rec in recs)
    frames = []
    for rec in recs:
        if rec.is_aggregate and (rec.panel.name, rec.fraction) not in pooled_only:
            continue
        n = rec.success.size
        cols: dict[str, object] = {
            "policy": np.full(n, rec.method, dtype=object),
            "task": np.full(n, rec.task, dtype=object),
            "trial": np.arange(n, dtype=np.int64),
            "success": rec.success,
            "condition": np.full(n, rec.panel.condition, dtype=object),
            "domain": np.full(n, rec.panel.domain, dtype=object),
            "seen": np.full(n, rec.panel.seen, dtype=bool),
            "panel": np.full(n, rec.panel.name, dtype=object),
            "status": np.full(n, "ok", dtype=object),
        }
        if has_arch:
            cols["architecture"] = np.full(n, rec.panel.architecture or UNSPECIFIED, dtype=object)
        if has_variant:
            cols["variant"] = np.full(n, rec.panel.variant or NO_VARIANT, dtype=object)
        if has_fraction:
            cols["data_fraction"] = np.full(n, rec.fraction, dtype=float)
        if has_tc:
            cols["task_completion"] = rec.completion
            cols["n_milestones"] = pd.array([rec.n_milestones] * n, dtype="Int32")
        frames.append(pd.DataFrame(cols))
    df = pd.concat(frames, ignore_index=True)
    return df


def published_letters(path: str | os.PathLike[str]) -> pd.DataFrame:
    """The CLD letters printed in the paper, one row per published (panel, [fraction,] task, method).

    Parameters
    ----------
    path : str or os.PathLike
        A CSV of the paper's Dryad deposit.

    Returns
    -------
    pandas.DataFrame
        Columns: panel, task, method, letters, n (published rollouts), metric ("success" for
        schemas A/B, "task_completion" for C/D), is_aggregate (Task starts with "Aggregate"),
        pooled_only (the panel publishes only pooled arrays, so the row is data, not a copy), mean
        (published success rate or average task completion), domain, condition, seen,
        data_fraction (NaN for schemas A/C), line (CSV line number), and architecture / variant as
        in `read_dryad`.

    Raises
    ------
    RolloutTableError
        On bad input, as `read_dryad`.
    """
    recs = _load(path)
    pooled_only = _pooled_only_panels(recs)
    has_arch = any(rec.panel.architecture is not None for rec in recs)
    has_variant = any(rec.panel.variant is not None for rec in recs)
    rows = [{
        "panel": rec.panel.name, "task": rec.task, "method": rec.method, "letters": rec.letters,
        "n": int(rec.success.size), "metric": rec.metric, "is_aggregate": rec.is_aggregate,
        "pooled_only": (rec.panel.name, rec.fraction) in pooled_only,
        "mean": rec.published_mean, "domain": rec.panel.domain, "condition": rec.panel.condition,
        "seen": rec.panel.seen,
        "data_fraction": math.nan if rec.fraction is None else rec.fraction, "line": rec.line,
        **({"architecture": rec.panel.architecture or UNSPECIFIED} if has_arch else {}),
        **({"variant": rec.panel.variant or NO_VARIANT} if has_variant else {}),
    } for rec in recs]
    return pd.DataFrame(rows)


def grouping(df: pd.DataFrame) -> list[str]:
    """The outer grouping under which every published group of `df` is one group.

    Parameters
    ----------
    df : pandas.DataFrame
        A table from `read_dryad`.

    Returns
    -------
    list of str
        domain, condition, then architecture, variant and data_fraction where the table has them;
        `panel` is added only if rows of two panels would otherwise share (group, policy, task,
        trial).
    """
    keys = ["domain", "condition"] + [c for c in ("architecture", "variant", "data_fraction")
                                      if c in df.columns]
    if df.duplicated(subset=keys + ["policy", "task", "trial"]).any():
        keys.append("panel")
    return keys


def looks_like_dryad(path: str | os.PathLike[str]) -> bool:
    """Whether the file's first line is the header of a Dryad schema (A-E); never raises.

    Parameters
    ----------
    path : str or os.PathLike
        The file to look at.

    Returns
    -------
    bool
        True if the header is exactly one of the deposit's schemas; False otherwise or if the file
        cannot be read.
    """
    try:
        with open(path, newline="", encoding="utf-8-sig") as f:
            header = tuple(h.strip() for h in next(csv.reader(f)))
    except (OSError, UnicodeDecodeError, StopIteration, csv.Error):
        return False
    return header in SCHEMAS.values() or header == _SCHEMA_E
