"""DDPM training of the DiT policy on demonstration sources.

Objective: E_{x0, k, ε} || ε - ε̂_θ(sqrt(ᾱ_k) x0 + sqrt(1-ᾱ_k) ε, k | obs) ||²  with x0 the
normalised action chunk, k ~ U{0..K-1}, ε ~ N(0, I) (ε-prediction, cosine schedule).
AdamW with linear warm-up then cosine decay; gradient-norm clipping; EMA weights are
what the checkpoint stores (and what evaluation runs).
"""

from __future__ import annotations

import dataclasses
import hashlib
import io
import json
import math
import os
import time
import warnings
from dataclasses import dataclass, field, replace
from pathlib import Path
from typing import Any, Callable, Mapping, Sequence

import numpy as np
import torch

from lbmstats.action_observation import PROPRIO_DIM, SLOT_DIM, SLOT_PRESENT

from .checkpoint import Checkpoint, SourceNormalizers
from .config import PolicyConfig
from .data import (
    BalancedSampler,
    EpisodeLike,
    SourceData,
    SourceWindows,
    cut_windows,
    fit_normalizers,
    normalized_source,
)
from .ema import EMA
from .model import DiTNoisePredictor
from .normalizer import CLIP
from .schedule import NoiseSchedule
from .text import TextEncoder


@dataclass
class TrainConfig:
    """Optimisation settings."""

    steps: int = 2000
    batch_size: int = 64
    lr: float = 1e-3
    weight_decay: float = 1e-4
    warmup_steps: int = 100
    ema_decay: float = 0.995
    grad_clip: float = 1.0
    seed: int = 0
    threads: int = 1  # more busy-wait on a shared machine (7x slower under load, issue 13); use processes
    low_motion_filter: bool = True
    weights: dict[str, float] = field(default_factory=dict)
    min_snr_gamma: float = 5.0  # per-sample ε-loss weight min(SNR_k, γ)/SNR_k (Hang et al. 2023); 0 = off
    # "per-source": one normaliser per source (task); "station": one fitted on all sources pooled;
    # "workspace": "station" with the object slots' positions pooled over present objects.
    # None: "per-source" from scratch, the init checkpoint's mode when finetuning.
    normalizer: str | None = None


NORMALIZER_MODES = ("per-source", "station", "workspace")
SHARED_MODES = ("station", "workspace")  # one normaliser for every source, inherited by a finetune


def normalizer_mode(tcfg: TrainConfig, init: Checkpoint | None) -> str:
    """The normaliser mode of a run: the requested one, else the init's (finetuning), else per-source.

    A finetune keeps its init's mode (and, for "station" and "workspace", its normaliser: the
    pretrained weights read numbers normalised by it).

    Parameters
    ----------
    tcfg : TrainConfig
        Its `normalizer` (None: not requested).
    init : Checkpoint or None
        The checkpoint finetuned from.

    Returns
    -------
    str
        "per-source", "station" or "workspace".

    Raises
    ------
    ValueError
        An unknown mode, or one other than the init's.
    """
    if tcfg.normalizer is not None and tcfg.normalizer not in NORMALIZER_MODES:
        raise ValueError(f"normalizer must be one of {', '.join(NORMALIZER_MODES)}, got {tcfg.normalizer!r}")
    inherited = str(init.info.get("normalizer", "per-source")) if init is not None else None
    if inherited is not None and tcfg.normalizer is not None and tcfg.normalizer != inherited:
        raise ValueError(f"the init checkpoint uses the {inherited} normaliser; finetuning keeps it "
                         f"(drop --normalizer {tcfg.normalizer} or pretrain with it)")
    return inherited or tcfg.normalizer or "per-source"


@dataclass
class TrainResult:
    checkpoint: Checkpoint
    losses: list[float]
    seconds: float
    samples_per_s: float
    raw_state: dict[str, torch.Tensor] = field(default_factory=dict)  # last (non-EMA) weights
    resumed_from: int = 0  # the step a training-state file restored (0: a fresh run)


