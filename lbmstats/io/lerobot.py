"""Import LeRobot's ``eval_info.json`` (docs/importers.md, section lerobot).

The file is written by LeRobot's evaluation script: ``lerobot/scripts/eval.py`` (``eval_policy``,
single-task layout) and ``src/lerobot/scripts/lerobot_eval.py`` (``eval_policy_all``, multi-task
layout). Two layouts exist:

* single task: ``per_episode`` = list of {``episode_ix``, ``success``, ``seed``, ``sum_reward``,
  ``max_reward``}, plus ``aggregated`` {``pc_success``, ...};
* multi task: ``per_task`` = list of {``task_group``, ``task_id``, ``metrics`` = {``successes``,
  ``sum_rewards``, ``max_rewards``, ...}}, plus ``per_group`` and ``overall``.

Pairing (statistical meaning of ``trial``): episodes of two policies are a pair when they ran
from the same environment seed. LeRobot seeds episode i of an evaluation with
``start_seed + i`` (consecutive over batches of ``eval.batch_size`` environments: batch b seeds
``start_seed + b*batch_size ...``, and the list is cut to ``n_episodes``), so the seed identifies
the initial condition. The single-task layout records the seed: ``trial = seed``. The multi-task
layout drops it, but every task runs from the same start seed (``cfg.seed``, default 1000), so
with ``start_seed`` given, ``trial = seed = start_seed + index``. Without it (or where the
evaluation ran unseeded, ``seed: null``), episodes cannot be paired: the importer refuses unless
``unpaired=True``, which gives each file its own trial numbers so that no pair forms (compare with
an unpaired test, ``--test barnard``).
"""

from __future__ import annotations

import os
from pathlib import Path
from typing import Any, Sequence

import numpy as np
import pandas as pd

from lbmstats.io._common import ImportResult, RecordError, is_int, is_number, load_json, policy_labels, require

__all__ = ["read_lerobot", "read_lerobot_files"]

#: Trial numbers of unpaired files are offset by this much per file, so that none coincide.
UNPAIRED_STRIDE = 1_000_000
_SINGLE_TASK = "task"


def _is_bool(x: Any) -> bool:
    return isinstance(x, bool)


def read_lerobot(path: str | os.PathLike[str], policy: str, task: str = _SINGLE_TASK,
                 start_seed: int | None = None, unpaired: bool = False, file_index: int = 0) -> ImportResult:
    """One LeRobot ``eval_info.json`` as a rollout table (one row per episode).

    Parameters
    ----------
    path : str or os.PathLike
        The ``eval_info.json`` (single-task ``per_episode`` or multi-task ``per_task`` layout).
    policy : str
        The policy label of every row.
    task : str
        The task name of the single-task layout (the file does not record the environment).
    start_seed : int or None
        The seed the evaluation started from (LeRobot's ``--seed``); needed to pair the
        multi-task layout, checked against the recorded seeds of the single-task layout.
    unpaired : bool
        Import episodes that cannot be paired (no seeds) with trial numbers of their own.
    file_index : int
        Position of the file among those imported together (offsets unpaired trials).

    Returns
    -------
    ImportResult
        The rollout table and notes on how trials were paired.

    Raises
    ------
    RecordError
        One line naming file, record and field, on any deviation from the layout.
    """
    source = str(path)
    data = load_json(path)
    if not isinstance(data, dict):
        raise RecordError(source, "not an eval_info.json (the top level is not an object)")
    if "evaluations" in data and "per_episode" not in data and "per_task" not in data:
        raise RecordError(source, "this is an lbm_eval results file, not LeRobot's eval_info.json: "
                          "use lbmstats import lbm_eval")
    if "per_task" in data:
        return _multi(source, data, policy, start_seed, unpaired, file_index)
    if "per_episode" in data:
        return _single(source, data, policy, task, start_seed, unpaired, file_index)
    raise RecordError(source, "unknown eval_info.json layout: neither 'per_episode' (lerobot/scripts/"
                      f"eval.py) nor 'per_task' (lerobot_eval.py); keys: {', '.join(map(str, data)) or 'none'}")


