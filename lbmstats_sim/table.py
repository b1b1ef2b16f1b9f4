"""Rollout-table rows of a campaign: column order, dtypes, the determinism columns, the predicate sidecar.

The schema columns and their order come from `lbmstats.schema.COLUMNS` (the contract); a backend's
own columns follow them.
"""
from __future__ import annotations

import os
from pathlib import Path

import pandas as pd

from lbmstats.schema import COLUMNS

# backend columns after the schema's (the station's, then the Gymnasium backend's); others follow
SIM_COLUMNS = ("scenario", "seed", "terminated_by", "sim_time_s", "wall_time_s", "mujoco_version", "config_hash",
               "instruction", "milestone_names", "milestone_steps", "first_motion_step", "mj_warnings",
               "env_id", "steps", "total_reward", "gymnasium_version", "error")
ORDER = [c.name for c in COLUMNS] + list(SIM_COLUMNS)
# station columns compared for determinism (everything except wall-clock measurements)
OUTCOME_COLUMNS = ("policy", "task", "trial", "condition", "success", "task_completion", "milestones",
                   "milestone_steps", "status", "duration_s", "terminated_by", "seed", "first_motion_step",
                   "instruction", "mj_warnings", "config_hash", "task_version")
PRED_COLUMNS = ["policy", "task", "condition", "trial", "step", "milestones_now"]


def finalize(df: pd.DataFrame) -> pd.DataFrame:
    """Column order (schema first) and dtypes of the rollout table.

    Parameters
    ----------
    df : pandas.DataFrame
        Rows as the backends build them.

    Returns
    -------
    pandas.DataFrame
        A copy with ORDER's columns first, int64 trial/seed, bool success and UTC started_at
        (an empty frame unchanged).
    """
    if df.empty:
        return df
    df = df.copy()
    df["trial"] = df["trial"].astype("int64")
    df["seed"] = df["seed"].astype("int64")
    if "task_version" in df.columns:
        df["task_version"] = df["task_version"].astype("int64")
    if "n_milestones" in df.columns:
        df["n_milestones"] = df["n_milestones"].astype("int32" if df["n_milestones"].notna().all() else "Int32")
    df["success"] = df["success"].astype(bool)
    df["started_at"] = pd.to_datetime(df["started_at"], utc=True)
    cols = [c for c in ORDER if c in df.columns] + [c for c in df.columns if c not in ORDER]
    return df[cols]


def write_predicates(df: pd.DataFrame, path: Path) -> None:
    """Write the sidecar of per-step milestone truth values (list<bool> in task milestone order), atomically.

    Parameters
    ----------
    df : pandas.DataFrame
        Columns policy, task, condition, trial, step, milestones_now.
    path : Path
        The sidecar file (see `predicates_path`).
    """
    import pyarrow as pa
    import pyarrow.parquet as pq

    from lbmstats.atomic import atomic_write

    schema = pa.schema([("policy", pa.string()), ("task", pa.string()), ("condition", pa.string()),
                        ("trial", pa.int64()), ("step", pa.int64()), ("milestones_now", pa.list_(pa.bool_()))])
    table = pa.Table.from_pandas(df, schema=schema, preserve_index=False)
    atomic_write(path, lambda f: pq.write_table(table, f))


def predicates_path(out: str | os.PathLike) -> Path:
    """Sidecar path of the per-step predicate table for a rollout table path.

    Parameters
    ----------
    out : str or os.PathLike
        The rollout table's path.

    Returns
    -------
    Path
        ``<stem>.predicates.parquet`` next to it.
    """
    p = Path(out)
    return p.with_name(p.stem + ".predicates.parquet")
