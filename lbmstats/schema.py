"""The rollout table: one row per rollout, the contract between the sim, live sessions and analysis.

`read_rollouts` reads Parquet (a file or a folder of parts), CSV or JSON Lines and validates every
table against the schema below; `write_rollouts` validates and writes Parquet atomically.
docs/schema.md documents the columns.
"""

from __future__ import annotations

import json
import os
import re
import warnings
from dataclasses import dataclass
from pathlib import Path
from typing import Iterable, NoReturn, Sequence

import numpy as np
import numpy.typing as npt
import pandas as pd
import pyarrow as pa
import pyarrow.parquet as pq

from lbmstats.atomic import atomic_write  # noqa: F401  (re-exported: lbmstats.schema.atomic_write)
from lbmstats.errors import RolloutTableError
from lbmstats.statuses import STATUSES, describe_statuses


class RolloutTableWarning(UserWarning):
    """A table that is valid but looks mis-scored (the CLI prints it as one line)."""

INT64_MIN, INT64_MAX = -(2**63), 2**63 - 1
FLOAT_EXACT_MAX = float(2**53)  # beyond, distinct integers read as decimals round to the same float
MAX_MILESTONES = 1000  # a task-completion support of k/M, M <= 1000 (docs/schema.md)
DEFAULT_GROUP = ("domain", "condition")


@dataclass(frozen=True)
class Column:
    name: str
    type: pa.DataType
    required: bool = False
    default: str | None = None
    meaning: str = ""


COLUMNS: tuple[Column, ...] = (
    Column("policy", pa.string(), True, meaning="policy or checkpoint label"),
    Column("task", pa.string(), True, meaning="task name"),
    Column("success", pa.bool_(), True, meaning="binary outcome"),
    Column("trial", pa.int64(), meaning="initial-condition index / seed; rows of different policies "
           "with the same (group, task, trial) are a pair"),
    Column("condition", pa.string(), default="nominal", meaning="e.g. nominal, distribution_shift"),
    Column("domain", pa.string(), default="sim", meaning="sim or real"),
    Column("task_completion", pa.float64(), meaning="fraction of milestones reached, in [0, 1]"),
    Column("n_milestones", pa.int32(), meaning="milestones of the task (TC support k/M)"),
    Column("milestones", pa.list_(pa.bool_()), meaning="per-milestone outcome"),
    Column("status", pa.string(), default="ok", meaning=describe_statuses()),
    Column("duration_s", pa.float64(), meaning="rollout duration in seconds"),
    Column("time_to_success_s", pa.float64(), meaning="time until success, seconds"),
    Column("station", pa.string(), meaning="robot station or sim host"),
    Column("evaluator", pa.string(), meaning="person or process that scored the rollout"),
    Column("started_at", pa.timestamp("us", tz="UTC"), meaning="start time (UTC)"),
    Column("bundle", pa.int64(), meaning="bundle index of a blind session"),
    Column("data_fraction", pa.float64(), meaning="fraction of task data used for training"),
    Column("seen", pa.bool_(), meaning="task seen in pretraining"),
    Column("task_version", pa.int64(), meaning="version of the task's success/milestone definition; "
           "rollouts of one (group, task) must share it (never paired across versions)"),
)
BY_NAME = {c.name: c for c in COLUMNS}
REQUIRED = tuple(c.name for c in COLUMNS if c.required)

_TRUE = {"true", "t", "yes", "y"}
_FALSE = {"false", "f", "no", "n"}


