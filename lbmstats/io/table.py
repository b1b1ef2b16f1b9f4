"""Import any CSV or JSON Lines table with a column mapping (docs/importers.md, section table).

``--map success=is_success,policy=ckpt`` renames the file's columns to the rollout schema's
(docs/schema.md); other columns are kept as they are. Outcomes must be true/false unless the user
names the file's encoding with ``--outcomes SUCCESS/FAILURE`` (``1/0``, ``True/False``,
``success/failure``; several spellings with ``|``, e.g. ``success|ok/failure|fail``): the
importer never guesses what ``0`` means.

Pairing: as the schema says, rows of different policies with the same (group, task, trial) are a
pair; a table without a ``trial`` column pairs rows by order of appearance within
(domain, condition, policy, task), which the importer reports.
"""

from __future__ import annotations

import os
from pathlib import Path
from typing import NoReturn, Sequence

import numpy as np
import pandas as pd

from lbmstats.errors import RolloutTableError, UserError
from lbmstats.io._common import ImportResult
from lbmstats.schema import BY_NAME, validate_rollouts

__all__ = ["parse_map", "parse_outcomes", "read_table", "read_table_files"]

_HINT_VALUES = {"0", "1", "success", "failure", "succeeded", "failed", "fail", "ok", "pass"}


def parse_map(spec: str | None) -> dict[str, str]:
    """The --map option: ``success=is_success,policy=ckpt`` -> {"is_success": "success", "ckpt": "policy"}.

    Parameters
    ----------
    spec : str or None
        Comma-separated ``schema_column=file_column`` pairs; None or empty for no renaming.

    Returns
    -------
    dict of str to str
        File column -> rollout-table column.

    Raises
    ------
    UserError
        A pair is malformed, names an unknown schema column, or maps a column twice.
    """
    mapping: dict[str, str] = {}
    if not spec:
        return mapping
    for part in spec.split(","):
        target, sep, column = (x.strip() for x in part.partition("="))
        if not sep or not target or not column:
            raise UserError(f"--map: expected schema_column=file_column, got '{part.strip()}'")
        if target not in BY_NAME:
            raise UserError(f"--map: '{target}' is not a rollout-table column (see docs/schema.md: "
                            f"{', '.join(BY_NAME)})")
        if column in mapping:
            raise UserError(f"--map: file column '{column}' is mapped twice")
        if target in mapping.values():
            raise UserError(f"--map: '{target}' is mapped twice")
        mapping[column] = target
    return mapping


def parse_outcomes(spec: str | None) -> tuple[set[str], set[str]] | None:
    """The --outcomes option: ``1/0`` -> ({"1"}, {"0"}); ``success|ok/failure`` -> ({"success", "ok"}, {"failure"}).

    Parameters
    ----------
    spec : str or None
        ``SUCCESS/FAILURE``, each side a ``|``-separated list of values (case-insensitive).

    Returns
    -------
    tuple of (set of str, set of str) or None
        The lower-cased success values and failure values; None when `spec` is None (outcomes
        must then be true/false).

    Raises
    ------
    UserError
        A side is empty, there is no ``/``, or a value is on both sides.
    """
    if spec is None:
        return None
    yes, sep, no = spec.partition("/")
    pos = {x.strip().lower() for x in yes.split("|") if x.strip()}
    neg = {x.strip().lower() for x in no.split("|") if x.strip()}
    if not sep or not pos or not neg:
        raise UserError(f"--outcomes: expected SUCCESS/FAILURE (e.g. 1/0, True/False, success/failure), got '{spec}'")
    if pos & neg:
        raise UserError(f"--outcomes: '{sorted(pos & neg)[0]}' is both a success and a failure value")
    return pos, neg