def lr_at(step: int, cfg: TrainConfig) -> float:
    """Linear warm-up to cfg.lr, then cosine decay to 10% of it at the last step.

    Parameters
    ----------
    step : int
        The optimizer step (0-based).
    cfg : TrainConfig
        lr, warmup_steps and steps.

    Returns
    -------
    float
        The learning rate.
    """
    if step < cfg.warmup_steps:
        return cfg.lr * (step + 1) / cfg.warmup_steps
    frac = (step - cfg.warmup_steps) / max(1, cfg.steps - cfg.warmup_steps)
    return cfg.lr * (0.1 + 0.9 * 0.5 * (1 + math.cos(math.pi * min(1.0, frac))))


def group_by_task(episodes: Sequence[EpisodeLike], tasks: Sequence[str] | None) -> dict[str, list[EpisodeLike]]:
    """One source per task.

    Parameters
    ----------
    episodes : sequence of EpisodeLike
        The demonstrations.
    tasks : sequence of str or None
        Selects these tasks (all must be present); None keeps every task.

    Returns
    -------
    dict of str to list of EpisodeLike
        Episodes per task.

    Raises
    ------
    ValueError
        A selected task has no demonstrations.
    """
    by: dict[str, list[EpisodeLike]] = {}
    for e in episodes:
        by.setdefault(e.task, []).append(e)
    if tasks:
        missing = [t for t in tasks if t not in by]
        if missing:
            raise ValueError(f"no demonstrations for task(s) {missing}; the data has {sorted(by)}")
        by = {t: by[t] for t in tasks}
    return by


def to_torch_obs(
    batch: Mapping[str, object], lang_table: Mapping[str, np.ndarray], cfg: PolicyConfig
) -> dict[str, torch.Tensor]:
    """Network observation dict from a sampled batch (images uint8 -> float [0, 1], channels first).

    Parameters
    ----------
    batch : mapping
        From `BalancedSampler.sample`.
    lang_table : mapping of str to numpy.ndarray
        Instruction -> embedding.
    cfg : PolicyConfig
        Whether language and cameras are used.

    Returns
    -------
    dict of str to torch.Tensor
        ``state`` (B, n_obs, S), ``lang`` (B, lang_dim), ``images`` (B, n_obs, n_cam, 3, H, W).
    """
    obs = {"state": torch.as_tensor(batch["state"], dtype=torch.float32)}
    if cfg.use_language:
        obs["lang"] = torch.as_tensor(np.stack([lang_table[s] for _, s in batch["lang"]]), dtype=torch.float32)
    if cfg.cameras:
        img = torch.as_tensor(batch["images"])  # (B, n_obs, n_cam, H, W, 3)
        obs["images"] = img.permute(0, 1, 2, 5, 3, 4).float() / 255.0
    return obs


def prepare_sources(
    by_source: Mapping[str, Sequence[EpisodeLike]], cfg: PolicyConfig, tcfg: TrainConfig,
    reuse: Mapping[str, object] | None = None, *, mode: str = "per-source", station: object | None = None,
) -> list[SourceData]:
    """Build normalised sources.

    Parameters
    ----------
    by_source : mapping of str to sequence of EpisodeLike
        Episodes per source.
    cfg : PolicyConfig
        Horizon, observation steps, objects and cameras.
    tcfg : TrainConfig
        Its low-motion filter.
    reuse : mapping of str to SourceNormalizers or None
        per-source: normalisers of sources already in a checkpoint, kept instead of refitted.
    mode : str
        "per-source" (each source fitted on its own windows), "station" (one normaliser for all) or
        "workspace" (one for all, object positions pooled over slots: `fit_normalizers`).
    station : SourceNormalizers or None
        station, workspace: an init's normaliser; without one, one fitted on all sources' windows pooled.

    Returns
    -------
    list of SourceData
        One per source, in `by_source` order.

    Raises
    ------
    ValueError
        A source's state dimension differs from the model's.
    """
    windows = []
    for name, eps in by_source.items():
        w = cut_windows(name, eps, horizon=cfg.horizon, n_obs_steps=cfg.n_obs_steps,
                        use_objects=cfg.objects_dim > 0, cameras=cfg.cameras, low_motion_filter=tcfg.low_motion_filter)
        got = w.state.shape[2]
        if got != cfg.state_dim:
            raise ValueError(f"source {name!r}: state has {got} dims but the model expects {cfg.state_dim}")
        windows.append(w)
    if mode in SHARED_MODES:
        shared = station if station is not None else fit_normalizers(windows, pooled_objects=mode == "workspace")
        if station is not None:
            for w in windows:
                _warn_if_clipped(w, shared)  # type: ignore[arg-type]
        return [normalized_source(w, shared) for w in windows]  # type: ignore[arg-type]
    return [normalized_source(w, (reuse or {}).get(w.name) or fit_normalizers([w])) for w in windows]  # type: ignore[arg-type]


