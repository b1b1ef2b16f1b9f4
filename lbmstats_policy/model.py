"""DiT noise-prediction network with adaLN-Zero conditioning.

Parametrisation: the DiT output F is either ε̂ itself ("eps") or an x̂_0 head from which
ε̂ = (x_k - sqrt(ᾱ_k) F) / sqrt(1-ᾱ_k) ("x0", the default).  The training loss is the DDPM
ε-MSE in both cases; with "x0" it equals SNR_k · ||x_0 - F||², so the observation-dependent
part of the target no longer has to be multiplied by sqrt(SNR_k) (1e-3 .. 40 over the cosine
schedule) inside the network, which made the plain ε head learn the observation far more slowly
on CPU-sized budgets (measured; see docs/policy.md).

Tokens are the steps of the (noisy, normalised) action chunk.  Every block
is modulated (shift, scale, gate) by a conditioning vector
c = MLP(sinusoidal(k)) + ObsEncoder(observations), k the diffusion step.
adaLN-Zero (Peebles & Xie 2023): the modulation layers and the output layer
start at zero, so each block starts as the identity and the network output
is exactly zero at initialisation.
"""

from __future__ import annotations

import math

import torch
from torch import nn

from .config import PolicyConfig
from .encoders import ObsEncoder
from .schedule import cosine_alphas_cumprod


def timestep_embedding(t: torch.Tensor, dim: int, max_period: float = 10000.0) -> torch.Tensor:
    """Sinusoidal embedding of integer diffusion steps (cos half, then sin half).

    Parameters
    ----------
    t : torch.Tensor
        (B,) diffusion steps.
    dim : int
        Embedding width (an odd width gets a zero last column).
    max_period : float
        Longest period of the frequencies.

    Returns
    -------
    torch.Tensor
        (B, dim) float32.
    """
    half = dim // 2
    freqs = torch.exp(-math.log(max_period) * torch.arange(half, dtype=torch.float32) / half).to(t.device)
    args = t.float()[:, None] * freqs[None]
    emb = torch.cat([torch.cos(args), torch.sin(args)], dim=-1)
    if dim % 2:
        emb = torch.cat([emb, torch.zeros_like(emb[:, :1])], dim=-1)
    return emb


def _modulate(x: torch.Tensor, shift: torch.Tensor, scale: torch.Tensor) -> torch.Tensor:
    return x * (1 + scale[:, None]) + shift[:, None]


class DiTBlock(nn.Module):
    """Pre-norm transformer block whose norms are modulated by c; residuals gated (adaLN-Zero)."""

    def __init__(self, d: int, n_heads: int, mlp_ratio: float, dropout: float) -> None:
        super().__init__()
        self.norm1 = nn.LayerNorm(d, elementwise_affine=False, eps=1e-6)
        self.attn = nn.MultiheadAttention(d, n_heads, dropout=dropout, batch_first=True)
        self.norm2 = nn.LayerNorm(d, elementwise_affine=False, eps=1e-6)
        hidden = int(d * mlp_ratio)
        self.mlp = nn.Sequential(nn.Linear(d, hidden), nn.GELU(approximate="tanh"), nn.Linear(hidden, d))
        self.ada = nn.Sequential(nn.SiLU(), nn.Linear(d, 6 * d))
        nn.init.zeros_(self.ada[1].weight)
        nn.init.zeros_(self.ada[1].bias)

    def forward(self, x: torch.Tensor, c: torch.Tensor) -> torch.Tensor:
        """Self-attention and MLP, each with adaLN-Zero modulation (shift, scale, gate) from `c`.

        Parameters
        ----------
        x : torch.Tensor
            (B, L, d_model) token features.
        c : torch.Tensor
            (B, d_model) conditioning vector (diffusion step + observation).

        Returns
        -------
        torch.Tensor
            (B, L, d_model).
        """
        s1, sc1, g1, s2, sc2, g2 = self.ada(c).chunk(6, dim=-1)
        h = _modulate(self.norm1(x), s1, sc1)
        x = x + g1[:, None] * self.attn(h, h, h, need_weights=False)[0]
        x = x + g2[:, None] * self.mlp(_modulate(self.norm2(x), s2, sc2))
        return x


class FinalLayer(nn.Module):
    """Modulated norm + linear read-out, both zero-initialised."""

    def __init__(self, d: int, out_dim: int) -> None:
        super().__init__()
        self.norm = nn.LayerNorm(d, elementwise_affine=False, eps=1e-6)
        self.ada = nn.Sequential(nn.SiLU(), nn.Linear(d, 2 * d))
        self.out = nn.Linear(d, out_dim)
        for lin in (self.ada[1], self.out):
            nn.init.zeros_(lin.weight)
            nn.init.zeros_(lin.bias)

    def forward(self, x: torch.Tensor, c: torch.Tensor) -> torch.Tensor:
        """Modulated layer norm and linear projection to the action dimension.

        Parameters
        ----------
        x : torch.Tensor
            (B, L, d_model) token features.
        c : torch.Tensor
            (B, d_model) conditioning vector (diffusion step + observation).

        Returns
        -------
        torch.Tensor
            (B, L, action_dim).
        """
        shift, scale = self.ada(c).chunk(2, dim=-1)
        return self.out(_modulate(self.norm(x), shift, scale))