def read_rollouts(path: str | os.PathLike[str], group_by: Sequence[str] | None = None) -> pd.DataFrame:
    """Read and validate a rollout table (Parquet file or folder of parts, .csv, .jsonl/.ndjson).

    Raises RolloutTableError (one line naming file, row and column) on any schema violation.
    The returned frame has every schema column that applies, defaults filled in.

    Parameters
    ----------
    path : str or os.PathLike
        A Parquet file (.parquet, .pq), a folder whose ``*.parquet`` parts (searched recursively)
        are concatenated, a .csv file, or a JSON Lines file (.jsonl, .ndjson, .json).
    group_by : sequence of str or None, default None
        The outer grouping columns of the analysis (default domain, condition); they must exist,
        and (group, policy, task, trial) must be unique among ok rows, so that pairing is
        unambiguous.

    Returns
    -------
    pandas.DataFrame
        The validated, normalised table (as :func:`validate_rollouts`); for CSV input, error
        messages also give the file line.

    Raises
    ------
    RolloutTableError
        The path does not exist, a folder has no parts, the file type is unknown, the file cannot
        be parsed, or the table breaks the schema (see :func:`validate_rollouts`).
    """
    p = Path(path)
    source = str(path)
    if not p.exists():
        raise RolloutTableError(source, "no such file or folder")
    suffix = p.suffix.lower()
    line_offset = None
    try:
        if p.is_dir():
            parts = sorted(p.rglob("*.parquet"))
            if not parts:
                raise RolloutTableError(source, "folder holds no .parquet parts")
            df = pa.concat_tables([pq.read_table(f) for f in parts], promote_options="default").to_pandas()
        elif suffix in (".parquet", ".pq"):
            df = pq.read_table(p).to_pandas()
        elif suffix == ".csv":
            df = pd.read_csv(p, dtype={"policy": str, "task": str, "condition": str, "domain": str,
                                       "status": str, "success": str})
            line_offset = 1  # header line
        elif suffix in (".jsonl", ".ndjson", ".json"):
            df = pd.read_json(p, lines=True, dtype=False)
        else:
            raise RolloutTableError(source, f"unknown file type '{suffix}' (use .parquet, .csv, .jsonl "
                                    "or a folder of .parquet parts)")
    except RolloutTableError:
        raise
    except (pa.ArrowException, ValueError, OSError, pd.errors.ParserError) as e:
        first = str(e).strip().splitlines()[0] if str(e).strip() else type(e).__name__
        raise RolloutTableError(source, f"cannot read: {first}") from None
    # the frame was just read and nobody else holds it: normalise it in place (no second copy of
    # a table that may have millions of rows)
    return _validate(df, source, group_by, line_offset, copy=False)


def validate_rollouts(df: pd.DataFrame, source: str = "<table>", group_by: Sequence[str] | None = None,
                      line_offset: int | None = None) -> pd.DataFrame:
    """Check a rollout table against the schema and return a normalised copy.

    group_by: the outer grouping columns of the analysis (default domain, condition); a duplicate
    (group, policy, task, trial) among ok rows is an error, since it would make pairing ambiguous.

    Parameters
    ----------
    df : pandas.DataFrame
        The table to check; not modified.
    source : str, default "<table>"
        Name of the table in error messages.
    group_by : sequence of str or None, default None
        The outer grouping columns (see above).
    line_offset : int or None, default None
        When given, error messages also name the file line, ``row + line_offset`` (1 for a CSV
        header line).

    Returns
    -------
    pandas.DataFrame
        A copy with column names as strings, typed columns (string, bool, int64, float), defaults
        filled in (condition "nominal", domain "sim", status "ok"), ``trial`` numbered by order of
        appearance within (domain, condition, policy, task) when the column is absent (then
        ``attrs["trial_inferred"]`` is true), a fresh index, and ``attrs["lbmstats_validated"]``
        set to the grouping columns.

    Raises
    ------
    RolloutTableError
        The first violation, with its row and column: a missing required or grouping column, no
        rows, a missing or ill-typed value, an unknown status, an out-of-range integer or number,
        task_completion outside [0, 1] or inconsistent with n_milestones or milestones, a
        duplicate rollout among ok rows, or two task_version values in one (group, task).

    Warns
    -----
    RolloutTableWarning
        Ok rows whose success contradicts task completion (success with task_completion < 1, or
        failure with task_completion = 1); not an error.
    """
    return _validate(df, source, group_by, line_offset, copy=True)