def _single(source: str, data: dict[str, Any], policy: str, task: str, start_seed: int | None, unpaired: bool,
            file_index: int) -> ImportResult:
    episodes = data["per_episode"]
    if not isinstance(episodes, list):
        raise RecordError(source, "is not a list", None, "per_episode")
    if not episodes:
        raise RecordError(source, "empty evaluation (no episodes)", None, "per_episode")
    rows = []
    for i, ep in enumerate(episodes):
        rec = f"per_episode[{i}]"
        if not isinstance(ep, dict):
            raise RecordError(source, "is not an object", rec)
        ix = require(ep, "episode_ix", is_int, "an integer", source, rec)
        if ix != i:
            raise RecordError(source, f"{ix} is not the record's position {i}", rec, "episode_ix")
        success = require(ep, "success", _is_bool, "true or false", source, rec)
        seed = require(ep, "seed", lambda x: x is None or is_int(x), "an integer or null", source, rec)
        sum_r = require(ep, "sum_reward", lambda x: x is None or is_number(x), "a number", source, rec)
        max_r = require(ep, "max_reward", lambda x: x is None or is_number(x), "a number", source, rec)
        if start_seed is not None and seed is not None and seed != start_seed + i:
            raise RecordError(source, f"{seed} is not start seed {start_seed} + episode {i}", rec, "seed")
        rows.append((ix, success, seed, sum_r, max_r))
    seeds = [r[2] for r in rows]
    if any(s is None for s in seeds) and not all(s is None for s in seeds):
        i = seeds.index(None)
        raise RecordError(source, "null while other episodes have seeds", f"per_episode[{i}]", "seed")
    notes = []
    if seeds[0] is None:
        if not unpaired:
            raise RecordError(source, "null: the evaluation ran unseeded, so its episodes cannot be "
                              "paired with another policy's; pass --unpaired to import them unpaired",
                              "per_episode[0]", "seed")
        trial = [file_index * UNPAIRED_STRIDE + r[0] for r in rows]
        notes.append(f"{source}: unseeded, imported unpaired (compare with --test barnard)")
    else:
        if len(set(seeds)) != len(seeds):
            dup = next(i for i, s in enumerate(seeds) if seeds.index(s) != i)
            raise RecordError(source, f"seed {seeds[dup]} repeats an earlier episode's", f"per_episode[{dup}]",
                              "seed")
        trial = seeds
    _check_pc_success(source, data.get("aggregated"), [r[1] for r in rows], "aggregated")
    df = pd.DataFrame({
        "policy": policy, "task": task, "trial": np.asarray(trial, dtype=np.int64),
        "success": np.array([r[1] for r in rows], dtype=bool),
        "seed": pd.array(seeds, dtype="Int64"),
        "episode_ix": np.array([r[0] for r in rows], dtype=np.int64),
        "sum_reward": np.array([np.nan if r[3] is None else r[3] for r in rows], dtype=float),
        "max_reward": np.array([np.nan if r[4] is None else r[4] for r in rows], dtype=float),
    })
    return ImportResult(_common_columns(df), notes=notes)


