"""Checkpoint I/O with safetensors (no pickle is ever loaded).

One `.safetensors` file holds:
  tensors  model.*            EMA weights of the noise predictor
           norm.<i>.action.*  per-source action normaliser, norm.<i>.state.* state normaliser
           lang.emb           (n_instr, 384) cached MiniLM embeddings
  metadata format, version, config (JSON), sources (JSON list, index i above),
           instr_source (JSON: instruction -> source), lang_instructions (JSON list), info (JSON),
           obs_layout (the observation layout of lbmstats.action_observation it was trained on;
           absent = layout 1)
info records the normaliser mode ("per-source", or "station" / "workspace": then every norm.<i>
is the same station-wide normaliser) and the sim's task version. A checkpoint that sees the objects vector
(config.objects_dim > 0) of another layout is refused; proprio-only ones load under any layout
(proprio and action are the same in layouts 1 and 2).
The write is atomic (temp file + os.replace).
"""

from __future__ import annotations

import json
import os
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np
import torch
from safetensors import SafetensorError
from safetensors.torch import load as st_load
from safetensors.torch import save as st_save

from lbmstats.action_observation import OBJECTS_DIM, OBS_LAYOUT_VERSION, describe_layout
from lbmstats.atomic import atomic_write_bytes

from .config import PolicyConfig
from .normalizer import Normalizer

FORMAT = "lbmstats_policy"
VERSION = 1


@dataclass
class SourceNormalizers:
    """Normalisers of one data source: action chunk (horizon × 20) and state window (n_obs × S)."""

    action: Normalizer
    state: Normalizer


@dataclass
class Checkpoint:
    """Everything needed to rebuild and run a trained policy."""

    config: PolicyConfig
    model_state: dict[str, torch.Tensor]
    normalizers: dict[str, SourceNormalizers]
    instr_source: dict[str, str] = field(default_factory=dict)
    lang_cache: dict[str, np.ndarray] = field(default_factory=dict)
    info: dict[str, Any] = field(default_factory=dict)


def save_checkpoint(ckpt: Checkpoint, path: str | os.PathLike[str]) -> Path:
    """Write `ckpt` atomically to `path` (safetensors: weights, normalisers, language cache; config
    and provenance in the metadata, with this code's format, version and observation layout).

    Parameters
    ----------
    ckpt : Checkpoint
        The trained policy.
    path : str or os.PathLike
        The checkpoint file.

    Returns
    -------
    Path
        The written file.
    """
    path = Path(path)
    sources = sorted(ckpt.normalizers)
    tensors: dict[str, torch.Tensor] = {
        f"model.{k}": v.detach().cpu().contiguous() for k, v in ckpt.model_state.items()
    }
    for i, s in enumerate(sources):
        tensors.update(ckpt.normalizers[s].action.state_dict(f"norm.{i}.action"))
        tensors.update(ckpt.normalizers[s].state.state_dict(f"norm.{i}.state"))
    instrs = sorted(ckpt.lang_cache)
    if instrs:
        tensors["lang.emb"] = torch.as_tensor(np.stack([ckpt.lang_cache[s] for s in instrs]), dtype=torch.float32)
    meta = {
        "format": FORMAT,
        "version": str(VERSION),
        "config": ckpt.config.to_json(),
        "sources": json.dumps(sources),
        "instr_source": json.dumps(ckpt.instr_source, sort_keys=True),
        "lang_instructions": json.dumps(instrs),
        "info": json.dumps(ckpt.info, sort_keys=True, default=float),
        "obs_layout": str(OBS_LAYOUT_VERSION),
    }
    blob = st_save(tensors, metadata=meta)
    return atomic_write_bytes(path, blob)