def read_table(path: str | os.PathLike[str], mapping: dict[str, str] | None = None,
               outcomes: tuple[set[str], set[str]] | None = None, policy: str | None = None,
               group_by: Sequence[str] | None = None) -> ImportResult:
    """A CSV or JSON Lines file as a validated rollout table (`lbmstats.schema.validate_rollouts`).

    Parameters
    ----------
    path : str or os.PathLike
        A .csv or .jsonl/.ndjson file, one row per rollout.
    mapping : dict of str to str or None
        File column -> rollout-table column, from `parse_map`.
    outcomes : tuple of (set of str, set of str) or None
        Success and failure values of the success column, from `parse_outcomes`; None accepts
        only true/false.
    policy : str or None
        The policy label of every row, for a file without a policy column.
    group_by : sequence of str or None
        The outer grouping the table must be valid for (default domain, condition).

    Returns
    -------
    ImportResult
        The validated table, and a note when rows pair by order (no trial column).

    Raises
    ------
    RolloutTableError
        One line naming file, row (and CSV line) and column.
    """
    source = str(path)
    p = Path(path)
    if not p.is_file():
        raise RolloutTableError(source, "no such file")
    suffix = p.suffix.lower()
    line_offset = 0
    try:
        if suffix == ".csv":
            df = pd.read_csv(p, dtype=str, keep_default_na=False, na_values=[""], encoding="utf-8-sig")
            line_offset = 1
        elif suffix in (".jsonl", ".ndjson"):
            df = pd.read_json(p, lines=True, dtype=False)
        else:
            raise RolloutTableError(source, f"unknown file type '{suffix}' (use .csv or .jsonl)")
    except RolloutTableError:
        raise
    except pd.errors.EmptyDataError:
        raise RolloutTableError(source, "empty file") from None
    except (ValueError, OSError, pd.errors.ParserError, UnicodeDecodeError) as e:
        first = str(e).strip().splitlines()[0] if str(e).strip() else type(e).__name__
        raise RolloutTableError(source, f"cannot read: {first}") from None
    if len(df) == 0:
        raise RolloutTableError(source, "empty evaluation (no rows)")
    mapping = mapping or {}
    for column, target in mapping.items():
        if column not in df.columns:
            raise RolloutTableError(source, f"--map {target}={column}: no such column (have: "
                                    f"{', '.join(map(str, df.columns))})", column=column)
        if target in df.columns and target not in mapping:
            raise RolloutTableError(source, f"--map {target}={column}: the file already has a column "
                                    f"'{target}'; map or drop it", column=target)
    df = df.rename(columns=mapping)
    notes = []
    if policy is not None:
        if "policy" in df.columns:
            raise RolloutTableError(source, "--policy given but the file has a policy column", column="policy")
        df["policy"] = policy
    if "success" not in df.columns:
        raise RolloutTableError(source, "missing required column (map one with --map success=COLUMN)",
                                column="success")
    df["success"] = _outcomes(df["success"], outcomes, source, line_offset)
    if "trial" not in df.columns:
        notes.append(f"{source}: no trial column: rows pair by order within (group, policy, task)")
    df = validate_rollouts(df, source=source, group_by=group_by, line_offset=line_offset or None)
    return ImportResult(df, notes=notes)


def _outcomes(s: pd.Series, outcomes: tuple[set[str], set[str]] | None, source: str,
              line_offset: int) -> pd.Series:
    def fail(i: int, msg: str) -> NoReturn:
        row = i + 1
        raise RolloutTableError(source, msg, row=row, column="success",
                                line=row + line_offset if line_offset else None)

    vals = s.to_numpy(dtype=object)
    out = np.zeros(len(vals), dtype=bool)
    for i, x in enumerate(vals):
        if x is None or (isinstance(x, float) and np.isnan(x)):
            fail(i, "missing value")
        text = str(x).strip().lower()
        if outcomes is None:
            if isinstance(x, (bool, np.bool_)) or text in ("true", "false"):
                out[i] = text == "true"
                continue
            hint = ("; if the file encodes outcomes like this, say how with --outcomes SUCCESS/FAILURE "
                    "(e.g. --outcomes 1/0 or --outcomes success/failure)") if text in _HINT_VALUES else ""
            fail(i, f"'{x}' is not true or false{hint}")
        pos, neg = outcomes
        if text in pos:
            out[i] = True
        elif text in neg:
            out[i] = False
        else:
            fail(i, f"'{x}' is neither a success ({'|'.join(sorted(pos))}) nor a failure "
                    f"({'|'.join(sorted(neg))}) value of --outcomes")
    return pd.Series(out, index=s.index)


def read_table_files(paths: Sequence[Path], mapping: dict[str, str] | None = None,
                     outcomes: tuple[set[str], set[str]] | None = None,
                     policies: Sequence[str] | None = None, group_by: Sequence[str] | None = None) -> ImportResult:
    """Several files as one rollout table.

    Parameters
    ----------
    paths : sequence of Path
        The files, in command-line order.
    mapping, outcomes, group_by
        As in `read_table`, the same for every file.
    policies : sequence of str or None
        One policy label per file, for files without a policy column.

    Returns
    -------
    ImportResult
        The concatenated table and all files' notes.

    Raises
    ------
    RolloutTableError, UserError
        As `read_table`; UserError when the labels do not match the files.
    """
    if policies and len(policies) != len(paths):
        raise UserError(f"--policy was given {len(policies)} time(s) for {len(paths)} file(s): "
                        "give one --policy per file, in the same order")
    parts = [read_table(p, mapping, outcomes, policies[i] if policies else None, group_by)
             for i, p in enumerate(paths)]
    df = pd.concat([r.df for r in parts], ignore_index=True)
    return ImportResult(df, notes=[n for r in parts for n in r.notes])
