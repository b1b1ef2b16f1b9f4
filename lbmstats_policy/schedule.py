"""Cosine noise schedule, DDPM ε-prediction training targets and DDIM sampling.

Forward process: x_t = sqrt(ᾱ_t) x_0 + sqrt(1 - ᾱ_t) ε, ε ~ N(0, I), with the
cosine schedule of Nichol & Dhariwal (2021): ᾱ(t) = f(t)/f(0),
f(t) = cos²(((t/T) + s)/(1 + s) · π/2), betas clipped at 0.999.

DDIM (Song et al. 2021, η = 0) is deterministic: from ε̂ it forms
x̂_0 = (x_t - sqrt(1-ᾱ_t) ε̂)/sqrt(ᾱ_t), clips it to the normalised range
±1.5 (the normaliser's clip, not ±1), recomputes ε̂ consistent with the
clipped x̂_0, and jumps to x_{t'} = sqrt(ᾱ_{t'}) x̂_0 + sqrt(1-ᾱ_{t'}) ε̂.
"""

from __future__ import annotations

import math
from typing import Callable

import numpy as np
import torch

X0_CLIP = 1.5


def cosine_alphas_cumprod(num_steps: int, s: float = 0.008, max_beta: float = 0.999) -> np.ndarray:
    """ᾱ_t for t = 0..num_steps-1 under the cosine schedule (float64).

    Parameters
    ----------
    num_steps : int
        Training diffusion steps T (>= 1).
    s : float
        The schedule's offset.
    max_beta : float
        Cap on each β_t.

    Returns
    -------
    numpy.ndarray
        (num_steps,) decreasing ᾱ_t.

    Raises
    ------
    ValueError
        num_steps < 1.
    """
    if num_steps < 1:
        raise ValueError("num_steps must be >= 1")
    f = lambda u: math.cos((u / num_steps + s) / (1 + s) * math.pi / 2) ** 2  # noqa: E731
    betas = np.array([min(1 - f(i + 1) / f(i), max_beta) for i in range(num_steps)])
    return np.cumprod(1.0 - betas)


class NoiseSchedule:
    """Holds ᾱ_t and implements noising (training) and DDIM denoising (inference)."""

    def __init__(self, num_train_steps: int = 100) -> None:
        self.num_train_steps = num_train_steps
        self.alphas_cumprod = torch.as_tensor(cosine_alphas_cumprod(num_train_steps), dtype=torch.float64)

    def min_snr_weights(self, gamma: float) -> torch.Tensor:
        """The min-SNR loss weight of each timestep, min(SNR_t, γ) / SNR_t with SNR_t = ᾱ_t / (1 - ᾱ_t)
        (Hang et al. 2023): noise-prediction errors at low noise, where SNR is large, count less.

        Parameters
        ----------
        gamma : float
            The cap γ > 0.

        Returns
        -------
        torch.Tensor
            (num_train_steps,) float32 weights in (0, 1].

        Raises
        ------
        ValueError
            When `gamma` is not positive.
        """
        if gamma <= 0:
            raise ValueError(f"the min-SNR cap must be positive, got {gamma}")
        ab = self.alphas_cumprod.float()
        snr = ab / (1 - ab)
        return torch.clamp(snr, max=gamma) / snr

    def add_noise(self, x0: torch.Tensor, noise: torch.Tensor, t: torch.Tensor) -> torch.Tensor:
        """x_t = sqrt(ᾱ_t) x0 + sqrt(1-ᾱ_t) ε.

        Parameters
        ----------
        x0 : torch.Tensor
            (B, ...) clean samples.
        noise : torch.Tensor
            ε, same shape.
        t : torch.Tensor
            (B,) integer timesteps.

        Returns
        -------
        torch.Tensor
            The noisy samples, same shape as `x0`.
        """
        ab = self.alphas_cumprod.to(x0.device)[t].to(x0.dtype)
        ab = ab.view(-1, *([1] * (x0.dim() - 1)))
        return ab.sqrt() * x0 + (1 - ab).sqrt() * noise

    def ddim_timesteps(self, num_inference_steps: int) -> list[int]:
        """Descending timesteps k·(T/n) for k = n-1 .. 0 ("leading" spacing, e.g. 90, 80, .., 0).

        Starting at T - T/n rather than T-1 matters: under the cosine schedule ᾱ_{T-1} ≈ 2e-7, so
        x̂_0 = (x - sqrt(1-ᾱ)ε̂)/sqrt(ᾱ) there amplifies any error in ε̂ ~2000-fold and the first
        step would only inject clipped garbage; at k = 90 (of 100) the factor is ~7.

        Parameters
        ----------
        num_inference_steps : int
            n, in [1, T]; n = 1 gives [T // 2].

        Returns
        -------
        list of int
            The n timesteps.

        Raises
        ------
        ValueError
            n outside [1, T].
        """
        n, T = num_inference_steps, self.num_train_steps
        if not 1 <= n <= T:
            raise ValueError(f"num_inference_steps must be in [1, {T}], got {n}")
        if n == 1:
            return [T // 2]
        return [int(round(k * T / n)) for k in range(n - 1, -1, -1)]

    @torch.no_grad()
    def ddim_sample(
        self,
        eps_model: Callable[[torch.Tensor, torch.Tensor], torch.Tensor],
        shape: tuple[int, ...],
        num_inference_steps: int,
        generator: torch.Generator | None = None,
        x_init: torch.Tensor | None = None,
        clip: float = X0_CLIP,
    ) -> torch.Tensor:
        """Deterministic DDIM (η=0) from x_T ~ N(0, I) (or `x_init`) to x̂_0.

        Parameters
        ----------
        eps_model : callable
            ``eps_model(x_t, t)`` returns the predicted noise; `t` is a (B,) long tensor.
        shape : tuple of int
            (B, ...) of the samples.
        num_inference_steps : int
            DDIM steps (see `ddim_timesteps`).
        generator : torch.Generator or None
            Draws x_T (the only randomness).
        x_init : torch.Tensor or None
            Start from this x_T instead.
        clip : float
            Every x̂_0 estimate is clipped to [-clip, clip] (the normalised range).

        Returns
        -------
        torch.Tensor
            x̂_0, of `shape`.
        """
        x = torch.randn(shape, generator=generator, dtype=torch.float32) if x_init is None else x_init.clone()
        ts = self.ddim_timesteps(num_inference_steps)
        ac = self.alphas_cumprod
        for i, t in enumerate(ts):
            ab_t = ac[t].item()
            eps = eps_model(x, torch.full((shape[0],), t, dtype=torch.long))
            x0 = (x - math.sqrt(1 - ab_t) * eps) / math.sqrt(ab_t)
            x0 = x0.clamp(-clip, clip)
            if i == len(ts) - 1:
                return x0
            # ε consistent with the clipped x̂0, then jump to the next timestep
            eps = (x - math.sqrt(ab_t) * x0) / math.sqrt(1 - ab_t)
            ab_next = ac[ts[i + 1]].item()
            x = math.sqrt(ab_next) * x0 + math.sqrt(1 - ab_next) * eps
        return x  # unreachable: ts is non-empty