def check_layout(path: Path, layout: int, objects_dim: int) -> None:
    """Refuse a checkpoint whose objects vector is of another observation layout.

    Parameters
    ----------
    path : Path
        The checkpoint, for the message.
    layout : int
        The observation layout it was trained on.
    objects_dim : int
        Width of its objects input (0: trained without objects, accepted on any layout).

    Raises
    ------
    ValueError
        One line: file, layout, what to do.
    """
    if layout != OBS_LAYOUT_VERSION and objects_dim > 0:
        raise ValueError(
            f"{path}: checkpoint trained on observation layout {layout} ({describe_layout(objects_dim)}); "
            f"the sim now observes {describe_layout(OBJECTS_DIM)}: retrain it on demonstrations re-recorded with "
            "`lbmstats-sim demos` (or train with --no-objects)"
        )


def check_task_version(path: Path, info: dict[str, Any]) -> None:
    """Refuse a checkpoint trained on demonstrations of another task-definition version.

    Its demonstrations were recorded and filtered under other success rules (task version 1 let a
    knocked-over mug count as placed), so it must be retrained. A checkpoint that records no version
    (trained without lbmstats_sim installed) is accepted, as is any when lbmstats_sim is missing.

    Parameters
    ----------
    path : Path
        The checkpoint, for the message.
    info : dict
        The checkpoint's info (its ``task_version``).

    Raises
    ------
    ValueError
        One line naming the recorded and the current version.
    """
    recorded = info.get("task_version")
    if recorded is None:
        return
    try:
        from lbmstats_sim.tasks import TASK_VERSION
    except ImportError:
        return
    if not isinstance(recorded, int) or recorded != TASK_VERSION:
        raise ValueError(f"{path}: checkpoint trained on demonstrations of task version {recorded!r}; the sim "
                         f"now scores task version {TASK_VERSION}: re-record the demonstrations with "
                         "`lbmstats-sim demos` and retrain")


def load_checkpoint(path: str | os.PathLike[str]) -> Checkpoint:
    """Read a checkpoint written by `save_checkpoint`, every metadata field checked.

    Parameters
    ----------
    path : str or os.PathLike
        The checkpoint file.

    Returns
    -------
    Checkpoint
        Config, weights, per-source normalisers, language cache and info.

    Raises
    ------
    ValueError
        One line if it is missing, foreign, malformed, of another version or observation layout.
    """
    path = Path(path)
    if not path.is_file():
        raise ValueError(f"{path}: checkpoint file not found")
    blob = path.read_bytes()
    try:
        tensors = st_load(blob)
        header_len = int.from_bytes(blob[:8], "little")
        meta = json.loads(blob[8 : 8 + header_len]).get("__metadata__", {})
    except (SafetensorError, ValueError, json.JSONDecodeError) as exc:
        raise ValueError(f"{path}: not a safetensors checkpoint ({exc})") from None
    if not isinstance(meta, dict) or meta.get("format") != FORMAT:
        fmt = meta.get("format") if isinstance(meta, dict) else None
        raise ValueError(f"{path}: not an {FORMAT} checkpoint (format={fmt!r})")
    try:
        version = int(meta.get("version", "0"))
    except (TypeError, ValueError):
        raise ValueError(f"{path}: checkpoint version {meta.get('version')!r} is not a number") from None
    if version != VERSION:
        raise ValueError(f"{path}: checkpoint version {version} is not supported (this code reads version {VERSION})")
    missing = [k for k in _META_KEYS if k not in meta]
    if missing:
        raise ValueError(f"{path}: malformed checkpoint: metadata lacks {', '.join(missing)}")
    try:
        cfg = config_from_json(meta["config"])
    except ValueError as exc:
        raise ValueError(f"{path}: malformed checkpoint config: {exc}") from None
    try:
        layout = int(meta.get("obs_layout", "1"))
    except (TypeError, ValueError):
        raise ValueError(f"{path}: malformed checkpoint: obs_layout {meta.get('obs_layout')!r} is not a number") from None
    check_layout(path, layout, cfg.objects_dim)
    try:
        sources = _json_of(meta, "sources", list)
        instrs = _json_of(meta, "lang_instructions", list)
        instr_source = _json_of(meta, "instr_source", dict)
        info = _json_of(meta, "info", dict)
        if not all(isinstance(x, str) for x in sources + instrs):
            raise ValueError("sources and lang_instructions must be lists of strings")
        norms = {
            s: SourceNormalizers(
                action=Normalizer.from_state_dict(tensors, f"norm.{i}.action"),
                state=Normalizer.from_state_dict(tensors, f"norm.{i}.state"),
            )
            for i, s in enumerate(sources)
        }
        if instrs:
            emb = tensors.get("lang.emb")
            if emb is None or emb.ndim != 2 or emb.shape[0] != len(instrs):
                raise ValueError(f"lang.emb does not hold one embedding per instruction ({len(instrs)})")
            lang = {s: emb[i].numpy().copy() for i, s in enumerate(instrs)}
        else:
            lang = {}
    except (ValueError, TypeError, KeyError, IndexError, AttributeError) as exc:
        first = str(exc).strip().splitlines()[0] if str(exc).strip() else type(exc).__name__
        raise ValueError(f"{path}: malformed checkpoint: {first}") from None
    check_task_version(path, info)
    model_state = {k[len("model.") :]: v for k, v in tensors.items() if k.startswith("model.")}
    return Checkpoint(
        config=cfg,
        model_state=model_state,
        normalizers=norms,
        instr_source=instr_source,
        lang_cache=lang,
        info=info,
    )


