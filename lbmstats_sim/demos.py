"""Demonstration episodes: record with a policy (usually the scripted expert), write/read Parquet.

File format (one Parquet file, one row per control step, rows ordered by episode then step):
  episode int64, step int64, task string, instruction string, seed int64, success bool,
  action list<float32> (20), obs/proprio list<float32> (29), obs/objects list<float32> (120)
Schema metadata: lbmstats.obs_layout (observation layout, lbmstats.action_observation.OBS_LAYOUT_VERSION)
and lbmstats.task_version (lbmstats_sim.tasks.TASK_VERSION). Files without them are layout 1 /
task version 1 (72-float per-scenario object slots); reading a file of another layout or task
version raises DemoFormatError (one line: the file, what it has, re-record it).
Images, if recorded, go to a sidecar `<path>.images.npz` with arrays `<episode>/<camera>` of shape
(T, H, W, 3) uint8 (same step order). Both files are written atomically (temp file + os.replace).
"""
from __future__ import annotations

import os
from dataclasses import dataclass
from pathlib import Path

import numpy as np
import pyarrow as pa
import pyarrow.parquet as pq

from lbmstats.action_observation import OBJECTS_DIM, OBS_LAYOUT_VERSION, SLOT_DIM, describe_layout
from lbmstats.atomic import atomic_write

from .env import LbmSimEnv
from .policy import PolicyFactory
from .rollout import run_rollout
from .tasks import TASK_VERSION

META_LAYOUT = b"lbmstats.obs_layout"
META_TASK_VERSION = b"lbmstats.task_version"


class DemoFormatError(ValueError):
    """A demonstrations file of another observation layout or task version (re-record it)."""


@dataclass
class Episode:
    """One demonstration: stacked observations (keys as in the env minus 'instruction') and actions."""

    task: str
    instruction: str
    seed: int
    obs: dict[str, np.ndarray]
    actions: np.ndarray
    success: bool


def _sidecar(path: Path) -> Path:
    return path.with_name(path.name + ".images.npz")


def write_episodes(path: str | os.PathLike, episodes: list[Episode]) -> None:
    """Write episodes to one Parquet file (+ an image sidecar when any episode has images), atomically.

    Parameters
    ----------
    path : str or os.PathLike
        The demonstrations file; the layout and task versions go into its metadata.
    episodes : list of Episode
        Each with actions (T, 20), obs["proprio"] (T, 29), obs["objects"] (T, k*SLOT_DIM) and
        optional obs["images/<camera>"] (T, H, W, 3) uint8.

    Raises
    ------
    ValueError
        An episode's arrays have the wrong shape.
    """
    path = Path(path)
    cols: dict[str, list] = {k: [] for k in ("episode", "step", "task", "instruction", "seed", "success",
                                             "action", "obs/proprio", "obs/objects")}
    images: dict[str, np.ndarray] = {}
    for i, ep in enumerate(episodes):
        t = len(ep.actions)
        acts = np.asarray(ep.actions, dtype=np.float32)
        if acts.ndim != 2 or acts.shape[1] != 20:
            raise ValueError(f"episode {i}: actions must be (T, 20), got {acts.shape}")
        for k in ("proprio", "objects"):
            if k not in ep.obs or len(ep.obs[k]) != t:
                raise ValueError(f"episode {i}: obs[{k!r}] missing or not of length T={t}")
        width = np.shape(ep.obs["objects"])[1] if np.ndim(ep.obs["objects"]) == 2 else -1
        if width < 0 or width % SLOT_DIM:
            raise ValueError(f"episode {i}: obs['objects'] must be (T, k*{SLOT_DIM}) object slots of layout "
                             f"{OBS_LAYOUT_VERSION}, got shape {np.shape(ep.obs['objects'])}")
        cols["episode"] += [i] * t
        cols["step"] += list(range(t))
        cols["task"] += [ep.task] * t
        cols["instruction"] += [ep.instruction] * t
        cols["seed"] += [int(ep.seed)] * t
        cols["success"] += [bool(ep.success)] * t
        cols["action"] += list(acts)
        cols["obs/proprio"] += list(np.asarray(ep.obs["proprio"], np.float32))
        cols["obs/objects"] += list(np.asarray(ep.obs["objects"], np.float32))
        for k, v in ep.obs.items():
            if k.startswith("images/"):
                arr = np.asarray(v, dtype=np.uint8)
                if arr.ndim != 4 or len(arr) != t or arr.shape[-1] != 3:
                    raise ValueError(f"episode {i}: {k} must be (T, H, W, 3) uint8, got {arr.shape}")
                images[f"{i}/{k[len('images/'):]}"] = arr
    f32 = pa.list_(pa.float32())
    table = pa.table({
        "episode": pa.array(cols["episode"], pa.int64()), "step": pa.array(cols["step"], pa.int64()),
        "task": pa.array(cols["task"], pa.string()), "instruction": pa.array(cols["instruction"], pa.string()),
        "seed": pa.array(cols["seed"], pa.int64()), "success": pa.array(cols["success"], pa.bool_()),
        "action": pa.array([a.tolist() for a in cols["action"]], f32),
        "obs/proprio": pa.array([a.tolist() for a in cols["obs/proprio"]], f32),
        "obs/objects": pa.array([a.tolist() for a in cols["obs/objects"]], f32),
    }).replace_schema_metadata({META_LAYOUT: str(OBS_LAYOUT_VERSION), META_TASK_VERSION: str(TASK_VERSION)})
    atomic_write(path, lambda f: pq.write_table(table, f))
    side = _sidecar(path)
    if images:
        atomic_write(side, lambda f: np.savez_compressed(f, **images))
    elif side.exists():
        side.unlink()


