"""Importers: evaluation results of other tools as rollout tables (docs/importers.md).

One module per format, each documenting the source file of its schema and how it pairs trials:

* `lbmstats.io.dryad` - the LBM paper's per-rollout CSVs on Dryad;
* `lbmstats.io.lerobot` - LeRobot's ``eval_info.json``;
* `lbmstats.io.lbm_eval` - TRI lbm_eval's ``results-*.json``;
* `lbmstats.io.fieldtrial` - fieldtrial's CSV export;
* `lbmstats.io.table` - any CSV / JSON Lines with a column mapping.

`lbmstats.io.cli` is the `lbmstats import` command group. Modules are imported on use.
"""

from __future__ import annotations

import json
import os
from pathlib import Path

FORMATS = ("dryad", "lerobot", "lbm_eval", "fieldtrial", "table")


def sniff(path: str | os.PathLike[str]) -> str | None:
    """The importer a file looks like it needs (dryad, lerobot, lbm_eval, fieldtrial), or None.

    Reads only the first line of a CSV, or the top-level keys of a JSON file; never raises.

    Parameters
    ----------
    path : str or os.PathLike
        The file to look at (.csv or .json; any other suffix gives None).

    Returns
    -------
    str or None
        The name of the `lbmstats import` format, or None when no format matches or the file
        cannot be read (JSON files over 512 MiB are not read).
    """
    p = Path(path)
    suffix = p.suffix.lower()
    try:
        if suffix == ".csv":
            from lbmstats.io.dryad import looks_like_dryad
            from lbmstats.io.fieldtrial import REQUIRED

            if looks_like_dryad(p):
                return "dryad"
            with open(p, encoding="utf-8-sig") as f:
                header = {h.strip() for h in f.readline().split(",")}
            return "fieldtrial" if set(REQUIRED) <= header else None
        if suffix == ".json":
            if p.stat().st_size > 512 * 1024 * 1024:
                return None
            data = json.loads(p.read_text(encoding="utf-8-sig"))
            if isinstance(data, dict):
                if "per_episode" in data or "per_task" in data:
                    return "lerobot"
                if "evaluations" in data:
                    return "lbm_eval"
    except (OSError, ValueError, UnicodeDecodeError):
        return None
    return None