CLIPPED_SHARE = 0.10  # a dimension clipped in more of the samples than this is reported


def clipped_dims(w: SourceWindows, normalizers: SourceNormalizers) -> dict[str, list[tuple[int, float]]]:
    """Dimensions of `w` that an inherited normaliser clips in more than CLIPPED_SHARE of the samples.

    A finetune in station or workspace mode keeps its init's normaliser, fitted on the pretraining
    data; values beyond its range are clipped at ±CLIP, so the policy cannot tell them apart. The
    slots of objects absent from every sample of `w` (zero padding) are never reported.

    Parameters
    ----------
    w : SourceWindows
        The finetuning source's raw windows.
    normalizers : SourceNormalizers
        The inherited normalisers.

    Returns
    -------
    dict of str to list of (int, float)
        For "state" and "action": (dimension, share of the values clipped) of each dimension over
        the threshold; empty lists when none is.
    """
    out: dict[str, list[tuple[int, float]]] = {}
    for name, raw, norm in (("state", w.state, normalizers.state), ("action", w.action, normalizers.action)):
        share = norm.clipped(raw).mean(axis=(0, 1))
        if name == "state":
            share[_absent_object_dims(raw)] = 0.0  # an absent object's padding carries nothing to lose
        out[name] = [(int(d), float(share[d])) for d in np.flatnonzero(share > CLIPPED_SHARE)]
    return out


def _absent_object_dims(state: np.ndarray) -> np.ndarray:
    """(S,) bool: the dimensions of object slots whose presence bit is 0 in every sample and step."""
    out = np.zeros(state.shape[-1], dtype=bool)
    if (state.shape[-1] - PROPRIO_DIM) % SLOT_DIM:  # not slots of this layout: nothing is known absent
        return out
    for base in range(PROPRIO_DIM, state.shape[-1] - SLOT_DIM + 1, SLOT_DIM):
        if not (state[..., base + SLOT_PRESENT] > 0.5).any():
            out[base:base + SLOT_DIM] = True
    return out


def _warn_if_clipped(w: SourceWindows, normalizers: SourceNormalizers) -> None:
    for name, dims in clipped_dims(w, normalizers).items():
        if dims:
            shown = ", ".join(f"{d} ({share:.0%})" for d, share in dims[:8]) + (" ..." if len(dims) > 8 else "")
            warnings.warn(f"source {w.name!r}: {len(dims)} {name} dimension(s) lie outside the init's station "
                          f"normaliser and are clipped at ±{CLIP:g} in more than {CLIPPED_SHARE:.0%} of the samples "
                          f"(dimension: share clipped): {shown}; the finetune cannot tell those values apart",
                          stacklevel=2)


