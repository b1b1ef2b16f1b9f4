"""Pair one run's finetuned policies with another run's single-task policies (docs/miniature.md, v4).

Usage: python scripts/miniature_swap_baseline.py RUN_TABLE BASELINE_TABLE [BASELINE_TABLE ...] -o OUT_TABLE

Writes OUT_TABLE (a rollout table) from RUN_TABLE's `finetuned_<pct>` rows and the
`single_task_<pct>` rows of the BASELINE_TABLEs, for the targets (tasks) that RUN_TABLE has (other
names, e.g. a second training seed's `single_task_100_seed1`, are left out). Rows pair only when both runs
evaluated the same trials (the same campaign seed, trials and conditions, and task version): the
script refuses tables in which any policy's (domain, task, condition, trial, seed) set differs from
the others', a trial repeats, a rollout is not ok, or the task versions or data fractions differ,
so every finetuned rollout keeps its single-task partner (exit code 2, one line). Then run step 6 of
scripts/lbm_miniature.sh on OUT_TABLE's folder (`lbmstats compare`, `miniature_figures.py`).
"""

from __future__ import annotations

import re
import sys
from pathlib import Path

import pandas as pd

from lbmstats.errors import UserError
from lbmstats.schema import read_rollouts, write_rollouts

ROLLOUT_KEY = ["policy", "domain", "task", "condition", "trial"]  # one rollout per policy and trial
TRIAL_KEY = ["domain", "task", "condition", "trial", "seed"]  # `lbmstats compare` pairs rows by trial
FINETUNED, SINGLE_TASK = re.compile(r"finetuned_\d+"), re.compile(r"single_task_\d+")


def _check_side(df: pd.DataFrame, side: str) -> set[tuple[object, ...]]:
    """The trials that every policy of one side ran (all policies must have run the same ones, once
    each, with status ok): the set of (domain, task, condition, trial, seed)."""
    if "task_version" not in df.columns:
        raise ValueError(f"the {side} rows have no task_version column; rows of unknown version do not pair")
    if (df["status"] != "ok").any():
        raise ValueError(f"the {side} rows include rollouts whose status is not ok; they would leave pairs out")
    if df.duplicated(ROLLOUT_KEY).any():
        raise ValueError(f"a {side} policy has two rollouts of one trial (the same table given twice?)")
    trials = None
    for policy, g in df.groupby("policy", sort=True):
        these = set(map(tuple, g[TRIAL_KEY].itertuples(index=False)))
        if trials is not None and these != trials:
            raise ValueError(f"the {side} policy {policy} did not run the same trials as the others")
        trials = these
    return trials or set()


def swap_baseline(run: pd.DataFrame, baselines: list[pd.DataFrame]) -> pd.DataFrame:
    """The finetuned rows of `run` with the single-task rows of `baselines` on `run`'s tasks.

    Every policy on both sides must have run exactly the same trials (domain, task, condition,
    trial index and trial seed), once each, with status ok, and both sides the same task version
    and the same data fractions, so that every finetuned rollout keeps its single-task partner.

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
        When a side has no rows, a policy's trials differ from the others' or repeat, a rollout is
        not ok, the task versions or the data fractions differ.
    """
    finetuned = run[run["policy"].astype(str).str.fullmatch(FINETUNED)]
    if finetuned.empty:
        raise ValueError("the run table has no finetuned_<pct> rows")
    base = pd.concat(baselines, ignore_index=True)
    single = base[base["policy"].astype(str).str.fullmatch(SINGLE_TASK)
                  & base["task"].isin(set(finetuned["task"]))]
    if single.empty:
        raise ValueError("the baseline tables have no single_task_<pct> rows of the run's tasks "
                         f"({', '.join(sorted(map(str, set(finetuned['task']))))})")
    if _check_side(finetuned, "run") != _check_side(single, "baseline"):
        raise ValueError("the run and the baseline evaluated different trials (task, condition, trial, seed); "
                         "their rows would not pair")
    versions = set(finetuned["task_version"]) | set(single["task_version"])
    if len(versions) != 1:
        raise ValueError(f"the tables hold task versions {sorted(map(str, versions))}; rows of "
                         "different versions do not pair")
    ft_pcts = set(finetuned["policy"].astype(str).str.removeprefix("finetuned_").astype(int))
    st_pcts = set(single["policy"].astype(str).str.removeprefix("single_task_").astype(int))
    if ft_pcts != st_pcts:
        raise ValueError(f"the run's finetuned fractions {sorted(ft_pcts)} are not the baseline's "
                         f"single-task fractions {sorted(st_pcts)}")
    return pd.concat([finetuned, single], ignore_index=True)


def main(argv: list[str]) -> int:
    if "-o" not in argv or argv.index("-o") != len(argv) - 2 or len(argv) < 4:
        print(__doc__.split("\n\n")[1], file=sys.stderr)
        return 2
    out = argv[-1]
    run_path, *base_paths = argv[:-2]
    try:
        table = swap_baseline(read_rollouts(run_path), [read_rollouts(p) for p in base_paths])
        Path(out).parent.mkdir(parents=True, exist_ok=True)
        write_rollouts(table, out)
    except (ValueError, UserError) as e:  # RolloutTableError (a bad table) is both
        print(f"miniature_swap_baseline: error: {e}", file=sys.stderr)
        return 2
    print(f"wrote {len(table)} rows ({table['policy'].nunique()} policies) to {out}")
    return 0


if __name__ == "__main__":
    sys.exit(main(sys.argv[1:]))
