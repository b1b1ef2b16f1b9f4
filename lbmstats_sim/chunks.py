"""Chunks: the unit of work, caching and resume of a campaign (trials [lo, hi) of one
(task, condition, policy) on one backend), and the code that runs one in a worker."""
from __future__ import annotations

import hashlib
from collections.abc import Iterable
from dataclasses import dataclass
from typing import Any

import pandas as pd

from .backends import Backend
from .policy import PolicyFactory
from .table import PRED_COLUMNS, finalize

CHUNK_SIZE = 10


@dataclass(frozen=True)
class Chunk:
    """Trials [lo, hi) of one (task, condition, policy); `backend` builds its env in the worker."""

    backend: Backend
    task: str
    condition: str
    policy: str
    factory: Any
    lo: int
    hi: int
    seed: int
    cfg_hash: str

    @property
    def key(self) -> str:
        """Cache key: configuration hash, campaign seed and trial range (not the executor)."""
        return hashlib.sha256(f"{self.cfg_hash}|{self.seed}|{self.lo}|{self.hi}".encode()).hexdigest()[:20]

    @property
    def n(self) -> int:
        return self.hi - self.lo


def plan_chunks(backend: Backend, tasks: Iterable[str], policies: dict[str, PolicyFactory],
                conditions: Iterable[str], trials: int, seed: int, chunk_size: int = CHUNK_SIZE) -> list[Chunk]:
    """All chunks of a campaign, in a fixed order (task, condition, policy, trial range).

    Parameters
    ----------
    backend : Backend
        Where the chunks' episodes run.
    tasks : iterable of str
        The campaign's tasks.
    policies : dict of str to PolicyFactory
        Policy label -> zero-argument factory.
    conditions : iterable of str
        The campaign's conditions.
    trials : int
        Trials 0..trials-1 of every (task, condition, policy).
    seed : int
        The campaign seed (trial t runs on `trial_seed(seed, t)`).
    chunk_size : int
        Trials per chunk (the last chunk of a cell may be shorter).

    Returns
    -------
    list of Chunk
        The chunks, each with its config hash.
    """
    out = []
    conditions = list(conditions)
    for task in tasks:
        for cond in conditions:
            for name, fac in policies.items():
                h = backend.config_hash(task, cond, name, fac)
                for lo in range(0, trials, chunk_size):
                    out.append(Chunk(backend, task, cond, name, fac, lo, min(lo + chunk_size, trials), int(seed), h))
    return out


def run_chunk(chunk: Chunk, predicates: bool = False) -> tuple[pd.DataFrame, pd.DataFrame | None]:
    """Run the chunk's rollouts (one env, one policy instance reset per trial).

    Trial t uses trial seed `trial_seed(chunk.seed, t)`. A policy factory that fails gives
    infra_failure rows. The driver caches both results (lbmstats_sim.resume), so workers need no
    shared file system.

    Parameters
    ----------
    chunk : Chunk
        The trial range of one (task, condition, policy).
    predicates : bool
        Also record the milestone predicates' values at every control step.

    Returns
    -------
    rows : pandas.DataFrame
        One finalized rollout-table row per trial.
    predicates : pandas.DataFrame or None
        One row per (trial, control step) with the milestone values (PRED_COLUMNS); None unless
        `predicates`.
    """
    from .rollout import make_policy, trial_seed

    be = chunk.backend
    policy = None
    build_error = ""
    try:
        policy = make_policy(chunk.factory)
    except Exception as e:  # noqa: BLE001 - recorded as infra_failure rows
        build_error = f"policy factory failed: {type(e).__name__}: {e}"
    env = be.make_env(chunk.task, chunk.condition) if policy is not None else None
    rows = []
    pred_rows: list[dict[str, Any]] = []
    for trial in range(chunk.lo, chunk.hi):
        s = trial_seed(chunk.seed, trial)
        if policy is None:
            rows.append(be.failure_row(chunk.task, chunk.condition, policy_name=chunk.policy, trial=trial, seed=s,
                                       cfg_hash=chunk.cfg_hash, error=build_error))
            continue
        row, rec = be.run_episode(env, policy, task=chunk.task, condition=chunk.condition, policy_name=chunk.policy,
                                  trial=trial, seed=s, cfg_hash=chunk.cfg_hash, record_predicates=predicates)
        if rec is not None:
            pred_rows += [{"policy": chunk.policy, "task": chunk.task, "condition": chunk.condition,
                           "trial": trial, "step": k + 1, "milestones_now": v} for k, v in enumerate(rec)]
        rows.append(row)
    if env is not None:
        be.close_env(env)
    pred = pd.DataFrame(pred_rows, columns=PRED_COLUMNS) if predicates else None
    return finalize(pd.DataFrame(rows)), pred


def failed_chunk(chunk: Chunk, error: str) -> pd.DataFrame:
    """infra_failure rows for every trial of a chunk whose worker died (not cached: a rerun retries).

    Parameters
    ----------
    chunk : Chunk
        The chunk that did not finish.
    error : str
        The reason, stored in each row's `error` column.

    Returns
    -------
    pandas.DataFrame
        One finalized infra_failure row per trial of the chunk.
    """
    from .rollout import trial_seed

    be = chunk.backend
    rows = [be.failure_row(chunk.task, chunk.condition, policy_name=chunk.policy, trial=t,
                           seed=trial_seed(chunk.seed, t), cfg_hash=chunk.cfg_hash, error=error)
            for t in range(chunk.lo, chunk.hi)]
    return finalize(pd.DataFrame(rows))
