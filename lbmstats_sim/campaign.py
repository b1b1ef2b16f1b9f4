"""Paired simulation campaigns -> rollout table, on any backend (lbmstats_sim.backends).

Trial i of a task uses trial seed `trial_seed(seed, i)` for every policy and condition, so the
initial condition (and, per condition, the perturbation) of trial i is the same for all compared
policies: rows with equal (condition, task, trial) are pairs.

Work is split into chunks of consecutive trials of one (task, condition, policy) (lbmstats_sim.chunks).
With `out`, each finished chunk is kept in `<out>.chunks/` (lbmstats_sim.resume); rerunning the same
campaign skips finished chunks. A chunk's rows depend only on its configuration and trial range, so
the serial, process-pool and Ray executors (lbmstats_sim.executors) give identical tables.
"""
from __future__ import annotations

import os
from collections.abc import Iterable, Mapping
from pathlib import Path

import pandas as pd
from rich.progress import (
    BarColumn,
    MofNCompleteColumn,
    Progress,
    TextColumn,
    TimeElapsedColumn,
    TimeRemainingColumn,
)

from . import executors
from .backends import Backend
from .chunks import CHUNK_SIZE, Chunk, failed_chunk, plan_chunks, run_chunk
from .policy import PolicyFactory
from .resume import ChunkCache
from .table import ORDER, OUTCOME_COLUMNS, PRED_COLUMNS, finalize, predicates_path, write_predicates
from .validation import check_campaign, resolve_policies

__all__ = ["CHUNK_SIZE", "ORDER", "OUTCOME_COLUMNS", "PRED_COLUMNS", "Chunk", "failed_chunk", "finalize",
           "plan_chunks", "predicates_path", "run_campaign", "run_chunk"]


def _progress(enabled: bool) -> Progress:
    return Progress(TextColumn("[bold]sim campaign"), BarColumn(), MofNCompleteColumn(), TextColumn("rollouts"),
                    TimeElapsedColumn(), TimeRemainingColumn(), disable=not enabled, transient=False)


def run_campaign(tasks: Iterable[str], policies: Mapping[str, PolicyFactory | str] | Iterable[str],
                 conditions: Iterable[str] = ("nominal",), trials: int = 10, seed: int = 0,
                 executor: str = "process", workers: int | None = None, out: str | os.PathLike | None = None,
                 image_size: tuple[int, int] | None = None, cameras: tuple[str, ...] = (),
                 chunk_size: int = CHUNK_SIZE, progress: bool = True, predicates: bool = False,
                 backend: Backend | None = None, ray_address: str | None = None) -> pd.DataFrame:
    """Run every (task, condition, policy) on trials 0..trials-1 and return the rollout table.

    Parameters
    ----------
    tasks, conditions
        Names the backend knows (station: lbmstats_sim.tasks / lbmstats_sim.conditions; Gymnasium:
        env ids or `module:factory` specs and the condition labels it was given).
    policies
        Labels -> zero-arg factories (or spec strings, see lbmstats_sim.policy).
    trials, seed
        Trial i uses trial seed `trial_seed(seed, i)` for every policy: rows with equal
        (condition, task, trial) are paired observations.
    executor, workers, ray_address
        "serial" (in-process), "process" (local process pool, `workers` default = all cores) or
        "ray" (a local loopback cluster, or the running cluster at `ray_address`).
    out
        The table is written there (validated, atomic) and finished chunks are kept in
        `<out>.chunks/` for resuming.
    image_size, cameras
        Station backend only (an error together with `backend`): rendered cameras.
    chunk_size
        Trials per work unit (a chunk runs in one worker, on one env, and is cached for resuming).
    progress
        Show a progress bar on stderr.
    predicates
        Needs `out` and a backend with milestones: also writes `<out stem>.predicates.parquet`, one
        row per (policy, task, condition, trial, control step) with the milestone predicates'
        current values.
    backend
        Where episodes run (default: the MuJoCo station, `StationBackend(image_size, cameras)`).

    Returns
    -------
    pandas.DataFrame
        The rollout table (lbmstats.schema columns first), sorted by task, condition, policy, trial.

    Raises
    ------
    ValueError
        `image_size` or `cameras` given together with a `backend`, or no policy.
    """
    if backend is None:
        from .backends.station import StationBackend

        backend = StationBackend(image_size=image_size, cameras=tuple(cameras))
    elif image_size is not None or tuple(cameras):
        raise ValueError("image_size/cameras are StationBackend options: pass them to the backend")
    tasks, conditions = list(tasks), list(conditions)
    check_campaign(backend, tasks, conditions, trials, chunk_size, executor, predicates, out is not None, ray_address)
    pols = resolve_policies(policies)
    if not pols:
        raise ValueError("need at least one policy")
    chunks = plan_chunks(backend, tasks, pols, conditions, trials, seed, chunk_size)
    cache = ChunkCache.for_output(out) if out is not None else None
    results, todo = cache.split(chunks, predicates) if cache is not None else ({}, list(chunks))
    total = sum(c.n for c in chunks)
    with _progress(progress) as bar:
        job = bar.add_task("rollouts", total=total, completed=total - sum(c.n for c in todo))

        def done(ch: Chunk, df: pd.DataFrame, pred: pd.DataFrame | None, keep: bool) -> None:
            results[ch.key] = df
            if cache is not None and keep:
                if pred is not None:
                    write_predicates(pred, cache.predicates(ch))
                cache.write(ch, df)
            bar.advance(job, ch.n)

        work = run_chunk  # looked up here, so tests can count calls
        if executor == "serial" or not todo:
            executors.run_serial(todo, work, done, predicates)
        elif executor == "process":
            executors.run_process(todo, work, done, predicates, workers)
        else:
            executors.run_ray(todo, work, done, predicates, workers, ray_address)
    df = pd.concat([results[c.key] for c in chunks], ignore_index=True)
    df = df.sort_values(["task", "condition", "policy", "trial"], kind="stable").reset_index(drop=True)
    df = finalize(df)
    if out is not None:
        from lbmstats.schema import write_rollouts

        write_rollouts(df, out)
        if predicates:
            _write_all_predicates(cache, chunks, out)  # type: ignore[arg-type]
    return df


def _write_all_predicates(cache: ChunkCache, chunks: list[Chunk], out: str | os.PathLike) -> None:
    parts = [pd.read_parquet(cache.predicates(c)) for c in chunks if cache.predicates(c).exists()]
    pred = pd.concat(parts, ignore_index=True) if parts else pd.DataFrame(columns=PRED_COLUMNS)
    pred = pred.sort_values(["task", "condition", "policy", "trial", "step"], kind="stable")
    write_predicates(pred.reset_index(drop=True), Path(predicates_path(out)))
