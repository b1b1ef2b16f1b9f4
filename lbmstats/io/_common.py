"""What the importers share: located errors, JSON loading, policy labels and the import result."""

from __future__ import annotations

import csv
import json
import math
import os
from collections.abc import Iterator
from contextlib import contextmanager
from dataclasses import dataclass, field
from io import TextIOWrapper
from pathlib import Path
from typing import Any, Callable, Sequence

import pandas as pd

from lbmstats.errors import RolloutTableError, UserError


class RecordError(UserError, ValueError):
    """Bad input in a record of a JSON file, located by file, record and field (one line)."""

    def __init__(self, source: str, message: str, record: str | None = None, field: str | None = None):
        self.source, self.record, self.field = source, record, field
        where = [source]
        if record is not None:
            where.append(f"record {record}")
        if field is not None:
            where.append(f"field '{field}'")
        super().__init__(": ".join([", ".join(where), " ".join(str(message).split())]))


@dataclass
class ImportResult:
    """A rollout table built from one or more files, and what the user should be told about it.

    group_by: the outer grouping under which the table is valid (the `--by` of `compare`).
    notes: one-line facts about the import (pairing, pending or dropped entries) to print.
    """

    df: pd.DataFrame
    group_by: list[str] = field(default_factory=lambda: ["domain", "condition"])
    notes: list[str] = field(default_factory=list)


def load_json(path: str | os.PathLike[str]) -> Any:
    """The parsed JSON of a file.

    Parameters
    ----------
    path : str or os.PathLike
        A JSON file (UTF-8; a byte-order mark is skipped).

    Returns
    -------
    Any
        The decoded top-level value.

    Raises
    ------
    RecordError
        No such file, empty, not UTF-8, or not JSON (with line and column).
    """
    source = str(path)
    p = Path(path)
    if not p.is_file():
        raise RecordError(source, "no such file")
    try:
        text = p.read_text(encoding="utf-8-sig")
    except UnicodeDecodeError as e:
        raise RecordError(source, f"not UTF-8 text (byte {e.start})") from None
    if not text.strip():
        raise RecordError(source, "empty file")
    try:
        return json.loads(text)
    except json.JSONDecodeError as e:
        raise RecordError(source, f"not JSON: {e.msg} (line {e.lineno}, column {e.colno})") from None


def policy_labels(paths: Sequence[Path], policies: Sequence[str] | None) -> list[str]:
    """One policy label per file: --policy in file order, else the name of the file's folder.

    Evaluation tools write one output folder per run (LeRobot's ``outputs/eval/.../<job>``,
    lbm_eval's ``--output_dir``), so the folder names the policy unless the user says otherwise.

    Parameters
    ----------
    paths : sequence of Path
        The input files, in command-line order.
    policies : sequence of str or None
        The --policy labels, one per file, or None/empty for the folder names.

    Returns
    -------
    list of str
        The policy label of each file (stripped), in file order.

    Raises
    ------
    UserError
        The number of labels differs from the number of files, or a label is empty.
    """
    if policies:
        if len(policies) != len(paths):
            raise UserError(f"--policy was given {len(policies)} time(s) for {len(paths)} file(s): "
                            "give one --policy per file, in the same order")
        labels = [p.strip() for p in policies]
        if any(not p for p in labels):
            raise UserError("--policy: empty label")
        return labels
    labels = [Path(p).resolve().parent.name or str(p) for p in paths]
    return labels


def is_int(x: Any) -> bool:
    """Whether `x` is a JSON integer (an int that is not a bool).

    Parameters
    ----------
    x : Any
        A decoded JSON value.

    Returns
    -------
    bool
        True for int values other than True/False.
    """
    return isinstance(x, int) and not isinstance(x, bool)


def is_number(x: Any) -> bool:
    """Whether `x` is a finite JSON number (int or float, not a bool, not NaN or infinite).

    Parameters
    ----------
    x : Any
        A decoded JSON value.

    Returns
    -------
    bool
        True for finite int or float values other than True/False.
    """
    return (isinstance(x, (int, float)) and not isinstance(x, bool)
            and math.isfinite(float(x)))


def require(obj: dict[str, Any], key: str, check: Callable[[Any], bool], what: str, source: str,
            record: str) -> Any:
    """obj[key], which must pass `check`; a located RecordError naming the field otherwise.

    Parameters
    ----------
    obj : dict
        A JSON object (one record of the file).
    key : str
        The field to read.
    check : callable
        Predicate the value must satisfy.
    what : str
        What the value should be, for the error message ("a non-negative integer").
    source : str
        The file, for the error message.
    record : str
        The record's location in the file (``evaluations[3]``), for the error message.

    Returns
    -------
    Any
        The value of the field.

    Raises
    ------
    RecordError
        The field is missing or its value fails `check`.
    """
    if key not in obj:
        raise RecordError(source, "missing", record, key)
    value = obj[key]
    if not check(value):
        raise RecordError(source, f"{_short(value)} is not {what}", record, key)
    return value


def _short(x: Any, limit: int = 40) -> str:
    s = json.dumps(x) if not isinstance(x, str) else repr(x)
    return s if len(s) <= limit else s[:limit] + "..."


@contextmanager
def open_csv(path: str | os.PathLike[str]) -> Iterator[TextIOWrapper]:
    """A CSV export opened as text (UTF-8, a byte-order mark skipped, newlines left to csv).

    Parameters
    ----------
    path : str or os.PathLike
        The CSV file.

    Returns
    -------
    Iterator of TextIOWrapper
        A context manager yielding the open file.

    Raises
    ------
    RolloutTableError
        A missing file, bytes that are not UTF-8 and malformed CSV (csv.Error, from a reader with
        strict=True) are each one line naming the file, raised by the `with`.
    """
    source = str(path)
    p = Path(path)
    if not p.is_file():
        raise RolloutTableError(source, "no such file")
    try:
        with open(p, newline="", encoding="utf-8-sig") as f:
            yield f
    except UnicodeDecodeError as e:
        raise RolloutTableError(source, f"not UTF-8 text (byte {e.start})") from None
    except csv.Error as e:
        raise RolloutTableError(source, f"malformed CSV: {e}") from None