class DiTNoisePredictor(nn.Module):
    """ε̂(x_k, k | obs): predicts the noise added to a normalised action chunk."""

    def __init__(self, cfg: PolicyConfig) -> None:
        super().__init__()
        self.cfg = cfg
        d = cfg.d_model
        self.in_proj = nn.Linear(cfg.action_dim, d)
        self.pos = nn.Parameter(torch.randn(1, cfg.horizon, d) * 0.02)
        self.t_mlp = nn.Sequential(nn.Linear(d, d), nn.SiLU(), nn.Linear(d, d))
        self.obs_encoder = ObsEncoder(cfg)
        self.blocks = nn.ModuleList(
            [DiTBlock(d, cfg.n_heads, cfg.mlp_ratio, cfg.dropout) for _ in range(cfg.n_layers)]
        )
        self.final = FinalLayer(d, cfg.action_dim)
        # optional extra token carrying the observation condition, which the action tokens attend to
        self.obs_tok = nn.Linear(d, d) if cfg.obs_token else None
        ab = torch.as_tensor(cosine_alphas_cumprod(cfg.num_train_steps), dtype=torch.float32)
        self.register_buffer("alphas_cumprod", ab, persistent=False)

    def condition(self, obs: dict[str, torch.Tensor]) -> torch.Tensor:
        """Observation part of the conditioning vector (computed once per replanning).

        Parameters
        ----------
        obs : dict of str to torch.Tensor
            Network observations (see `ObsEncoder.forward`).

        Returns
        -------
        torch.Tensor
            (B, d_model).
        """
        return self.obs_encoder(obs)

    def core(self, x: torch.Tensor, t: torch.Tensor, obs_cond: torch.Tensor) -> torch.Tensor:
        """Raw DiT output F given a precomputed obs condition; exactly zero at initialisation.

        Parameters
        ----------
        x : torch.Tensor
            (B, horizon, action_dim) noisy normalised action chunks x_k.
        t : torch.Tensor
            (B,) integer diffusion steps k.
        obs_cond : torch.Tensor
            (B, d_model) from `condition`.

        Returns
        -------
        torch.Tensor
            (B, horizon, action_dim).
        """
        c = self.t_mlp(timestep_embedding(t, self.cfg.d_model)) + obs_cond
        h = self.in_proj(x) + self.pos
        if self.obs_tok is not None:
            h = torch.cat([self.obs_tok(obs_cond)[:, None], h], dim=1)
        for blk in self.blocks:
            h = blk(h, c)
        if self.obs_tok is not None:
            h = h[:, 1:]
        return self.final(h, c)

    def dit_output_to_eps(self, f: torch.Tensor, x: torch.Tensor, t: torch.Tensor) -> torch.Tensor:
        """ε̂ from the DiT output F: F itself ("eps") or through an x̂_0 head ("x0": ε̂ = (x - sqrt(ᾱ_k) F) / sqrt(1 - ᾱ_k)).

        Parameters
        ----------
        f : torch.Tensor
            (B, horizon, action_dim) DiT output.
        x : torch.Tensor
            (B, horizon, action_dim) noisy normalised action chunks x_k.
        t : torch.Tensor
            (B,) integer diffusion steps k.

        Returns
        -------
        torch.Tensor
            (B, horizon, action_dim) predicted noise.
        """
        if self.cfg.parametrization == "eps":
            return f
        ab = self.alphas_cumprod[t].view(-1, 1, 1).to(x.dtype)
        return (x - ab.sqrt() * f) / (1 - ab).sqrt()

    def forward_with_cond(self, x: torch.Tensor, t: torch.Tensor, obs_cond: torch.Tensor) -> torch.Tensor:
        """ε̂ for noisy chunks given a precomputed obs condition.

        Parameters
        ----------
        x : torch.Tensor
            (B, horizon, action_dim) noisy normalised action chunks x_k.
        t : torch.Tensor
            (B,) integer diffusion steps k.
        obs_cond : torch.Tensor
            (B, d_model) from `condition`.

        Returns
        -------
        torch.Tensor
            (B, horizon, action_dim) predicted noise.
        """
        return self.dit_output_to_eps(self.core(x, t, obs_cond), x, t)

    def dit(self, x: torch.Tensor, t: torch.Tensor, obs: dict[str, torch.Tensor]) -> torch.Tensor:
        """Raw DiT output F from observations (see `core`).

        Parameters
        ----------
        x : torch.Tensor
            (B, horizon, action_dim) noisy normalised action chunks x_k.
        t : torch.Tensor
            (B,) integer diffusion steps k.
        obs : dict of str to torch.Tensor
            Network observations.

        Returns
        -------
        torch.Tensor
            (B, horizon, action_dim).
        """
        return self.core(x, t, self.condition(obs))

    def forward(self, x: torch.Tensor, t: torch.Tensor, obs: dict[str, torch.Tensor]) -> torch.Tensor:
        """ε̂(x_k, k | obs), the noise predicted for noisy chunks.

        Parameters
        ----------
        x : torch.Tensor
            (B, horizon, action_dim) noisy normalised action chunks x_k.
        t : torch.Tensor
            (B,) integer diffusion steps k.
        obs : dict of str to torch.Tensor
            Network observations.

        Returns
        -------
        torch.Tensor
            (B, horizon, action_dim).
        """
        return self.forward_with_cond(x, t, self.condition(obs))