_META_KEYS = ("config", "sources", "instr_source", "lang_instructions", "info")


def _json_of(meta: dict[str, Any], key: str, kind: type) -> Any:
    try:
        value = json.loads(meta[key])
    except (TypeError, json.JSONDecodeError) as exc:
        raise ValueError(f"metadata {key} is not JSON ({exc})") from None
    if not isinstance(value, kind):
        raise ValueError(f"metadata {key} must be a JSON {kind.__name__}")
    return value


def config_from_json(text: Any) -> PolicyConfig:
    """A PolicyConfig from checkpoint JSON, every field checked against its type.

    Parameters
    ----------
    text : Any
        The metadata's config (must be a JSON object as text).

    Returns
    -------
    PolicyConfig
        The config (ints positive where a size, objects_dim >= 0, floats finite and >= 0).

    Raises
    ------
    ValueError
        One line: not text, not JSON, an unknown field, or a field of the wrong type or range.
    """
    import dataclasses
    import math

    if not isinstance(text, str):
        raise ValueError("config is not text")
    try:
        raw = json.loads(text)
    except json.JSONDecodeError as exc:
        raise ValueError(f"not JSON ({exc})") from None
    if not isinstance(raw, dict):
        raise ValueError("not a JSON object")
    fields = {f.name: f for f in dataclasses.fields(PolicyConfig)}
    unknown = sorted(set(raw) - set(fields))
    if unknown:
        raise ValueError(f"unknown fields {unknown}")
    defaults = PolicyConfig()
    for name, value in raw.items():
        default = getattr(defaults, name)
        if isinstance(default, bool):
            ok = isinstance(value, bool)
        elif isinstance(default, int):
            ok = isinstance(value, int) and not isinstance(value, bool) and (
                value >= 0 if name == "objects_dim" else value >= 1)
        elif isinstance(default, float):
            ok = isinstance(value, (int, float)) and not isinstance(value, bool) and math.isfinite(value) \
                and value >= 0
        elif isinstance(default, str):
            ok = isinstance(value, str)
        elif isinstance(default, tuple):
            want = int if name == "image_size" else str
            ok = isinstance(value, list) and all(isinstance(x, want) and not isinstance(x, bool)
                                                 for x in value)
            if name == "image_size":
                ok = ok and len(value) == 2 and all(x >= 1 for x in value)
        elif isinstance(default, dict):
            ok = isinstance(value, dict)
        else:
            ok = True
        if not ok:
            raise ValueError(f"field {name}={value!r} has the wrong type or range")
    try:
        return PolicyConfig(**raw)
    except (TypeError, ValueError) as exc:
        raise ValueError(str(exc)) from None