def train(
    episodes: Sequence[EpisodeLike],
    cfg: PolicyConfig,
    tcfg: TrainConfig,
    *,
    tasks: Sequence[str] | None = None,
    init: Checkpoint | None = None,
    text: TextEncoder | None = None,
    progress: Callable[[int, float], None] | None = None,
    snapshot_every: int = 0,
    snapshot: Callable[[int, Checkpoint], None] | None = None,
    state_path: str | os.PathLike[str] | None = None,
    state_every: int = 0,
) -> TrainResult:
    """Train (from scratch, or finetune from `init`) on the episodes of `tasks`; returns an EMA checkpoint.

    With `init`, the architecture comes from the checkpoint (only inference settings of `cfg`
    are honoured) and its normalisers/instructions are kept next to the new sources'.

    Resuming: with `state_path` and `state_every` > 0 the full training state (weights, EMA,
    optimiser, both random generators, losses) is written atomically there every `state_every`
    steps; a run that finds a state file of the same run (same data, model and optimisation
    settings; fingerprinted) continues from it and ends with the same weights as an uninterrupted
    run. The caller removes it once the checkpoint is saved.

    Parameters
    ----------
    episodes : sequence of EpisodeLike
        The demonstrations.
    cfg : PolicyConfig
        The model (ignored for the architecture when finetuning).
    tcfg : TrainConfig
        Optimisation settings and the seed of every random draw.
    tasks : sequence of str or None
        The tasks (sources) to train on; default all.
    init : Checkpoint or None
        Finetune from this checkpoint.
    text : TextEncoder or None
        The language encoder (shared to load it once).
    progress : callable or None
        Called with (step, loss) after each step.
    snapshot_every : int
        Call `snapshot` every this many steps (0: never).
    snapshot : callable or None
        Called with (step, EMA checkpoint so far).
    state_path : str or os.PathLike or None
        The resumable training state file.
    state_every : int
        Write it every this many steps (0: never).

    Returns
    -------
    TrainResult
        The EMA checkpoint, per-step losses, timing, the last raw weights and the resumed step.

    Raises
    ------
    ValueError
        Bad data or settings, or a state file of another run.
    """
    torch.set_num_threads(tcfg.threads)
    torch.manual_seed(tcfg.seed)
    if init is not None:
        cfg = replace(init.config, num_inference_steps=cfg.num_inference_steps)
    by_source = group_by_task(episodes, tasks)
    mode = normalizer_mode(tcfg, init)
    station = next(iter(init.normalizers.values())) if (init is not None and mode in SHARED_MODES) else None
    sources = prepare_sources(by_source, cfg, tcfg, mode=mode, station=station)
    text = text or TextEncoder(init.lang_cache if init else None)
    instr = sorted({s for src in sources for s in src.instructions})
    lang_table = dict(zip(instr, text.embed(instr))) if cfg.use_language else {}

    model = DiTNoisePredictor(cfg)
    if init is not None:
        model.load_state_dict(init.model_state, strict=True)
    ema = EMA(model, max_decay=tcfg.ema_decay)
    opt = torch.optim.AdamW(model.parameters(), lr=tcfg.lr, weight_decay=tcfg.weight_decay)
    sched = NoiseSchedule(cfg.num_train_steps)
    sampler = BalancedSampler(sources, tcfg.weights, seed=tcfg.seed)
    gen = torch.Generator().manual_seed(tcfg.seed + 1)
    w_snr = sched.min_snr_weights(tcfg.min_snr_gamma) if tcfg.min_snr_gamma > 0 else None

    losses: list[float] = []
    start, elapsed0 = 0, 0.0
    fingerprint = run_fingerprint(cfg, tcfg, by_source, init) if state_path is not None else ""
    if state_path is not None and Path(state_path).exists():
        start, elapsed0 = _load_state(Path(state_path), fingerprint, model, ema, opt, sampler, gen, losses)
    t0 = time.perf_counter() - elapsed0
    model.train()
    params = list(model.parameters())  # listed once (the module walk is not free at every step)
    for step in range(start, tcfg.steps):
        for g in opt.param_groups:
            g["lr"] = lr_at(step, tcfg)
        batch = sampler.sample(tcfg.batch_size)
        x0 = torch.as_tensor(batch["action"], dtype=torch.float32)
        obs = to_torch_obs(batch, lang_table, cfg)
        noise = torch.randn(x0.shape, generator=gen)
        k = torch.randint(0, cfg.num_train_steps, (x0.shape[0],), generator=gen)
        per = (model(sched.add_noise(x0, noise, k), k, obs) - noise).pow(2).mean(dim=(1, 2))
        loss = (per * w_snr[k]).mean() if w_snr is not None else per.mean()
        opt.zero_grad(set_to_none=True)
        loss.backward()
        torch.nn.utils.clip_grad_norm_(params, tcfg.grad_clip)
        opt.step()
        ema.update(model)
        losses.append(float(loss.item()))
        if progress is not None:
            progress(step, losses[-1])
        if snapshot is not None and snapshot_every > 0 and (step + 1) % snapshot_every == 0 and step + 1 < tcfg.steps:
            snapshot(step + 1, _checkpoint(cfg, tcfg, ema, sources, by_source, init, lang_table, losses,
                                           time.perf_counter() - t0, step + 1, mode))
        if state_path is not None and state_every > 0 and (step + 1) % state_every == 0 and step + 1 < tcfg.steps:
            _save_state(Path(state_path), fingerprint, step + 1, time.perf_counter() - t0, model, ema, opt,
                        sampler, gen, losses)
    seconds = time.perf_counter() - t0

    ckpt = _checkpoint(cfg, tcfg, ema, sources, by_source, init, lang_table, losses, seconds, tcfg.steps, mode)
    sps = tcfg.steps * tcfg.batch_size / seconds if seconds > 0 else float("nan")
    return TrainResult(checkpoint=ckpt, losses=losses, seconds=seconds, samples_per_s=sps, resumed_from=start,
                       raw_state={k: v.detach().clone() for k, v in model.state_dict().items()})


