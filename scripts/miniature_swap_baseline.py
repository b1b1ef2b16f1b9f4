"""Pair one run's finetuned policies with another run's single-task policies (docs/miniature.md, v4).

Usage: python scripts/miniature_swap_baseline.py RUN_TABLE BASELINE_TABLE [BASELINE_TABLE ...] -o OUT_TABLE

Writes OUT_TABLE (a rollout table) from RUN_TABLE's `finetuned_<pct>` rows and the
`single_task_<pct>` rows of the BASELINE_TABLEs, for the targets (tasks) that RUN_TABLE has (other
names, e.g. a second training seed's `single_task_100_seed1`, are left out). Rows pair only when both runs
evaluated the same trials (the same campaign seed, trials and conditions, and task version): the
script refuses tables whose (task, condition, trial seed) sets differ, or whose task versions
differ, so every finetuned rollout keeps its single-task partner. Then run step 6 of
scripts/lbm_miniature.sh on OUT_TABLE's folder (`lbmstats compare`, `miniature_figures.py`).
"""

from __future__ import annotations

import re
import sys
from pathlib import Path

import pandas as pd

from lbmstats.schema import read_rollouts, write_rollouts

TRIAL_KEY = ["task", "condition", "seed"]
FINETUNED, SINGLE_TASK = re.compile(r"finetuned_\d+"), re.compile(r"single_task_\d+")


def _trials(df: pd.DataFrame) -> set[tuple[object, ...]]:
    return set(map(tuple, df[TRIAL_KEY].drop_duplicates().itertuples(index=False)))


def swap_baseline(run: pd.DataFrame, baselines: list[pd.DataFrame]) -> pd.DataFrame:
    """The finetuned rows of `run` with the single-task rows of `baselines` on `run`'s tasks.

    Parameters
    ----------
    run : pandas.DataFrame
        A campaign with policies named finetuned_<pct> (and single_task_<pct>, dropped).
    baselines : list of pandas.DataFrame
        Campaigns whose single_task_<pct> rows replace `run`'s.

    Returns
    -------
    pandas.DataFrame
        The combined rows, finetuned first.

    Raises
    ------
    ValueError
        When a table has no rows of a kind, a baseline policy has two rollouts of a trial, or the
        two sides did not evaluate the same trials or task versions.
    """
    finetuned = run[run["policy"].astype(str).str.fullmatch(FINETUNED)]
    if finetuned.empty:
        raise ValueError("the run table has no finetuned_* rows")
    base = pd.concat(baselines, ignore_index=True)
    single = base[base["policy"].astype(str).str.fullmatch(SINGLE_TASK)
                  & base["task"].isin(set(finetuned["task"]))]
    if single.empty:
        raise ValueError("the baseline tables have no single_task_* rows of the run's tasks "
                         f"({', '.join(sorted(map(str, set(finetuned['task']))))})")
    if single.duplicated(["policy", *TRIAL_KEY]).any():
        raise ValueError("a single-task policy has two rollouts of one trial (the same table given twice?)")
    if _trials(finetuned) != _trials(single):
        raise ValueError("the run and the baseline evaluated different trials (task, condition, seed); "
                         "their rows would not pair")
    if "task_version" in run.columns:
        versions = set(finetuned["task_version"]) | set(single.get("task_version", pd.Series(dtype=object)))
        if len(versions) != 1:
            raise ValueError(f"the tables hold task versions {sorted(map(str, versions))}; rows of "
                             "different versions do not pair")
    return pd.concat([finetuned, single], ignore_index=True)


def main(argv: list[str]) -> int:
    if "-o" not in argv or argv.index("-o") != len(argv) - 2 or len(argv) < 4:
        print(__doc__.split("\n\n")[1], file=sys.stderr)
        return 2
    out = argv[-1]
    run_path, *base_paths = argv[:-2]
    try:
        table = swap_baseline(read_rollouts(run_path), [read_rollouts(p) for p in base_paths])
    except ValueError as e:
        print(f"miniature_swap_baseline: error: {e}", file=sys.stderr)
        return 2
    Path(out).parent.mkdir(parents=True, exist_ok=True)
    write_rollouts(table, out)
    print(f"wrote {len(table)} rows ({table['policy'].nunique()} policies) to {out}")
    return 0


if __name__ == "__main__":
    sys.exit(main(sys.argv[1:]))