def _multi(source: str, data: dict[str, Any], policy: str, start_seed: int | None, unpaired: bool,
           file_index: int) -> ImportResult:
    tasks = data["per_task"]
    if not isinstance(tasks, list):
        raise RecordError(source, "is not a list", None, "per_task")
    if not tasks:
        raise RecordError(source, "empty evaluation (no tasks)", None, "per_task")
    if start_seed is None and not unpaired:
        raise RecordError(source, "the multi-task layout records no seeds; lerobot_eval runs every task "
                          "from the same start seed with seed = start + episode index, so pass "
                          "--start-seed N (the evaluation's --seed, LeRobot's default 1000) to pair "
                          "episodes by seed, or --unpaired", None, "per_task")
    frames, seen = [], set()
    for j, t in enumerate(tasks):
        rec = f"per_task[{j}]"
        if not isinstance(t, dict):
            raise RecordError(source, "is not an object", rec)
        group = require(t, "task_group", lambda x: isinstance(x, str) and x.strip() != "", "a task name",
                        source, rec)
        tid = require(t, "task_id", is_int, "an integer", source, rec)
        if (group, tid) in seen:
            raise RecordError(source, f"task {group}/{tid} appears twice", rec, "task_id")
        seen.add((group, tid))
        metrics = require(t, "metrics", lambda x: isinstance(x, dict), "an object", source, rec)
        succ = require(metrics, "successes", lambda x: isinstance(x, list), "a list", source, rec + ".metrics")
        if not succ:
            raise RecordError(source, "empty evaluation (no episodes)", rec + ".metrics", "successes")
        for i, s in enumerate(succ):
            if not isinstance(s, bool):
                raise RecordError(source, f"item {i} is {s!r}, not true or false", rec + ".metrics", "successes")
        rewards = {}
        for key in ("sum_rewards", "max_rewards"):
            vals = metrics.get(key)
            if vals is None:
                rewards[key] = [np.nan] * len(succ)
                continue
            if not isinstance(vals, list) or len(vals) != len(succ):
                raise RecordError(source, f"has {len(vals) if isinstance(vals, list) else 'no'} items for "
                                  f"{len(succ)} successes", rec + ".metrics", key)
            for i, v in enumerate(vals):
                if not (v is None or is_number(v)):
                    raise RecordError(source, f"item {i} is {v!r}, not a number", rec + ".metrics", key)
            rewards[key] = [np.nan if v is None else v for v in vals]
        n_rec = t.get("n_episodes")
        if n_rec is not None and n_rec != len(succ):
            raise RecordError(source, f"{n_rec} but metrics.successes has {len(succ)} episodes", rec, "n_episodes")
        k_rec = t.get("n_success")
        if k_rec is not None and k_rec != sum(succ):
            raise RecordError(source, f"{k_rec} but metrics.successes has {sum(succ)} successes", rec, "n_success")
        idx = np.arange(len(succ), dtype=np.int64)
        if start_seed is not None:
            trial, seed = start_seed + idx, pd.array(start_seed + idx, dtype="Int64")
        else:
            trial, seed = file_index * UNPAIRED_STRIDE + idx, pd.array([None] * len(succ), dtype="Int64")
        frames.append(pd.DataFrame({
            "policy": policy, "task": f"{group}/{tid}", "trial": trial, "success": np.array(succ, dtype=bool),
            "seed": seed, "episode_ix": idx, "task_group": group, "task_id": np.int64(tid),
            "sum_reward": np.asarray(rewards["sum_rewards"], dtype=float),
            "max_reward": np.asarray(rewards["max_rewards"], dtype=float),
        }))
    df = pd.concat(frames, ignore_index=True)
    _check_pc_success(source, data.get("overall"), df["success"].tolist(), "overall")
    if start_seed is not None:
        note = (f"{source}: seeds reconstructed as {start_seed} + episode index (every task starts "
                "from the same start seed)")
    else:
        note = f"{source}: no seeds, imported unpaired (compare with --test barnard)"
    return ImportResult(_common_columns(df), notes=[note])


def _check_pc_success(source: str, agg: Any, successes: list[bool], name: str) -> None:
    """The file's own success percentage must equal that of its episodes (catches truncated files)."""
    if not isinstance(agg, dict) or not is_number(agg.get("pc_success")):
        return
    pc = 100.0 * float(np.mean(successes))
    if abs(float(agg["pc_success"]) - pc) > 1e-6:
        raise RecordError(source, f"{agg['pc_success']} differs from the episodes' {pc:.6g} %", name, "pc_success")


def _common_columns(df: pd.DataFrame) -> pd.DataFrame:
    df["domain"] = "sim"
    df["condition"] = "nominal"
    df["status"] = "ok"
    return df


def read_lerobot_files(paths: Sequence[Path], policies: Sequence[str] | None = None, task: str = _SINGLE_TASK,
                       start_seed: int | None = None, unpaired: bool = False) -> ImportResult:
    """Several ``eval_info.json`` files (one per policy) as one rollout table.

    Parameters
    ----------
    paths : sequence of Path
        The files, in command-line order.
    policies : sequence of str or None
        The policy label of each file; default: each file's folder name.
    task : str
        The task name of single-task files.
    start_seed : int or None
        The evaluations' start seed, as in `read_lerobot`.
    unpaired : bool
        As in `read_lerobot`.

    Returns
    -------
    ImportResult
        The concatenated table and all files' notes.

    Raises
    ------
    RecordError, UserError
        As `read_lerobot`; UserError when the labels do not match the files.
    """
    labels = policy_labels(paths, policies)
    parts = [read_lerobot(p, label, task=task, start_seed=start_seed, unpaired=unpaired, file_index=i)
             for i, (p, label) in enumerate(zip(paths, labels))]
    df = pd.concat([r.df for r in parts], ignore_index=True)
    return ImportResult(df, notes=[n for r in parts for n in r.notes])
