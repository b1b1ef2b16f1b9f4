"""Exponential moving average of model weights (used for evaluation)."""

from __future__ import annotations

import copy

import torch
from torch import nn


class EMA:
    """θ_ema <- d θ_ema + (1-d) θ with warm-up d_k = min(max_decay, (1+k)/(10+k)).

    The warm-up keeps early averages from being dominated by the random init.
    Buffers are copied, not averaged.
    """

    def __init__(self, model: nn.Module, max_decay: float = 0.999) -> None:
        self.model = copy.deepcopy(model).eval()
        for p in self.model.parameters():
            p.requires_grad_(False)
        self.max_decay = max_decay
        self.step = 0
        # the (averaged, source) tensor pairs, listed once per source model: walking the module tree
        # for parameters() at every step cost more than the averaging of a small policy
        self._source: nn.Module | None = None
        self._pairs: list[tuple[torch.Tensor, torch.Tensor]] = []
        self._buffer_pairs: list[tuple[torch.Tensor, torch.Tensor]] = []

    def decay(self) -> float:
        """The decay of the next update, d_k = min(max_decay, (1+k)/(10+k)) after k updates."""
        return min(self.max_decay, (1 + self.step) / (10 + self.step))

    @torch.no_grad()
    def update(self, model: nn.Module) -> None:
        """One EMA step: θ_ema <- d θ_ema + (1-d) θ; buffers copied.

        Parameters
        ----------
        model : torch.nn.Module
            The model being trained (same architecture as the averaged copy).
        """
        d = self.decay()
        if model is not self._source:
            self._pairs = list(zip(self.model.parameters(), model.parameters()))
            self._buffer_pairs = list(zip(self.model.buffers(), model.buffers()))
            self._source = model
        for pe, p in self._pairs:
            pe.mul_(d).add_(p.detach(), alpha=1 - d)
        for be, b in self._buffer_pairs:
            be.copy_(b)
        self.step += 1
