"""Observation encoders: state MLP input, shared per-camera image encoder, language projection.

Observation batch keys (all already normalised / preprocessed):
  "state": (B, n_obs, S) float — proprio (+ privileged objects)
  "images": (B, n_obs, n_cam, 3, H, W) float in [0, 1]   (only when cameras are configured)
  "lang": (B, lang_dim) float — frozen MiniLM sentence embedding
"""

from __future__ import annotations

import torch
from torch import nn
from torch.nn import functional as F

from .config import PolicyConfig


class SpatialSoftmax(nn.Module):
    """Expected (x, y) image coordinate of each channel's softmax map -> (B, 2C)."""

    def forward(self, feat: torch.Tensor) -> torch.Tensor:
        """Expected image coordinates of each channel's softmax attention.

        Parameters
        ----------
        feat : torch.Tensor
            (B, C, H, W) feature maps.

        Returns
        -------
        torch.Tensor
            (B, 2C): the C expected x, then the C expected y, in [-1, 1].
        """
        b, c, h, w = feat.shape
        attn = F.softmax(feat.flatten(2), dim=-1).view(b, c, h, w)
        ys = torch.linspace(-1, 1, h, device=feat.device)
        xs = torch.linspace(-1, 1, w, device=feat.device)
        ex = (attn.sum(2) * xs).sum(-1)
        ey = (attn.sum(3) * ys).sum(-1)
        return torch.cat([ex, ey], dim=-1)


class ConvImageEncoder(nn.Module):
    """Small conv net + spatial softmax, trained end to end and shared across cameras."""

    def __init__(self, out_dim: int) -> None:
        super().__init__()

        def blk(ci: int, co: int, k: int, s: int) -> list[nn.Module]:
            return [nn.Conv2d(ci, co, k, s, k // 2), nn.GroupNorm(8, co), nn.ReLU()]

        self.net = nn.Sequential(*blk(3, 32, 5, 2), *blk(32, 64, 3, 2), *blk(64, 64, 3, 1), nn.Conv2d(64, 64, 1))
        self.pool = SpatialSoftmax()
        self.proj = nn.Linear(128, out_dim)

    def forward(self, img: torch.Tensor) -> torch.Tensor:
        """Image features of the small conv net (spatial-softmax keypoints, projected).

        Parameters
        ----------
        img : torch.Tensor
            (N, 3, H, W) in [0, 1].

        Returns
        -------
        torch.Tensor
            (N, out_dim).
        """
        return self.proj(self.pool(self.net(img * 2.0 - 1.0)))


class ClipImageEncoder(nn.Module):
    """CLIP vision tower (e.g. ViT-B/16) loaded from a local directory, fine-tuned end to end."""

    def __init__(self, path: str, out_dim: int) -> None:
        super().__init__()
        from pathlib import Path

        if not path or not Path(path).is_dir():
            raise ValueError(f"image_encoder='clip' needs clip_path to a local CLIP model directory, got {path!r}")
        from transformers import CLIPVisionConfig, CLIPVisionModel

        self.clip = CLIPVisionModel.from_pretrained(path, local_files_only=True)
        vc: CLIPVisionConfig = self.clip.config
        self.res = int(vc.image_size)
        self.proj = nn.Linear(int(vc.hidden_size), out_dim)
        self.register_buffer("mean", torch.tensor([0.4815, 0.4578, 0.4082]).view(1, 3, 1, 1), persistent=False)
        self.register_buffer("std", torch.tensor([0.2686, 0.2613, 0.2758]).view(1, 3, 1, 1), persistent=False)

    def forward(self, img: torch.Tensor) -> torch.Tensor:
        """CLIP vision features (resized, CLIP-normalised, pooled, projected).

        Parameters
        ----------
        img : torch.Tensor
            (N, 3, H, W) in [0, 1].

        Returns
        -------
        torch.Tensor
            (N, out_dim).
        """
        x = F.interpolate(img, size=(self.res, self.res), mode="bilinear", align_corners=False)
        x = (x - self.mean) / self.std
        return self.proj(self.clip(pixel_values=x).pooler_output)


class ObsEncoder(nn.Module):
    """Concatenate state, per-camera image features and projected language; MLP to d_model.

    With ``lang_conditioning="add"`` the instruction skips the MLP: its own embedding (linear,
    layer norm, MLP) is added to the MLP's output, so it reaches every block's adaLN modulation
    and the observation token directly, as DiT conditions on a class label."""

    def __init__(self, cfg: PolicyConfig) -> None:
        super().__init__()
        self.cfg = cfg
        n_in = cfg.n_obs_steps * cfg.state_dim
        self.image: nn.Module | None = None
        if cfg.cameras:
            if cfg.image_encoder == "clip":
                self.image = ClipImageEncoder(cfg.clip_path, cfg.image_feat_dim)
            else:
                self.image = ConvImageEncoder(cfg.image_feat_dim)
            # which camera a feature came from: a learned per-camera offset
            self.cam_emb = nn.Parameter(torch.zeros(len(cfg.cameras), cfg.image_feat_dim))
            n_in += cfg.n_obs_steps * len(cfg.cameras) * cfg.image_feat_dim
        d = cfg.d_model
        self.lang: nn.Module | None = None
        self.lang_emb: nn.Module | None = None
        if cfg.use_language and cfg.lang_conditioning == "concat":
            self.lang = nn.Linear(cfg.lang_dim, cfg.lang_proj_dim)
            n_in += cfg.lang_proj_dim
        elif cfg.use_language:
            # the MiniLM vector is unit-norm (entries ~0.05): the layer norm gives its hidden features unit
            # scale whatever the embedding's; the last Linear (learnt) sets the term's size in the sum
            self.lang_emb = nn.Sequential(nn.Linear(cfg.lang_dim, d), nn.LayerNorm(d), nn.SiLU(), nn.Linear(d, d))
        self.mlp = nn.Sequential(nn.Linear(n_in, d), nn.SiLU(), nn.Linear(d, d))

    def forward(self, obs: dict[str, torch.Tensor]) -> torch.Tensor:
        """The observation conditioning vector: state window, image features (with camera embeddings) and language.

        Parameters
        ----------
        obs : dict of str to torch.Tensor
            ``state`` (B, n_obs, S), ``images`` (B, n_obs, n_cam, 3, H, W) when the encoder uses images,
            ``lang`` (B, lang_dim) sentence embeddings when it uses language.

        Returns
        -------
        torch.Tensor
            (B, d_model).
        """
        state = obs["state"]
        b = state.shape[0]
        parts = [state.reshape(b, -1)]
        if self.image is not None:
            imgs = obs["images"]  # (B, n_obs, n_cam, 3, H, W)
            _, n_obs, n_cam = imgs.shape[:3]
            feat = self.image(imgs.reshape(b * n_obs * n_cam, *imgs.shape[3:]))
            feat = feat.view(b, n_obs, n_cam, -1) + self.cam_emb
            parts.append(feat.reshape(b, -1))
        if self.lang is not None:
            parts.append(self.lang(obs["lang"]))
        cond = self.mlp(torch.cat(parts, dim=-1))
        if self.lang_emb is not None:
            cond = cond + self.lang_emb(obs["lang"])
        return cond
