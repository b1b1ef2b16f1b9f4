"""CSV cells that are safe to open in a spreadsheet (no formula injection).

A spreadsheet runs a cell as a formula when its text starts with `=`, `+`, `-` or `@` (and some
also after a leading tab or carriage return). A policy named `=HYPERLINK("http://…")` in a CSV
export would run when the file is opened. The rule, applied to every CSV lbmstats writes
(`compare --format csv`, `qa --corrections`, `import dryad --letters`):

- a *text* cell that starts with `=`, `+`, `-`, `@`, a tab or a carriage return gets a leading
  apostrophe (`'=cmd…`), which spreadsheets show as text and do not run;
- except a text cell that is a plain decimal number (`-0.5`, `+3`, `-1e-3`): a spreadsheet reads
  it as that number, not as a formula, so it is kept;
- numeric, boolean and missing cells are never changed (a float column with -0.5 stays -0.5).

A reader that wants the original text back strips one leading apostrophe from text cells that
start with `'` followed by one of the characters above.
"""

from __future__ import annotations

import re

import pandas as pd

FORMULA_STARTS = ("=", "+", "-", "@", "\t", "\r")
_NUMBER = re.compile(r"[+-]?(\d+(\.\d*)?|\.\d+)([eE][+-]?\d+)?")


def guard_cell(value: object) -> object:
    """`value`, with a leading apostrophe if it is text a spreadsheet would run as a formula.

    Parameters
    ----------
    value : object
        A cell value.

    Returns
    -------
    object
        The value unchanged, or the guarded string (text starting with a formula character that
        is not a number).
    """
    if isinstance(value, str) and value.startswith(FORMULA_STARTS) and not _NUMBER.fullmatch(value):
        return "'" + value
    return value


def guard_frame(df: pd.DataFrame) -> pd.DataFrame:
    """A copy of `df` whose text cells (and text column names) are guarded; other columns untouched.

    Parameters
    ----------
    df : pandas.DataFrame
        A table about to be written as CSV.

    Returns
    -------
    pandas.DataFrame
        The guarded copy (column dtypes kept).
    """
    out = df.copy()
    for name in out.columns:
        col = out[name]
        if pd.api.types.is_object_dtype(col) or pd.api.types.is_string_dtype(col):
            out[name] = col.map(guard_cell).astype(col.dtype if not pd.api.types.is_object_dtype(col)
                                                   else object)
    out.columns = [guard_cell(c) for c in out.columns]
    return out