def _validate(df: pd.DataFrame, source: str, group_by: Sequence[str] | None,
              line_offset: int | None, copy: bool) -> pd.DataFrame:
    if copy:
        df = df.copy()
    df.columns = [str(c) for c in df.columns]
    v = _Validator(source, line_offset)
    for name in REQUIRED:
        if name not in df.columns:
            v.fail(f"missing required column (have: {', '.join(df.columns) or 'none'})", column=name)
    if len(df) == 0:
        v.fail("table has no rows")
    for name in ("policy", "task"):
        df[name] = v.strings(df[name], name, allow_null=False)
    df["success"] = v.booleans(df["success"], "success")
    for name in ("condition", "domain", "status"):
        col = BY_NAME[name]
        if name not in df.columns:
            df[name] = pd.Series(col.default, index=df.index, dtype="str")
        else:
            df[name] = v.strings(df[name], name, allow_null=True).fillna(col.default)
    bad = ~df["status"].isin(STATUSES)
    if bad.any():
        i = int(np.flatnonzero(bad.to_numpy())[0])
        v.fail(f"unknown status '{df['status'].iloc[i]}' (allowed: {', '.join(STATUSES)})", i, "status")

    if "trial" in df.columns:
        df["trial"] = v.integers(df["trial"], "trial")
    else:
        # No trial column: rows pair by order of appearance within (group, policy, task).
        df["trial"] = df.groupby(list(DEFAULT_GROUP) + ["policy", "task"], sort=False).cumcount().astype("int64")
        df.attrs["trial_inferred"] = True
    for name in ("bundle", "task_version"):
        if name in df.columns:
            df[name] = v.integers(df[name], name, allow_null=True)
    if "n_milestones" in df.columns:
        m = v.integers(df["n_milestones"], "n_milestones", allow_null=True)
        nonpos = (m <= 0).fillna(False).to_numpy()
        if nonpos.any():
            v.fail("n_milestones must be a positive integer", int(np.flatnonzero(nonpos)[0]), "n_milestones")
        many = (m > MAX_MILESTONES).fillna(False).to_numpy()
        if many.any():
            v.fail(f"n_milestones must be at most {MAX_MILESTONES}", int(np.flatnonzero(many)[0]), "n_milestones")
        df["n_milestones"] = m.astype("Int32")
    for name in ("duration_s", "time_to_success_s"):  # seconds: finite and not negative
        if name in df.columns:
            df[name] = v.floats(df[name], name, finite=True, low=0.0)
    if "data_fraction" in df.columns:
        df["data_fraction"] = v.floats(df["data_fraction"], "data_fraction", finite=True, low=0.0, high=1.0)
    if "seen" in df.columns:
        df["seen"] = v.booleans(df["seen"], "seen", allow_null=True)
    if "milestones" in df.columns:
        df["milestones"] = v.milestone_lists(df["milestones"])
    if "task_completion" in df.columns:
        df["task_completion"] = v.floats(df["task_completion"], "task_completion")
    v.check_task_completion(df)
    v.check_success_agrees(df)
    if "started_at" in df.columns:
        df["started_at"] = v.timestamps(df["started_at"], "started_at")

    keys = list(group_by) if group_by is not None else list(DEFAULT_GROUP)
    for k in keys:
        if k not in df.columns:
            v.fail(f"grouping column '{k}' not in table (have: {', '.join(df.columns)})", column=k)
    ok = (df["status"] == "ok").to_numpy()
    key_cols = keys + ["policy", "task", "trial"]
    dup = _duplicated(df.loc[ok], key_cols)
    if dup.any():
        i = int(np.flatnonzero(ok)[np.flatnonzero(dup)[0]])
        desc = ", ".join(f"{k}={_py(df[k].iloc[i])!r}" for k in key_cols)
        v.fail(f"duplicate rollout ({desc}); {_grouping_hint(df, ok, key_cols, keys, i)}", i, "trial")
    if "task_version" in df.columns:
        _check_one_task_version(df, keys, v)
    df = df.reset_index(drop=True)
    df.attrs["lbmstats_validated"] = list(keys)
    return df


def write_rollouts(df: pd.DataFrame, path: str | os.PathLike[str], group_by: Sequence[str] | None = None) -> Path:
    """Validate `df` and write it as Parquet atomically (a crash never leaves a half-written file).

    Parameters
    ----------
    df : pandas.DataFrame
        The rollout table to write.
    path : str or os.PathLike
        The Parquet file to create or replace.
    group_by : sequence of str or None, default None
        The grouping columns the validation checks (see :func:`validate_rollouts`).

    Returns
    -------
    pathlib.Path
        The file that was written (a symlink's target when `path` is a symlink).

    Raises
    ------
    RolloutTableError
        `df` breaks the schema (nothing is written).
    OutputError
        `path` cannot be written; the old file is kept.
    """
    df = validate_rollouts(df, source=str(path), group_by=group_by)
    table = to_arrow(df)
    return atomic_write(path, lambda f: pq.write_table(table, f))


