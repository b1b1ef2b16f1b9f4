"""Executors: run a campaign's chunks serially, on a local process pool, or on Ray (a local
loopback cluster, or an existing cluster by address).

Each takes the chunks still to run and a `work(chunk, predicates)` callable, and hands every
finished chunk to `done(chunk, rows, predicates, cache)` as it arrives (the driver caches it there, so a
crash loses at most the chunks in flight). A chunk whose worker dies becomes infra_failure rows
(`failed_chunk`), never an aborted campaign. A chunk's rows depend only on the chunk, so all three
give identical outcome columns.
"""
from __future__ import annotations

import contextlib
import multiprocessing as mp
import os
from collections.abc import Callable
from concurrent.futures import FIRST_COMPLETED, ProcessPoolExecutor, wait

import pandas as pd

from .chunks import Chunk, failed_chunk

EXECUTORS = ("serial", "process", "ray")
Work = Callable[[Chunk, bool], tuple[pd.DataFrame, "pd.DataFrame | None"]]
Done = Callable[[Chunk, pd.DataFrame, "pd.DataFrame | None", bool], None]  # last: cache it


def run_serial(todo: list[Chunk], work: Work, done: Done, predicates: bool = False) -> None:
    """In this process, in order.

    Parameters
    ----------
    todo : list of Chunk
        The chunks not in the resume cache.
    work : callable
        (chunk, predicates) -> (rows, predicates or None), usually `run_chunk`.
    done : callable
        Called per chunk with (chunk, rows, predicates, ok); ok is False for the infra_failure rows
        of a chunk that raised (not cached, so a rerun retries).
    predicates : bool
        Record per-step milestone values.
    """
    for ch in todo:
        try:
            df, pred = work(ch, predicates)
        except Exception as e:  # noqa: BLE001 - e.g. the env cannot be built: this chunk fails, not the campaign
            done(ch, failed_chunk(ch, f"chunk failed: {type(e).__name__}: {e}"), None, False)
            continue
        done(ch, df, pred, True)


def run_process(todo: list[Chunk], work: Work, done: Done, predicates: bool = False,
                workers: int | None = None) -> None:
    """Spawned local process pool, one math thread per worker.

    Parameters
    ----------
    todo : list of Chunk
        The chunks not in the resume cache.
    work : callable
        (chunk, predicates) -> (rows, predicates or None), usually `run_chunk`.
    done : callable
        Called per chunk with (chunk, rows, predicates, ok); ok is False for the infra_failure rows
        of a chunk that raised (not cached, so a rerun retries).
    predicates : bool
        Record per-step milestone values.
    workers : int or None
        Worker processes (default all cores).
    """
    n = workers or os.cpu_count() or 1
    with single_threaded_children(), \
            ProcessPoolExecutor(max_workers=max(1, min(n, len(todo))), mp_context=mp.get_context("spawn")) as pool:
        futs = {pool.submit(work, ch, predicates): ch for ch in todo}
        pending = set(futs)
        while pending:
            finished, pending = wait(pending, return_when=FIRST_COMPLETED)
            for f in finished:
                ch = futs[f]
                try:
                    df, pred = f.result()
                except Exception as e:  # noqa: BLE001 - a dead worker fails its chunk, not the campaign
                    done(ch, failed_chunk(ch, f"worker failed: {type(e).__name__}: {e}"), None, False)
                    continue
                done(ch, df, pred, True)


def run_ray(todo: list[Chunk], work: Work, done: Done, predicates: bool = False, workers: int | None = None,
            address: str | None = None) -> None:
    """Ray tasks, one CPU each.

    An already initialised Ray session is used as is. MUJOCO_GL and PYTHONPATH of this process are
    passed to the workers.

    Parameters
    ----------
    todo : list of Chunk
        The chunks not in the resume cache.
    work : callable
        (chunk, predicates) -> (rows, predicates or None), usually `run_chunk`.
    done : callable
        Called per chunk with (chunk, rows, predicates, ok); ok is False for the infra_failure rows
        of a chunk that raised (not cached, so a rerun retries).
    predicates : bool
        Record per-step milestone values.
    workers : int or None
        CPUs of the local cluster (default all cores); unused with `address`.
    address : str or None
        None: start a local single-node cluster bound to 127.0.0.1 and shut it down afterwards.
        "HOST:PORT" (or "auto"): connect to that running cluster and leave it running; its workers
        must be able to import the policy (and env) modules.

    Raises
    ------
    RuntimeError
        Ray is not installed.
    """
    try:
        import ray
    except ImportError:
        raise RuntimeError("executor='ray' needs the ray extra: pip install 'lbmstats[ray]'") from None
    env_vars = {"MUJOCO_GL": os.environ.get("MUJOCO_GL", "egl")}
    if os.environ.get("PYTHONPATH"):
        env_vars["PYTHONPATH"] = os.environ["PYTHONPATH"]
    started = False
    if not ray.is_initialized():
        if address is None:
            # address="local": always a new cluster, never one found via $RAY_ADDRESS or /tmp/ray
            ray.init(address="local", num_cpus=workers or os.cpu_count(), include_dashboard=False,
                     log_to_driver=False, configure_logging=False, _node_ip_address="127.0.0.1",
                     runtime_env={"env_vars": env_vars})
        else:
            local = address.split(":")[0] in ("127.0.0.1", "localhost")
            ray.init(address=address, log_to_driver=False, configure_logging=False,
                     runtime_env={"env_vars": env_vars}, **({"_node_ip_address": "127.0.0.1"} if local else {}))
        started = True
    try:
        remote = ray.remote(num_cpus=1)(work)
        refs = {remote.remote(ch, predicates): ch for ch in todo}
        pending = list(refs)
        while pending:
            finished, pending = ray.wait(pending, num_returns=1)
            for r in finished:
                ch = refs[r]
                try:
                    df, pred = ray.get(r)
                except Exception as e:  # noqa: BLE001 - a dead worker fails its chunk, not the campaign
                    done(ch, failed_chunk(ch, f"ray task failed: {type(e).__name__}: {e}"), None, False)
                    continue
                done(ch, df, pred, True)
    finally:
        if started:
            ray.shutdown()  # disconnects; a cluster given by address keeps running


@contextlib.contextmanager
def single_threaded_children():
    """One math thread per worker (N workers on N cores); spawned children inherit the environment.
    Values the user set explicitly are kept."""
    keys = ("OMP_NUM_THREADS", "OPENBLAS_NUM_THREADS", "MKL_NUM_THREADS")
    added = [k for k in keys if k not in os.environ]
    for k in added:
        os.environ[k] = "1"
    try:
        yield
    finally:
        for k in added:
            os.environ.pop(k, None)
