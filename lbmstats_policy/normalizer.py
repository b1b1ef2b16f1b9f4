"""Per-dimension, per-timestep percentile normaliser.

For every (timestep t, feature d) of a window of data (samples × T × D) the
2nd and 98th percentiles over the samples are mapped to -1 and +1 (an affine
map), and values beyond are clipped to ±1.5.  Rotation (6D) dimensions are
passed through untouched.  A dimension whose percentile range is (near) zero
is only centred (scale 1), so a constant feature maps to exactly 0 and
zero-padded object slots stay 0.

By default each data source (dataset) owns its own normaliser (mixing sources'
statistics was the bug the LBM paper reports), and samples are normalised with
the parameters of the source they came from. The "station"
mode of training (lbmstats_policy.train.NORMALIZER_MODES) instead fits one
normaliser on all sources pooled, so that a normalised number means the same
place in every task of the station.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import torch

CLIP = 1.5
LOW_Q, HIGH_Q = 2.0, 98.0
_MIN_RANGE = 1e-6


@dataclass
class Normalizer:
    """Affine map x -> 2 (x - lo) / (hi - lo) - 1 per (t, d), clipped to ±CLIP; identity where `passthrough`."""

    lo: np.ndarray  # (T, D) float64
    hi: np.ndarray  # (T, D)
    passthrough: np.ndarray  # (D,) bool

    @classmethod
    def fit(cls, data: np.ndarray, passthrough: np.ndarray | None = None) -> "Normalizer":
        """Fit on `data`: the 2nd and 98th percentiles over N for each (t, d) map to -1 and +1.

        A dimension whose range is below 1e-6 gets the range (mid - 1, mid + 1).

        Parameters
        ----------
        data : numpy.ndarray
            (N, T, D) samples.
        passthrough : numpy.ndarray or None
            (D,) bool mask of dimensions left untouched (rot6d, object presence); default none.

        Returns
        -------
        Normalizer
            The fitted normaliser.

        Raises
        ------
        ValueError
            Empty or not 3-D data, or a mask of the wrong shape.
        """
        data = np.asarray(data, dtype=np.float64)
        if data.ndim != 3 or data.shape[0] == 0:
            raise ValueError(f"Normalizer.fit needs a non-empty (N, T, D) array, got shape {data.shape}")
        d = data.shape[2]
        pt = np.zeros(d, dtype=bool) if passthrough is None else np.asarray(passthrough, dtype=bool)
        if pt.shape != (d,):
            raise ValueError(f"passthrough mask has shape {pt.shape}, expected ({d},)")
        lo = np.percentile(data, LOW_Q, axis=0)
        hi = np.percentile(data, HIGH_Q, axis=0)
        flat = (hi - lo) < _MIN_RANGE
        mid = 0.5 * (lo + hi)
        lo = np.where(flat, mid - 1.0, lo)
        hi = np.where(flat, mid + 1.0, hi)
        lo[:, pt] = -1.0
        hi[:, pt] = 1.0
        return cls(lo=lo, hi=hi, passthrough=pt)

    @property
    def shape(self) -> tuple[int, int]:
        return tuple(self.lo.shape)  # type: ignore[return-value]

    def _check(self, x_shape: tuple[int, ...]) -> None:
        if tuple(x_shape[-2:]) != self.shape:
            raise ValueError(f"normaliser expects trailing shape {self.shape}, got {tuple(x_shape)}")

    def normalize(self, x: np.ndarray) -> np.ndarray:
        """Map raw values to the normalised range, clipped to ±1.5 (passthrough dimensions untouched).

        Parameters
        ----------
        x : numpy.ndarray
            (..., T, D) raw values.

        Returns
        -------
        numpy.ndarray
            float32, same shape.
        """
        self._check(x.shape)
        y = np.where(self.passthrough, x, np.clip(self._affine(x), -CLIP, CLIP))
        return y.astype(np.float32)

    def _affine(self, x: np.ndarray) -> np.ndarray:
        return 2.0 * (np.asarray(x, dtype=np.float64) - self.lo) / (self.hi - self.lo) - 1.0

    def clipped(self, x: np.ndarray) -> np.ndarray:
        """Which values `normalize` clips: beyond ±CLIP after the affine map (passthrough: never).

        Parameters
        ----------
        x : numpy.ndarray
            (..., T, D) raw values.

        Returns
        -------
        numpy.ndarray
            bool, same shape.
        """
        self._check(x.shape)
        return (np.abs(self._affine(x)) > CLIP) & ~self.passthrough

    def unnormalize(self, y: np.ndarray) -> np.ndarray:
        """Inverse affine map of `normalize` (exact inverse inside the clip range).

        Parameters
        ----------
        y : numpy.ndarray
            (..., T, D) normalised values.

        Returns
        -------
        numpy.ndarray
            float32 raw values, same shape.
        """
        self._check(y.shape)
        x = (np.asarray(y, dtype=np.float64) + 1.0) * 0.5 * (self.hi - self.lo) + self.lo
        x = np.where(self.passthrough, y, x)
        return x.astype(np.float32)

    def normalize_torch(self, x: torch.Tensor) -> torch.Tensor:
        """Torch version of `normalize` (same dtype/device as `x`).

        Parameters
        ----------
        x : torch.Tensor
            (..., T, D) raw values.

        Returns
        -------
        torch.Tensor
            Normalised values, same shape.
        """
        self._check(tuple(x.shape))
        lo = torch.as_tensor(self.lo, dtype=x.dtype, device=x.device)
        hi = torch.as_tensor(self.hi, dtype=x.dtype, device=x.device)
        pt = torch.as_tensor(self.passthrough, device=x.device)
        y = (2.0 * (x - lo) / (hi - lo) - 1.0).clamp(-CLIP, CLIP)
        return torch.where(pt, x, y)

    def unnormalize_torch(self, y: torch.Tensor) -> torch.Tensor:
        """Torch version of `unnormalize`.

        Parameters
        ----------
        y : torch.Tensor
            (..., T, D) normalised values.

        Returns
        -------
        torch.Tensor
            Raw values, same shape.
        """
        self._check(tuple(y.shape))
        lo = torch.as_tensor(self.lo, dtype=y.dtype, device=y.device)
        hi = torch.as_tensor(self.hi, dtype=y.dtype, device=y.device)
        pt = torch.as_tensor(self.passthrough, device=y.device)
        return torch.where(pt, y, (y + 1.0) * 0.5 * (hi - lo) + lo)

    def state_dict(self, prefix: str) -> dict[str, torch.Tensor]:
        """Tensors for a checkpoint (copies: a station normaliser is shared by every source, and safetensors
        refuses tensors that share memory).

        Parameters
        ----------
        prefix : str
            Name prefix (``norm.<i>.action``).

        Returns
        -------
        dict of str to torch.Tensor
            ``<prefix>.lo``, ``<prefix>.hi`` (float64) and ``<prefix>.passthrough`` (uint8).
        """
        return {
            f"{prefix}.lo": torch.tensor(self.lo, dtype=torch.float64),
            f"{prefix}.hi": torch.tensor(self.hi, dtype=torch.float64),
            f"{prefix}.passthrough": torch.as_tensor(self.passthrough.astype(np.uint8)),
        }

    @classmethod
    def from_state_dict(cls, sd: dict[str, torch.Tensor], prefix: str) -> "Normalizer":
        """Rebuild from tensors written by `state_dict`.

        Parameters
        ----------
        sd : dict of str to torch.Tensor
            The checkpoint's tensors.
        prefix : str
            The prefix they were written with.

        Returns
        -------
        Normalizer
            The normaliser.

        Raises
        ------
        ValueError
            A tensor is missing.
        """
        try:
            return cls(
                lo=sd[f"{prefix}.lo"].numpy().astype(np.float64),
                hi=sd[f"{prefix}.hi"].numpy().astype(np.float64),
                passthrough=sd[f"{prefix}.passthrough"].numpy().astype(bool),
            )
        except KeyError as exc:
            raise ValueError(f"checkpoint lacks normaliser tensor {exc.args[0]!r}") from None