def to_arrow(df: pd.DataFrame) -> pa.Table:
    """Arrow table with the schema's types for known columns (others inferred).

    Parameters
    ----------
    df : pandas.DataFrame
        A table, normally validated (values must convert to the schema's types).

    Returns
    -------
    pyarrow.Table
        The same columns in the same order, schema columns with their Arrow type (nullable unless
        required), without the pandas index.
    """
    fields = []
    for name in df.columns:
        col = BY_NAME.get(name)
        if col is not None:
            fields.append(pa.field(name, col.type, nullable=not col.required))
        else:
            fields.append(pa.field(name, pa.Array.from_pandas(df[name]).type))
    return pa.Table.from_pandas(df, schema=pa.schema(fields), preserve_index=False)


def arrow_schema(extra: Iterable[pa.Field[pa.DataType]] = ()) -> pa.Schema:
    """The Arrow schema of all known columns.

    Parameters
    ----------
    extra : iterable of pyarrow.Field, default ()
        Further fields appended after the known columns.

    Returns
    -------
    pyarrow.Schema
        Every column of ``COLUMNS`` in order (required ones not nullable), then `extra`.
    """
    return pa.schema([pa.field(c.name, c.type, nullable=not c.required) for c in COLUMNS] + list(extra))


_OUTCOME_COLUMNS = {"success", "task_completion", "milestones", "duration_s", "time_to_success_s",
                    "started_at", "status", "evaluator"}


def _grouping_hint(df: pd.DataFrame, ok: np.ndarray, key_cols: list[str], keys: list[str], i: int) -> str:
    """Name the columns that tell the duplicate rows apart, as a --by suggestion."""
    same = np.ones(len(df), dtype=bool) & ok
    for k in key_cols:
        same &= (df[k] == df[k].iloc[i]).to_numpy()
    twins = df.loc[same]
    cols = [c for c in df.columns if c not in key_cols and c not in _OUTCOME_COLUMNS
            and twins[c].astype(str).nunique() > 1]
    if cols:
        return f"the rows differ in {', '.join(cols)}: try --by {','.join(keys + cols[:1])}"
    return "if the table has more grouping columns, pass them with --by"


def _check_one_task_version(df: pd.DataFrame, keys: list[str], v: _Validator) -> None:
    """Rollouts of one (group, task) measured under different task definitions cannot be paired
    or pooled: the first row whose version differs from its group's first version is an error."""
    ver = df["task_version"]
    if ver.notna().sum() == 0:
        return
    first = ver.groupby([df[k] for k in keys + ["task"]], sort=False, dropna=False).transform("first")
    differs = (ver.notna() & first.notna() & (ver != first)).to_numpy(dtype=bool)
    if differs.any():
        i = int(np.flatnonzero(differs)[0])
        v.fail(f"task '{df['task'].iloc[i]}' has rollouts of task_version {int(first.iloc[i])} and "
               f"{int(ver.iloc[i])} in one group; they measure different things and cannot be paired "
               "(re-run the older ones, or compare the versions as separate tasks)", i, "task_version")


def _duplicated(df: pd.DataFrame, cols: list[str]) -> np.ndarray:
    """Rows whose key repeats an earlier row's (hashing one int64 per row: fast on large tables)."""
    codes, sizes = [], []
    for c in cols:
        k, uniques = pd.factorize(df[c], use_na_sentinel=False)
        codes.append(k.astype(np.int64))
        sizes.append(max(len(uniques), 1))
    if np.prod(np.array(sizes, dtype=float)) >= 2.0**62:
        return df.duplicated(subset=cols, keep="first").to_numpy()
    key = np.ravel_multi_index(codes, sizes) if codes else np.zeros(len(df), np.int64)
    return pd.Series(key).duplicated(keep="first").to_numpy()


