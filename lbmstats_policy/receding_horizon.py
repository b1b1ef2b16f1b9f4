"""Receding-horizon control: the trained DiT run as a `lbmstats_sim.policy.Policy`.

(Not an *executor*: that word names the campaign runners of `lbmstats_sim.executors`.)

At control step t (10 Hz) with an empty action queue the policy denoises a chunk
â_t .. â_{t+15} from the observations at t-1 and t (at t = 0 the first observation is
repeated), un-normalises it with its data source's normaliser, projects rotations
back onto valid 6D encodings, and queues â_t .. â_{t+7}: chunk step 0 is executed
at the step that planned it.  After 8 executed actions it replans.
"""

from __future__ import annotations

import functools
import hashlib
import os
from collections import deque
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, Sequence

import numpy as np
import torch

from lbmstats.action_observation import ACTION_ROT_SLICES, orthonormalize_rot6d

from .checkpoint import Checkpoint, load_checkpoint
from .model import DiTNoisePredictor
from .schedule import NoiseSchedule
from .text import TextEncoder


class DiffusionPolicy:
    """Policy protocol: reset(instruction, seed), act(obs) -> (20,) float32."""

    def __init__(
        self,
        ckpt: Checkpoint,
        *,
        source: str | None = None,
        num_inference_steps: int | None = None,
        n_action_steps: int | None = None,
        text: TextEncoder | None = None,
        threads: int = 1,
    ) -> None:
        torch.set_num_threads(threads)
        self.ckpt = ckpt
        self.cfg = ckpt.config
        self.model = DiTNoisePredictor(self.cfg)
        self.model.load_state_dict(ckpt.model_state, strict=True)
        self.model.eval()
        self.sched = NoiseSchedule(self.cfg.num_train_steps)
        self.num_inference_steps = num_inference_steps or self.cfg.num_inference_steps
        self.n_action_steps = n_action_steps or self.cfg.n_action_steps
        if not 1 <= self.n_action_steps <= self.cfg.horizon:
            raise ValueError(f"n_action_steps must be in [1, {self.cfg.horizon}]")
        if source is not None and source not in ckpt.normalizers:
            raise ValueError(f"source {source!r} is not in the checkpoint (has {sorted(ckpt.normalizers)})")
        self.fixed_source = source
        self.text = text or TextEncoder(ckpt.lang_cache)
        self.history: deque[dict[str, np.ndarray]] = deque(maxlen=self.cfg.n_obs_steps)
        self.queue: deque[np.ndarray] = deque()
        self.n_plans = 0
        self.instruction = ""
        self.source = source or next(iter(ckpt.normalizers))
        self.gen = torch.Generator().manual_seed(0)
        self._lang: torch.Tensor | None = None

    # -- protocol ---------------------------------------------------------------------------
    def reset(self, instruction: str, seed: int) -> None:
        """Start an episode: clear history/queue, seed the sampler, look up language and source.

        Parameters
        ----------
        instruction : str
            The episode's instruction (selects the source's normaliser and the language embedding).
        seed : int
            The trial seed; the DDIM start noise of the episode is drawn from a generator seeded with it.
        """
        self.instruction = instruction
        self.history.clear()
        self.queue.clear()
        self.n_plans = 0
        self.gen = torch.Generator().manual_seed(int(seed))
        self.source = self.fixed_source or self._source_for(instruction)
        if self.cfg.use_language:
            self._lang = torch.as_tensor(self.text.embed([instruction]), dtype=torch.float32)

    def act(self, obs: dict[str, Any]) -> np.ndarray:
        """Next action; replans when the queue of executed-chunk steps is empty.

        Parameters
        ----------
        obs : dict
            proprio (29,), objects (OBJECTS_DIM,) and images/<camera> as the checkpoint needs them.

        Returns
        -------
        numpy.ndarray
            (20,) float32 action.

        Raises
        ------
        ValueError
            The observation's state does not have the checkpoint's state dimension.
        """
        frame = self._frame(obs)
        if not self.history:
            for _ in range(self.cfg.n_obs_steps):
                self.history.append(frame)
        else:
            self.history.append(frame)
        if not self.queue:
            chunk = self.predict_chunk(list(self.history))
            self.n_plans += 1
            self.queue.extend(chunk[: self.n_action_steps])
        return self.queue.popleft()

    # -- internals --------------------------------------------------------------------------
    def _source_for(self, instruction: str) -> str:
        """Normaliser source of an instruction: exact match, else the nearest known instruction."""
        known = self.ckpt.instr_source
        if instruction in known:
            return known[instruction]
        if len(self.ckpt.normalizers) == 1 or not known or not self.cfg.use_language:
            return next(iter(self.ckpt.normalizers))
        names = sorted(known)
        emb = self.text.embed(names + [instruction])
        sims = emb[:-1] @ emb[-1]
        return known[names[int(np.argmax(sims))]]

    def _frame(self, obs: dict[str, Any]) -> dict[str, np.ndarray]:
        parts = [np.asarray(obs["proprio"], dtype=np.float32)]
        if self.cfg.objects_dim:
            parts.append(np.asarray(obs["objects"], dtype=np.float32))
        frame = {"state": np.concatenate(parts)}
        if frame["state"].shape != (self.cfg.state_dim,):
            raise ValueError(f"observation state has shape {frame['state'].shape}, the policy expects "
                             f"({self.cfg.state_dim},)")
        for c in self.cfg.cameras:
            frame[c] = np.asarray(obs[f"images/{c}"], dtype=np.uint8)
        return frame

    @torch.no_grad()
    def predict_chunk(self, window: Sequence[dict[str, np.ndarray]]) -> np.ndarray:
        """Raw (un-normalised) action chunk for an observation window, rot6d parts orthonormalised.

        Parameters
        ----------
        window : sequence of dict
            n_obs frames, oldest first: ``state`` and one image per camera.

        Returns
        -------
        numpy.ndarray
            (horizon, 20) float32.
        """
        cfg = self.cfg
        norms = self.ckpt.normalizers[self.source]
        state = norms.state.normalize(np.stack([f["state"] for f in window]))
        obs: dict[str, torch.Tensor] = {"state": torch.as_tensor(state)[None]}
        if cfg.use_language:
            assert self._lang is not None, "reset() must be called before act()"
            obs["lang"] = self._lang
        if cfg.cameras:
            img = np.stack([np.stack([f[c] for c in cfg.cameras]) for f in window])  # (n_obs, n_cam, H, W, 3)
            obs["images"] = torch.as_tensor(img).permute(0, 1, 4, 2, 3).float()[None] / 255.0
        cond = self.model.condition(obs)
        x0 = self.sched.ddim_sample(
            lambda x, t: self.model.forward_with_cond(x, t, cond),
            (1, cfg.horizon, cfg.action_dim),
            self.num_inference_steps,
            generator=self.gen,
        )
        chunk = norms.action.unnormalize(x0[0].numpy())
        for sl in ACTION_ROT_SLICES:
            chunk[:, sl] = orthonormalize_rot6d(chunk[:, sl])
        return chunk.astype(np.float32)


