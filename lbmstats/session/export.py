"""`lbmstats unblind`: reveal the code -> policy mapping (from the key file) and export the rollout table.

One row per active outcome (undone entries are left out; they stay in the session log), with
trial = bundle so the rows of one bundle form the pairs `lbmstats compare` tests. Rows marked
infra_failure / invalid are exported with that status (compare excludes them from statistics).
By default only the bundles that entered the live sequential tests are exported (the complete
prefix 1..m; see state.py), so that compare sees exactly the pairs the session saw; the rows of
incomplete or out-of-order bundles are counted and left out unless include_incomplete is set.
"""

from __future__ import annotations

from dataclasses import dataclass

import pandas as pd

from lbmstats.session.state import SessionState


@dataclass(frozen=True)
class Export:
    table: pd.DataFrame
    left_out: int  # active outcomes of bundles outside the counted prefix, not exported
    mapping: dict[str, str]


def export_table(state: SessionState, mapping: dict[str, str], include_incomplete: bool = False,
                 key_fingerprint: str = "", log_head: str = "") -> Export:
    """The rollout table of an unblinded session (see the module docstring for which rows).

    Parameters
    ----------
    state : SessionState
        The session's state.
    mapping : dict of str to str
        Code -> policy from the scientist's key (checked against the session's commitment by
        SessionStore.check_key).
    include_incomplete : bool
        Also export the bundles outside the counted prefix (they did not enter the live tests).
    key_fingerprint : str
        Recorded in every row: which key unblinded the table.
    log_head : str
        Recorded in every row: the hash of the unblind entry (which state of the hash-chained log
        the export was made from).

    Returns
    -------
    Export
        The table (one row per active outcome, trial = bundle, with the session's n_max, alpha and
        correction), the number of outcomes left out, and the mapping.
    """
    plan = state.plan
    rows = []
    left_out = 0
    for e in state.active:
        assert e.bundle is not None and e.code is not None  # an outcome names its slot
        if e.bundle > state.counted and not include_incomplete:
            left_out += 1
            continue
        row = {"policy": mapping[e.code], "task": plan.task,
               "success": bool(e.success) if e.status == "ok" else False,
               "trial": int(e.bundle), "condition": plan.condition, "domain": "real", "status": e.status,
               "bundle": int(e.bundle), "initial_condition": plan.initial_conditions[e.bundle - 1],
               "code": e.code, "evaluator": e.evaluator, "station": e.station,
               "started_at": pd.Timestamp(e.started_at) if e.started_at else pd.NaT,
               "duration_s": e.duration_s, "recorded_at": e.recorded_at, "entry_id": int(e.id),
               "after_stop": bool(e.after_stop),
               "session_id": plan.session_id, "key_fingerprint": key_fingerprint, "log_head": log_head,
               # the design of the sequential tests, so an analysis can use the session's budget
               "session_n_max": plan.n_max, "session_alpha": plan.alpha,
               "session_correction": plan.correction}
        if plan.milestones:
            ms = list(e.milestones) if e.milestones is not None else None
            row["milestones"] = ms
            row["n_milestones"] = plan.n_milestones
            row["task_completion"] = sum(ms) / len(ms) if ms is not None else None
        rows.append(row)
    df = pd.DataFrame(rows)
    if len(df):
        df["started_at"] = pd.to_datetime(df["started_at"], utc=True)
        df["duration_s"] = df["duration_s"].astype("float64")
        if plan.milestones:
            df["task_completion"] = df["task_completion"].astype("float64")
        df = df.sort_values(["bundle", "entry_id"], kind="stable").reset_index(drop=True)
    return Export(df, left_out, dict(mapping))
