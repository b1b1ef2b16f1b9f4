"""Import TRI lbm_eval's ``results-<timestamp>.json`` (docs/importers.md, section lbm_eval).

The file is written by ``lbm_eval/evaluate.py`` (``_save_json`` of ``EvaluationResults``): top-level
``num_processes``, ``elapsed_time``, the computed ``num_requested_evaluations``,
``num_evaluated``, ``num_success``, ``success_rate``, then ``evaluations`` = list of
``SingleEvaluationResult`` {``skill_type``, ``scenario_index``, ``is_pending``, ``total_time``,
``is_success``, ``failure_message``}. The file is rewritten as evaluations finish, so a file of a
running (or interrupted) evaluation holds pending entries.

Pairing (statistical meaning of ``trial``): lbm_eval derives the random seed of the initial
conditions from ``scenario_index`` (``get_demonstration_seed``), so two policies' evaluations
with the same (``skill_type``, ``scenario_index``) start from the same initial conditions (same
lbm_eval version and eval-seed setting assumed): ``task = skill_type``, ``trial = scenario_index``.

Pending entries (``is_pending: true``, no outcome yet) are reported and left out. An evaluation
that raised an exception is recorded by lbm_eval as a failure with the traceback in
``failure_message``; it stays a failure here (as lbm_eval counts it) and the count is reported.
"""

from __future__ import annotations

import os
from pathlib import Path
from typing import Any, Sequence

import numpy as np
import pandas as pd

from lbmstats.io._common import ImportResult, RecordError, is_int, is_number, load_json, policy_labels, require

__all__ = ["read_lbm_eval", "read_lbm_eval_files"]

_KNOWN_TOP = {"num_processes", "elapsed_time", "num_requested_evaluations", "num_evaluated",
              "num_success", "success_rate", "evaluations"}


def read_lbm_eval(path: str | os.PathLike[str], policy: str) -> ImportResult:
    """One lbm_eval results file as a rollout table (one row per finished evaluation).

    Parameters
    ----------
    path : str or os.PathLike
        An lbm_eval results JSON (the unversioned layout of lbm_eval 1.x).
    policy : str
        The policy label of every row.

    Returns
    -------
    ImportResult
        The rollout table and notes (for example, pending evaluations left out).

    Raises
    ------
    RecordError
        One line naming file, record and field, on any deviation from the layout or when no
        evaluation has finished.
    """
    source = str(path)
    data = load_json(path)
    if not isinstance(data, dict):
        raise RecordError(source, "not an lbm_eval results file (the top level is not an object)")
    if "per_episode" in data or "per_task" in data:
        raise RecordError(source, "this is LeRobot's eval_info.json, not an lbm_eval results file: "
                          "use lbmstats import lerobot")
    for key in ("schema_version", "version", "format_version"):
        if key in data:
            raise RecordError(source, f"unknown schema version {data[key]!r}: lbmstats reads the "
                              "unversioned layout of lbm_eval 1.x (lbm_eval/evaluate.py)", None, key)
    if "evaluations" not in data:
        raise RecordError(source, "unknown results layout: no 'evaluations' list (keys: "
                          f"{', '.join(map(str, data)) or 'none'})")
    evals = data["evaluations"]
    if not isinstance(evals, list):
        raise RecordError(source, "is not a list", None, "evaluations")
    if not evals:
        raise RecordError(source, "empty evaluation (no entries)", None, "evaluations")
    rows: list[tuple[str, int, bool, float, str | None]] = []
    pending: dict[str, int] = {}
    seen: dict[tuple[str, int], str] = {}
    for i, ev in enumerate(evals):
        rec = f"evaluations[{i}]"
        if not isinstance(ev, dict):
            raise RecordError(source, "is not an object", rec)
        skill = require(ev, "skill_type", lambda x: isinstance(x, str) and x.strip() != "", "a skill name",
                        source, rec)
        idx = require(ev, "scenario_index", lambda x: is_int(x) and x >= 0, "a non-negative integer",
                      source, rec)
        if (skill, idx) in seen:
            raise RecordError(source, f"({skill}, {idx}) repeats {seen[(skill, idx)]}", rec, "scenario_index")
        seen[(skill, idx)] = rec
        is_pending = require(ev, "is_pending", lambda x: isinstance(x, bool), "true or false", source, rec)
        if is_pending:
            pending[skill] = pending.get(skill, 0) + 1
            continue
        success = require(ev, "is_success", lambda x: isinstance(x, bool), "true or false (the entry "
                          "is not pending)", source, rec)
        total = require(ev, "total_time", lambda x: x is None or is_number(x), "a number or null", source, rec)
        message = require(ev, "failure_message", lambda x: x is None or isinstance(x, str), "a string or null",
                          source, rec)
        rows.append((skill, idx, success, np.nan if total is None else float(total), message))
    if not rows:
        raise RecordError(source, f"empty evaluation: all {len(evals)} entries are pending", None, "evaluations")
    _check_count(source, data, "num_evaluated", len(rows))
    _check_count(source, data, "num_success", sum(r[2] for r in rows))
    df = pd.DataFrame({
        "policy": policy, "task": [r[0] for r in rows], "trial": np.array([r[1] for r in rows], dtype=np.int64),
        "success": np.array([r[2] for r in rows], dtype=bool),
        "sim_time_s": np.array([r[3] for r in rows], dtype=float),
        "failure_message": pd.array([r[4] for r in rows], dtype="string"),
        "domain": "sim", "condition": "nominal", "status": "ok",
    })
    notes = []
    if pending:
        per = ", ".join(f"{k} {v}" for k, v in sorted(pending.items()))
        notes.append(f"{source}: {sum(pending.values())} pending evaluation(s) not counted ({per})")
    crashed = int(((~df["success"]) & df["sim_time_s"].isna() & df["failure_message"].notna()).sum())
    if crashed:
        notes.append(f"{source}: {crashed} evaluation(s) ended in an exception (no total_time, traceback "
                     "in failure_message); counted as failures, as lbm_eval does")
    return ImportResult(df, notes=notes)


def _check_count(source: str, data: dict[str, Any], key: str, value: int) -> None:
    if key in data and data[key] is not None:
        if not is_int(data[key]) or data[key] != value:
            raise RecordError(source, f"{data[key]!r} but the evaluations hold {value}", None, key)


def read_lbm_eval_files(paths: Sequence[Path], policies: Sequence[str] | None = None) -> ImportResult:
    """Several results files (one per policy, or several runs of one) as one rollout table.

    Parameters
    ----------
    paths : sequence of Path
        The results files.
    policies : sequence of str or None
        The policy label of each file, in file order; default: each file's folder name.

    Returns
    -------
    ImportResult
        The concatenated table and all files' notes.

    Raises
    ------
    RecordError, UserError
        As `read_lbm_eval`; UserError when the labels do not match the files.
    """
    labels = policy_labels(paths, policies)
    parts = [read_lbm_eval(p, label) for p, label in zip(paths, labels)]
    df = pd.concat([r.df for r in parts], ignore_index=True)
    return ImportResult(df, notes=[n for r in parts for n in r.notes])