def _checkpoint(cfg: PolicyConfig, tcfg: TrainConfig, ema: EMA, sources: Sequence[SourceData],
                by_source: Mapping[str, object], init: Checkpoint | None, lang_table: Mapping[str, np.ndarray],
                losses: Sequence[float], seconds: float, steps_done: int, mode: str = "per-source") -> Checkpoint:
    """EMA checkpoint with every source's normaliser (the init's plus the new ones; in station mode
    they are all the one station normaliser) and the mode in info["normalizer"]."""
    normalizers = dict(init.normalizers) if init else {}
    instr_source = dict(init.instr_source) if init else {}
    for src in sources:
        normalizers[src.name] = src.normalizers
        for s in src.instructions:
            instr_source[s] = src.name
    prev_info = init.info if init else {}
    info = {
        "steps": steps_done,
        "total_steps": int(prev_info.get("total_steps", 0)) + steps_done,
        "batch_size": tcfg.batch_size,
        "lr": tcfg.lr,
        "min_snr_gamma": tcfg.min_snr_gamma,
        "train_seconds": seconds,
        "final_loss": float(np.mean(losses[-50:])) if len(losses) else float("nan"),
        "tasks": sorted(by_source),
        "episodes": {s.name: s.n_episodes for s in sources},
        "samples": {s.name: len(s) for s in sources},
        "init": prev_info.get("tasks", []) if init else [],
        "low_motion_filter": tcfg.low_motion_filter,
        "seed": tcfg.seed,
        "normalizer": mode,
        "task_version": _task_version(),
    }
    return Checkpoint(
        config=cfg,
        model_state={k: v.detach().clone() for k, v in ema.model.state_dict().items()},
        normalizers=normalizers,
        instr_source=instr_source,
        lang_cache={**(init.lang_cache if init else {}), **lang_table},
        info=info,
    )


STATE_FORMAT = "lbmstats-policy-train-state/1"


