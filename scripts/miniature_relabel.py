"""One kind of policy from several runs in one table, each run's names prefixed: for a paired
`lbmstats compare` of two runs' single-task (or finetuned) policies on the same trials
(docs/miniature.md: v3's compare_finetuned_v2_v3.txt, v4's compare_single_task_v2_v4.txt).

Usage: python scripts/miniature_relabel.py KIND OUT_TABLE PREFIX=TABLE [PREFIX=TABLE ...]

KIND is `finetuned` or `single_task`; the rows of policies named KIND_<pct> of each TABLE become
PREFIX_KIND_<pct>. Then `lbmstats compare OUT_TABLE --by domain,condition,data_fraction`.
"""

from __future__ import annotations

import sys

import pandas as pd

from lbmstats.errors import UserError
from lbmstats.schema import read_rollouts, write_rollouts


def relabel(kind: str, runs: list[tuple[str, pd.DataFrame]]) -> pd.DataFrame:
    """The KIND_<pct> rows of every run, renamed PREFIX_KIND_<pct>.

    Parameters
    ----------
    kind : str
        "finetuned" or "single_task".
    runs : list of (str, pandas.DataFrame)
        (prefix, rollout table) per run.

    Returns
    -------
    pandas.DataFrame
        The renamed rows of all runs.

    Raises
    ------
    ValueError
        When the kind is unknown, prefixes repeat, or a run has no rows of the kind.
    """
    if kind not in ("finetuned", "single_task"):
        raise ValueError(f"KIND must be finetuned or single_task, got {kind!r}")
    if len({p for p, _ in runs}) != len(runs):
        raise ValueError("each run needs its own prefix")
    parts = []
    for prefix, df in runs:
        rows = df[df["policy"].astype(str).str.fullmatch(rf"{kind}_\d+")].copy()
        if rows.empty:
            raise ValueError(f"run {prefix!r} has no {kind}_<pct> rows")
        rows["policy"] = prefix + "_" + rows["policy"].astype(str)
        parts.append(rows)
    return pd.concat(parts, ignore_index=True)


def main(argv: list[str]) -> int:
    if len(argv) < 3 or not all("=" in a for a in argv[2:]):
        print(__doc__.split("\n\n")[1], file=sys.stderr)
        return 2
    kind, out = argv[0], argv[1]
    try:
        by_prefix: dict[str, list[pd.DataFrame]] = {}
        for arg in argv[2:]:
            prefix, path = arg.split("=", 1)
            by_prefix.setdefault(prefix, []).append(read_rollouts(path))
        runs = [(p, pd.concat(t, ignore_index=True)) for p, t in by_prefix.items()]
        table = relabel(kind, runs)
        write_rollouts(table, out)
    except (ValueError, UserError) as e:
        print(f"miniature_relabel: error: {e}", file=sys.stderr)
        return 2
    print(f"wrote {len(table)} rows ({table['policy'].nunique()} policies) to {out}")
    return 0


if __name__ == "__main__":
    sys.exit(main(sys.argv[1:]))