def _py(x: object) -> object:
    """A numpy scalar as its Python value (for messages and keys); anything else as it is."""
    return x.item() if isinstance(x, np.generic) else x


class _Validator:
    """Column checks that report the first offending row."""

    def __init__(self, source: str, line_offset: int | None) -> None:
        self.source, self.line_offset = source, line_offset

    def fail(self, message: str, index: int | None = None, column: str | None = None) -> NoReturn:
        row = None if index is None else index + 1
        line = None if (index is None or self.line_offset is None) else index + 1 + self.line_offset
        raise RolloutTableError(self.source, message, row=row, column=column, line=line)

    def _first(self, mask: npt.ArrayLike) -> int:
        return int(np.flatnonzero(np.asarray(mask))[0])

    def strings(self, s: pd.Series, name: str, allow_null: bool) -> pd.Series:
        """A pandas string column (arrow-backed: fast to group and compare)."""
        null = s.isna().to_numpy()
        if not allow_null and null.any():
            self.fail("missing value", self._first(null), name)
        if not isinstance(s.dtype, pd.StringDtype):
            s = s.astype("str")  # numbers and other objects become their text; nulls stay null
        empty = (s.str.len() == 0).fillna(False).to_numpy()
        if not allow_null and empty.any():
            self.fail("empty string", self._first(empty), name)
        return s

    def booleans(self, s: pd.Series, name: str, allow_null: bool = False) -> pd.Series:
        if pd.api.types.is_bool_dtype(s) and not s.isna().any():
            return s.astype(bool)
        null = s.isna().to_numpy()
        if null.any() and not allow_null:
            self.fail("missing value (must be true or false)", self._first(null), name)
        out = np.zeros(len(s), dtype=bool)
        vals = s.to_numpy(dtype=object)
        for i, x in enumerate(vals):
            if null[i]:
                continue
            if isinstance(x, (bool, np.bool_)):
                out[i] = bool(x)
            elif isinstance(x, str) and x.strip().lower() in _TRUE:
                out[i] = True
            elif isinstance(x, str) and x.strip().lower() in _FALSE:
                out[i] = False
            else:
                self.fail(f"'{x}' is not a boolean (use true/false)", i, name)
        if allow_null and null.any():
            with_na = out.astype(object)
            with_na[null] = None
            return pd.Series(pd.array(with_na, dtype="boolean"), index=s.index)
        return pd.Series(out, index=s.index)

    def integers(self, s: pd.Series, name: str, allow_null: bool = False) -> pd.Series:
        """Exact 64-bit integers. Values beyond int64 (2^64-1 read as uint64, 1e30) would wrap
        or round and silently pair the wrong rollouts, so they are refused, as are non-finite
        values and, for values read as floating point, anything beyond 2^53 (where distinct
        integers round to the same float)."""
        null = s.isna().to_numpy()
        if null.any() and not allow_null:
            self.fail("missing value (must be an integer)", self._first(null), name)
        if pd.api.types.is_integer_dtype(s):
            if pd.api.types.is_unsigned_integer_dtype(s):
                big = (s > INT64_MAX).fillna(False).to_numpy()
                if big.any():
                    i = self._first(big)
                    self.fail(f"{s.iloc[i]} is out of range (integers up to {INT64_MAX})", i, name)
            return s.astype("Int64" if allow_null else "int64")
        if pd.api.types.is_object_dtype(s) or pd.api.types.is_string_dtype(s):
            return self._object_integers(s, name, null, allow_null)
        num = pd.to_numeric(s, errors="coerce")
        vals = num.to_numpy(dtype=float, na_value=np.nan)
        nonfinite = ~np.isfinite(vals) & ~null
        if nonfinite.any():
            i = self._first(nonfinite)
            self.fail(f"'{s.iloc[i]}' is not an integer", i, name)
        finite = np.where(null, 0.0, vals)
        big = np.abs(finite) >= FLOAT_EXACT_MAX
        if big.any():
            i = self._first(big)
            self.fail(f"{s.iloc[i]} is out of range (integers read as decimals must lie below "
                      f"2^53 = {FLOAT_EXACT_MAX:.0f}; write them without a decimal point)", i, name)
        frac = finite != np.round(finite)
        if frac.any():
            i = self._first(frac)
            self.fail(f"'{s.iloc[i]}' is not an integer", i, name)
        return num.round().astype("Int64" if (allow_null and null.any()) else "int64")

    def _object_integers(self, s: pd.Series, name: str, null: np.ndarray, allow_null: bool) -> pd.Series:
        """Integers from Python objects or text, converted exactly (no float round trip)."""
        out = np.zeros(len(s), dtype=np.int64)
        for i, x in enumerate(s.to_numpy(dtype=object)):
            if null[i]:
                continue
            v = _exact_int(x)
            if v is None:
                self.fail(f"'{x}' is not an integer", i, name)
            if not INT64_MIN <= v <= INT64_MAX:
                self.fail(f"{x} is out of range (integers from {INT64_MIN} to {INT64_MAX})", i, name)
            out[i] = v
        if allow_null and null.any():
            with_na = out.astype(object)
            with_na[null] = None
            return pd.Series(pd.array(with_na, dtype="Int64"), index=s.index)
        return pd.Series(out, index=s.index)

    def floats(self, s: pd.Series, name: str, finite: bool = False, low: float | None = None,
               high: float | None = None) -> pd.Series:
        """Floats (missing stays NaN); `finite` refuses +-inf, `low`/`high` bound the values."""
        if pd.api.types.is_float_dtype(s) or pd.api.types.is_integer_dtype(s):
            num = s.astype("float64")
        else:
            num = pd.to_numeric(s, errors="coerce")
            bad = num.isna().to_numpy() & ~s.isna().to_numpy()
            if bad.any():
                i = self._first(bad)
                self.fail(f"'{s.iloc[i]}' is not a number", i, name)
            num = num.astype("float64")
        vals = num.to_numpy(dtype=float, na_value=np.nan)
        if finite:
            inf = np.isinf(vals)
            if inf.any():
                i = self._first(inf)
                self.fail(f"{vals[i]} is not a finite number", i, name)
        for bound, off, word in ((low, vals < (low if low is not None else 0), ">="),
                                 (high, vals > (high if high is not None else 0), "<=")):
            if bound is not None and off.any():
                i = self._first(off)
                self.fail(f"{vals[i]:g} is out of range (must be {word} {bound:g})", i, name)
        return num

    def timestamps(self, s: pd.Series, name: str) -> pd.Series:
        """UTC timestamps; text must be ISO 8601 (no guessing of day/month order). The first
        unparsable row is reported as one line (pandas' own multi-line warning is silenced)."""
        if pd.api.types.is_datetime64_any_dtype(s):
            return s
        null = s.isna().to_numpy()
        with warnings.catch_warnings():
            warnings.simplefilter("ignore")
            try:
                out = pd.to_datetime(s, utc=True, format="ISO8601", errors="coerce")
            except (ValueError, TypeError, OverflowError):
                out = pd.Series(pd.NaT, index=s.index, dtype="datetime64[ns, UTC]")
        bad = out.isna().to_numpy() & ~null
        if bad.any():
            i = self._first(bad)
            self.fail(f"'{s.iloc[i]}' is not an ISO 8601 timestamp (e.g. 2025-01-31T14:05:00Z)", i, name)
        return out

    def milestone_lists(self, s: pd.Series) -> pd.Series:
        out: list[list[bool] | None] = []
        for i, x in enumerate(s.to_numpy(dtype=object)):
            if x is None or (isinstance(x, float) and np.isnan(x)):
                out.append(None)
                continue
            if isinstance(x, str):
                try:
                    x = json.loads(x.replace("True", "true").replace("False", "false"))
                except json.JSONDecodeError:
                    self.fail(f"'{x}' is not a list of booleans", i, "milestones")
            try:
                items = list(x)
            except TypeError:
                self.fail(f"'{x}' is not a list of booleans", i, "milestones")
            vals: list[bool] = []
            for it in items:
                if isinstance(it, (bool, np.bool_)) or (isinstance(it, (int, np.integer)) and it in (0, 1)):
                    vals.append(bool(it))
                else:
                    self.fail(f"milestone answer '{it}' is not a boolean", i, "milestones")
            out.append(vals)
        return pd.Series(out, index=s.index, dtype=object)

    def check_success_agrees(self, df: pd.DataFrame) -> None:
        """Warn (one line) where success contradicts task completion among ok rows: success with
        task_completion < 1, or failure with task_completion = 1. Not an error: a policy can
        succeed without a latched milestone (an object pushed into place without a grasp), and
        fail after reaching every milestone (the object dropped after the last one)."""
        if "task_completion" not in df.columns:
            return
        ok = (df["status"] == "ok").to_numpy()
        tc = df["task_completion"].to_numpy(dtype=float)
        success = df["success"].to_numpy(dtype=bool)
        for mask, what in ((ok & success & (tc < 1 - 1e-9), "success=true with task_completion < 1"),
                           (ok & ~success & (tc > 1 - 1e-9), "success=false with task_completion = 1")):
            if mask.any():
                i = self._first(mask)
                where = f"row {i + 1}" + (f" (line {i + 1 + self.line_offset})" if self.line_offset else "")
                warnings.warn(RolloutTableWarning(
                    f"{self.source}: {int(mask.sum())} row(s) with {what}, first {where}; "
                    "check the scoring (see docs/schema.md)"), stacklevel=2)

    def check_task_completion(self, df: pd.DataFrame) -> None:
        if "task_completion" in df.columns:
            tc = df["task_completion"].to_numpy(dtype=float)
        else:
            tc = np.full(len(df), np.nan)
        present = ~np.isnan(tc)
        outside = present & ((tc < 0) | (tc > 1))
        if outside.any():
            i = self._first(outside)
            self.fail(f"task_completion {tc[i]} outside [0, 1]", i, "task_completion")
        if "n_milestones" in df.columns:
            m = df["n_milestones"].to_numpy(dtype=float, na_value=np.nan)
            both = present & ~np.isnan(m)
            k = tc * np.where(both, m, 1)
            off = both & (np.abs(k - np.round(k)) > 1e-4 * np.maximum(m, 1))
            if off.any():
                i = self._first(off)
                self.fail(f"task_completion {tc[i]} is not a multiple of 1/n_milestones "
                          f"(n_milestones={int(m[i])})", i, "task_completion")
        if "milestones" in df.columns:
            ms = df["milestones"].to_numpy(dtype=object)
            nm = df["n_milestones"].to_numpy(dtype=float, na_value=np.nan) if "n_milestones" in df.columns else None
            for i, lst in enumerate(ms):
                if lst is None:
                    continue
                if nm is not None and not np.isnan(nm[i]) and len(lst) != int(nm[i]):
                    self.fail(f"{len(lst)} milestone answers but n_milestones={int(nm[i])}", i, "milestones")
                if present[i] and len(lst) and abs(sum(lst) / len(lst) - tc[i]) > 1e-6:
                    self.fail(f"task_completion {tc[i]} inconsistent with milestones "
                              f"({sum(lst)}/{len(lst)} reached)", i, "task_completion")


_INT_TEXT = re.compile(r"[+-]?\d+")
_FLOAT_TEXT = re.compile(r"[+-]?(\d+\.\d*|\.\d+|\d+)([eE][+-]?\d+)?")


def _exact_int(x: object) -> int | None:
    """The integer `x` stands for exactly, or None: ints, integral floats up to 2^53, and text
    holding an integer ("17", "17.0", "1e3"; "1e30" exactly, then refused by range)."""
    if isinstance(x, (bool, np.bool_)):
        return None
    if isinstance(x, (int, np.integer)):
        return int(x)
    if isinstance(x, (float, np.floating)):
        if not np.isfinite(x) or x != round(x) or np.abs(x) >= FLOAT_EXACT_MAX:
            return None
        return int(x)
    if isinstance(x, str):
        t = x.strip()
        if _INT_TEXT.fullmatch(t):
            return int(t)
        if _FLOAT_TEXT.fullmatch(t):
            from decimal import Decimal, InvalidOperation

            try:
                d = Decimal(t)
                if d == d.to_integral_value() and abs(d.adjusted()) < 40:
                    return int(d)
            except InvalidOperation:
                return None
    return None