def run_fingerprint(cfg: PolicyConfig, tcfg: TrainConfig, by_source: Mapping[str, Sequence[EpisodeLike]],
                    init: Checkpoint | None) -> str:
    """SHA-256 over what determines a training run's result.

    Parameters
    ----------
    cfg : PolicyConfig
        Model settings.
    tcfg : TrainConfig
        Optimisation settings (the thread count is left out).
    by_source : mapping of str to sequence of EpisodeLike
        Episodes per source.
    init : Checkpoint or None
        The init checkpoint (its weights enter the hash).

    Returns
    -------
    str
        Hex digest over settings, every episode's seed, instruction and actions, and the init weights.
    """
    h = hashlib.sha256()
    h.update(cfg.to_json().encode())
    t = dataclasses.asdict(tcfg)
    t.pop("threads")
    h.update(json.dumps(t, sort_keys=True, default=str).encode())
    for name in sorted(by_source):
        h.update(name.encode())
        for e in by_source[name]:
            h.update(f"{e.seed}:{e.instruction}".encode())
            h.update(np.ascontiguousarray(e.actions, dtype=np.float64).tobytes())
    if init is not None:
        for k in sorted(init.model_state):
            h.update(k.encode())
            h.update(init.model_state[k].detach().cpu().numpy().tobytes())
    return h.hexdigest()


def _save_state(path: Path, fingerprint: str, step: int, elapsed: float, model: torch.nn.Module, ema: EMA,
                opt: torch.optim.Optimizer, sampler: BalancedSampler, gen: torch.Generator,
                losses: Sequence[float]) -> None:
    from lbmstats.atomic import atomic_write_bytes

    buf = io.BytesIO()
    torch.save({
        "format": STATE_FORMAT, "fingerprint": fingerprint, "step": step, "elapsed": elapsed,
        "model": model.state_dict(), "ema": ema.model.state_dict(), "ema_step": ema.step,
        "opt": opt.state_dict(), "sampler_rng": sampler.rng.bit_generator.state,
        "gen": gen.get_state(), "torch_rng": torch.get_rng_state(), "losses": list(losses),
    }, buf)
    atomic_write_bytes(path, buf.getvalue())


def _load_state(path: Path, fingerprint: str, model: torch.nn.Module, ema: EMA, opt: torch.optim.Optimizer,
                sampler: BalancedSampler, gen: torch.Generator, losses: list[float]) -> tuple[int, float]:
    """Restore a state file written by _save_state into the live objects; (step, elapsed seconds)."""
    try:
        st: dict[str, Any] = torch.load(path, map_location="cpu", weights_only=False)
        ok = isinstance(st, dict) and st.get("format") == STATE_FORMAT
    except Exception as exc:  # noqa: BLE001 - any unreadable file gets the same one line
        raise ValueError(f"{path}: not a training-state file ({type(exc).__name__}); delete it to start over") from None
    if not ok:
        raise ValueError(f"{path}: not a training-state file; delete it to start over")
    if st["fingerprint"] != fingerprint:
        raise ValueError(f"{path}: training state of a different run (other data, settings or init); "
                         "delete it to start over, or write this run to another -o")
    model.load_state_dict(st["model"])
    ema.model.load_state_dict(st["ema"])
    ema.step = int(st["ema_step"])
    opt.load_state_dict(st["opt"])
    sampler.rng.bit_generator.state = st["sampler_rng"]
    gen.set_state(st["gen"])
    torch.set_rng_state(st["torch_rng"])
    losses.extend(float(x) for x in st["losses"])
    return int(st["step"]), float(st["elapsed"])


def state_path_for(out: str | os.PathLike[str]) -> Path:
    """Where the CLI keeps the resumable training state of checkpoint `out`.

    Parameters
    ----------
    out : str or os.PathLike
        The checkpoint path.

    Returns
    -------
    Path
        ``<out>.train-state`` next to it.
    """
    out = Path(out)
    return out.with_name(out.name + ".train-state")


def _task_version() -> int | None:
    """lbmstats_sim's task-definition version the demonstrations were recorded under (None without the sim).

    `lbmstats_sim.demos.read_episodes` refuses files of any other version, so it is the current one."""
    try:
        from lbmstats_sim.tasks import TASK_VERSION
    except ImportError:
        return None
    return int(TASK_VERSION)