@functools.lru_cache(maxsize=4)
def _cached_checkpoint(path: str, mtime_ns: int) -> Checkpoint:
    return load_checkpoint(path)


@dataclass
class CheckpointPolicyFactory:
    """A `lbmstats_sim.policy.PolicyFactory` for one checkpoint: picklable, zero-argument.

    Calling it builds a `DiffusionPolicy` from the checkpoint at `path` (for campaign process pools
    and Ray workers, which build their own instances).

    `lang` carries precomputed embeddings of instructions the checkpoint has not seen
    (e.g. paraphrases), so workers need not load the text encoder.
    """

    path: str
    source: str | None = None
    num_inference_steps: int | None = None
    n_action_steps: int | None = None
    lang: dict[str, np.ndarray] = field(default_factory=dict, repr=False)
    # the checkpoint's content (SHA-256 prefix): in the repr, hence in the campaign's configuration
    # hash, so a resumed campaign never reuses rollouts of an older file at the same path
    digest: str = field(init=False, default="")

    def __post_init__(self) -> None:
        self.path = os.fspath(Path(self.path).resolve())
        h = hashlib.sha256()
        with open(self.path, "rb") as f:
            for block in iter(lambda: f.read(1 << 20), b""):
                h.update(block)
        self.digest = h.hexdigest()[:16]

    def with_instructions(self, instructions: Sequence[str], text: TextEncoder | None = None) -> "CheckpointPolicyFactory":
        """Precompute embeddings of `instructions` here (once) and carry them to the workers.

        The checkpoint's own embeddings always win for its instructions; only new ones are embedded.

        Parameters
        ----------
        instructions : sequence of str
            The instructions the campaign will give.
        text : TextEncoder or None
            An encoder to share between factories, so MiniLM loads at most once per process.

        Returns
        -------
        CheckpointPolicyFactory
            This factory.
        """
        ck = self._ckpt()
        if ck.config.use_language:
            # the checkpoint's own embeddings always win for its instructions; only new ones are embedded
            known = {s: ck.lang_cache[s] for s in instructions if s in ck.lang_cache}
            missing = sorted({s for s in instructions if s not in ck.lang_cache and s not in self.lang})
            if missing:
                enc = text if text is not None else TextEncoder()
                self.lang.update(zip(missing, enc.embed(missing)))
            self.lang.update(known)
        return self

    def _ckpt(self) -> Checkpoint:
        return _cached_checkpoint(self.path, Path(self.path).stat().st_mtime_ns)

    def __call__(self) -> DiffusionPolicy:
        ck = self._ckpt()
        return DiffusionPolicy(
            ck,
            source=self.source,
            num_inference_steps=self.num_inference_steps,
            n_action_steps=self.n_action_steps,
            text=TextEncoder({**ck.lang_cache, **self.lang}),
        )