def _stack_list(col: pa.ChunkedArray, width: int) -> np.ndarray:
    flat = col.combine_chunks().flatten().to_numpy(zero_copy_only=False)
    return flat.astype(np.float32).reshape(-1, width)


def check_versions(path: Path, meta: dict[bytes, bytes], objects_dim: int | None) -> None:
    """Refuse demonstrations of another observation layout or task version.

    Parameters
    ----------
    path : Path
        The file, for the message.
    meta : dict of bytes to bytes
        The Parquet schema metadata.
    objects_dim : int or None
        Width of the file's object vector, for the message.

    Raises
    ------
    DemoFormatError
        One line, telling the user to re-record with `lbmstats-sim demos`.
    """
    try:
        layout = int(meta.get(META_LAYOUT, b"1"))
        version = int(meta.get(META_TASK_VERSION, b"1"))
    except ValueError:
        raise DemoFormatError(f"{path}: unreadable layout/task-version metadata {meta.get(META_LAYOUT)!r}, "
                              f"{meta.get(META_TASK_VERSION)!r}; re-record the demonstrations with "
                              "`lbmstats-sim demos`") from None
    if layout != OBS_LAYOUT_VERSION:
        has = f" ({objects_dim} object floats)" if objects_dim is not None else ""
        raise DemoFormatError(f"{path}: demonstrations of observation layout {layout}{has}; the sim now "
                              f"observes {describe_layout(OBJECTS_DIM)}: re-record them with `lbmstats-sim demos` "
                              "(and retrain policies that saw objects)")
    if version != TASK_VERSION:
        raise DemoFormatError(f"{path}: demonstrations of task version {version}; the tasks are now version "
                              f"{TASK_VERSION} (lbmstats_sim.tasks): re-record them with `lbmstats-sim demos`")


def read_episodes(path: str | os.PathLike) -> list[Episode]:
    """Read episodes written by `write_episodes` (images from the sidecar if present).

    Parameters
    ----------
    path : str or os.PathLike
        The demonstrations file.

    Returns
    -------
    list of Episode
        In episode order.

    Raises
    ------
    FileNotFoundError, ValueError, DemoFormatError
        No such file, missing columns, or another layout/task version.
    """
    path = Path(path)
    if not path.exists():
        raise FileNotFoundError(f"{path}: no such demonstrations file")
    table = pq.read_table(path)
    missing = {"episode", "step", "task", "instruction", "seed", "success", "action", "obs/proprio",
               "obs/objects"} - set(table.column_names)
    if missing:
        raise ValueError(f"{path}: not a demonstrations file (missing columns {sorted(missing)})")
    check_versions(path, table.schema.metadata or {}, len(table["obs/objects"][0]) if len(table) else None)
    ep_ids = table["episode"].to_numpy()
    acts = _stack_list(table["action"], 20)
    prop = _stack_list(table["obs/proprio"], 29)
    objs_w = len(table["obs/objects"][0]) if len(table) else 0
    objs = _stack_list(table["obs/objects"], objs_w)
    tasks, instr = table["task"].to_pylist(), table["instruction"].to_pylist()
    seeds, succ = table["seed"].to_numpy(), table["success"].to_numpy(zero_copy_only=False)
    imgs = dict(np.load(_sidecar(path))) if _sidecar(path).exists() else {}
    out = []
    for e in np.unique(ep_ids):
        idx = np.flatnonzero(ep_ids == e)
        obs = {"proprio": prop[idx], "objects": objs[idx]}
        for k, v in imgs.items():
            ep, cam = k.split("/", 1)
            if int(ep) == int(e):
                obs[f"images/{cam}"] = v
        i0 = idx[0]
        out.append(Episode(tasks[i0], instr[i0], int(seeds[i0]), obs, acts[idx], bool(succ[i0])))
    return out


def record_demos(task: str, n: int, seed: int, factory: PolicyFactory, *, condition: str = "nominal",
                 image_size: tuple[int, int] | None = None, cameras: tuple[str, ...] = (),
                 only_success: bool = True, max_attempts: int | None = None) -> list[Episode]:
    """Roll out `factory`'s policy on trial seeds seed, seed+1, ... until n episodes are collected.

    Deterministic for a given seed.

    Parameters
    ----------
    task : str
        The task.
    n : int
        Episodes to collect.
    seed : int
        First trial seed.
    factory : PolicyFactory
        The demonstrating policy (usually the scripted expert).
    condition : str
        The condition of every episode.
    image_size : tuple of (int, int) or None
        Rendered image size (H, W), or None for no images.
    cameras : tuple of str
        Cameras to record.
    only_success : bool
        Keep successful episodes only (failed and infra_failure episodes are always skipped).
    max_attempts : int or None
        Rollouts to try at most (default 3 n + 10).

    Returns
    -------
    list of Episode
        The n episodes.

    Raises
    ------
    RuntimeError
        Fewer than n episodes in `max_attempts` rollouts.
    """
    env = LbmSimEnv(task, condition, image_size=image_size, cameras=cameras)
    pol = factory()
    out: list[Episode] = []
    s = int(seed)
    limit = max_attempts if max_attempts is not None else 3 * n + 10
    while len(out) < n and s - seed < limit:
        row, rec = run_rollout(env, pol, policy_name="demo", trial=s - seed, seed=s, record=True)
        s += 1
        if row["status"] != "ok" or rec is None or (only_success and not row["success"]):
            continue
        obs = {k: np.stack(v) for k, v in rec.obs.items()}
        out.append(Episode(task, row["instruction"], row["seed"], obs, np.stack(rec.actions), bool(row["success"])))
    env.close()
    if len(out) < n:
        raise RuntimeError(f"only {len(out)} of {n} demonstrations collected in {limit} attempts")
    return out
