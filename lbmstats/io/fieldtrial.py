"""Import fieldtrial's CSV export of trials (docs/importers.md, section fieldtrial).

The export is written by fieldtrial's ``src/fieldtrial/io/csv.py`` (``write_trials_csv``, columns
``EXPORT_FIELDS``): trial_id, seq, block, replicate, condition, arm, status, attempt, stage_index,
success, termination, duration_s, failure_tags, operator, rig, session_id, started_at, origin,
invalid_reason, notes. ``status`` is ``completed`` or ``invalid``; ``success`` is ``True``,
``False`` or empty; fieldtrial's ``condition`` is a starting condition such as
``object=cup,slot=3`` (not lbmstats' nominal / distribution_shift); a blinded export holds blind
codes in ``arm``.

Pairing (statistical meaning of ``trial``), from fieldtrial's schedules
(``src/fieldtrial/design/schedule.py``): in a randomized complete block design each block is one
starting condition and replicate, and every arm runs once in it, so ``trial = block``. In a
crossover design (``crossover_rounds``) a block is a round in which one arm runs every condition,
and rounds 2c-1 and 2c form cycle c; the importer recognises it (every block holds one arm) and
pairs on (cycle, condition). Invalid trials become ``status=invalid`` (counted, not analysed).
"""

from __future__ import annotations

import csv
import os
from pathlib import Path
from typing import Sequence

import numpy as np
import pandas as pd

from lbmstats.errors import RolloutTableError
from lbmstats.io._common import ImportResult, open_csv

__all__ = ["REQUIRED", "read_fieldtrial", "read_fieldtrial_files"]

REQUIRED = ("trial_id", "block", "condition", "arm", "status", "success")
_STATUS = {"completed": "ok", "invalid": "invalid"}
# columns that map onto rollout-table columns; the others are kept under their own names
_RENAME = {"condition": "start_condition", "arm": "policy", "operator": "evaluator", "rig": "station"}


def read_fieldtrial(path: str | os.PathLike[str], task: str = "task") -> ImportResult:
    """One fieldtrial CSV export as a rollout table (one row per trial attempt).

    Parameters
    ----------
    path : str or os.PathLike
        A fieldtrial export (the columns of fieldtrial's EXPORT_FIELDS).
    task : str
        The task name of every row (a fieldtrial study evaluates one task).

    Returns
    -------
    ImportResult
        The rollout table and the notes to print about it.

    Raises
    ------
    RolloutTableError
        One line naming file, row (CSV line) and column.
    """
    source = str(path)
    with open_csv(path) as f:
        reader = csv.DictReader(f, strict=True)
        header = [h.strip() for h in (reader.fieldnames or [])]
        if not header:
            raise RolloutTableError(source, "empty file (no header)")
        missing = [c for c in REQUIRED if c not in header]
        if missing:
            raise RolloutTableError(source, f"not a fieldtrial export (unknown schema version?): missing "
                                    f"column(s) {', '.join(missing)}; expected the columns of "
                                    "fieldtrial's EXPORT_FIELDS", column=missing[0])
        records = []
        for row_no, raw in enumerate(reader, start=1):
            if None in raw:
                raise RolloutTableError(source, "more fields than the header", row=row_no, line=reader.line_num)
            records.append((row_no, reader.line_num, {k.strip(): (v or "").strip() for k, v in raw.items()}))
    if not records:
        raise RolloutTableError(source, "empty evaluation (no trials)")

    out = []
    for row_no, line, r in records:
        def fail(msg: str, col: str, row_no: int = row_no, line: int = line) -> RolloutTableError:
            return RolloutTableError(source, msg, row=row_no, column=col, line=line)

        for col in ("trial_id", "condition", "arm"):
            if not r[col]:
                raise fail("empty value", col)
        status = r["status"].lower()
        if status not in _STATUS:
            raise fail(f"unknown status '{r['status']}' (fieldtrial exports completed or invalid)", "status")
        try:
            block = int(r["block"])
        except ValueError:
            raise fail(f"'{r['block']}' is not an integer", "block") from None
        s = r["success"].lower()
        if s in ("true", "1"):
            success = True
        elif s in ("false", "0"):
            success = False
        elif s == "" and status == "invalid":
            success = False  # not analysed; the schema needs a value
        elif s == "":
            raise fail("empty on a completed trial", "success")
        else:
            raise fail(f"'{r['success']}' is not True or False", "success")
        rec = dict(r)
        rec.update(block=block, success=success, status=_STATUS[status])
        for col in ("stage_index", "seq", "replicate", "attempt"):
            if col in rec:
                v = rec[col]
                try:
                    rec[col] = None if v == "" else int(v)
                except ValueError:
                    raise fail(f"'{v}' is not an integer", col) from None
        if "duration_s" in rec:
            v = rec["duration_s"]
            try:
                rec["duration_s"] = np.nan if v == "" else float(v)
            except ValueError:
                raise fail(f"'{v}' is not a number", "duration_s") from None
        out.append(rec)
    df = pd.DataFrame(out)
    for col in ("stage_index", "seq", "replicate", "attempt"):
        if col in df.columns:
            df[col] = pd.array(df[col].tolist(), dtype="Int64")
    if "started_at" in df.columns:
        df["started_at"] = df["started_at"].replace("", None)
    df = df.rename(columns=_RENAME)
    df["task"] = task
    df["domain"] = "real"
    df["condition"] = "nominal"

    arms_per_block = df.groupby("block")["policy"].nunique()
    crossover = df["policy"].nunique() > 1 and bool((arms_per_block == 1).all())
    if crossover:
        cycle = (df["block"] + 1) // 2
        keys = pd.MultiIndex.from_arrays([cycle, df["start_condition"]])
        df["trial"] = pd.factorize(keys, sort=True)[0].astype(np.int64)
        df["cycle"] = cycle
        note = f"{source}: crossover rounds (one arm per block): paired on (cycle, condition)"
    else:
        df["trial"] = df["block"].astype(np.int64)
        note = f"{source}: randomized blocks: paired on block (one starting condition and replicate)"
    invalid = int((df["status"] == "invalid").sum())
    notes = [note] + ([f"{source}: {invalid} invalid trial(s) kept as status=invalid (not analysed)"]
                      if invalid else [])
    return ImportResult(df, notes=notes)


def read_fieldtrial_files(paths: Sequence[Path], task: str = "task") -> ImportResult:
    """Several fieldtrial exports as one rollout table.

    Parameters
    ----------
    paths : sequence of Path
        The exports.
    task : str
        The task name of every file's rows (one study per task).

    Returns
    -------
    ImportResult
        The concatenated table and all files' notes.

    Raises
    ------
    RolloutTableError
        As `read_fieldtrial`, for the first bad file.
    """
    parts = [read_fieldtrial(p, task=task) for p in paths]
    df = pd.concat([r.df for r in parts], ignore_index=True)
    return ImportResult(df, notes=[n for r in parts for n in r.notes])
