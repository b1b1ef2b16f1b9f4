"""Rotation helpers of the policy: the torch rot6d decoder and small numpy utilities.

The rot6d convention (first two ROWS of R, row-major) and its one numpy implementation live in
`lbmstats.action_observation`; :func:`rot6d_to_matrix_torch` is its batched, differentiable twin
with the same degenerate-input rule as ``rot6d_to_matrix(..., complete=True)``: non-finite input
raises DegenerateRotationError, a zero first row becomes (1, 0, 0) and a zero or parallel second
row the coordinate axis least aligned with x (tested against the numpy decoder).
"""

from __future__ import annotations

import numpy as np
import torch

from lbmstats.action_observation import DEGENERATE_EPS, DegenerateRotationError


def rot6d_to_matrix_torch(r6: torch.Tensor) -> torch.Tensor:
    """Decode rot6d into proper rotations; differentiable away from degenerate input.

    Degenerate rows are completed as `lbmstats.action_observation.rot6d_to_matrix` does with
    complete=True (one rule for sim and policy).

    Parameters
    ----------
    r6 : torch.Tensor
        (..., 6): the first two rows of each rotation matrix.

    Returns
    -------
    torch.Tensor
        (..., 3, 3).

    Raises
    ------
    ValueError, DegenerateRotationError
        A last dimension other than 6, or a non-finite component.
    """
    if r6.shape[-1] != 6:
        raise ValueError(f"expected (..., 6) rot6d vectors, got shape {tuple(r6.shape)}")
    if not bool(torch.isfinite(r6).all()):
        raise DegenerateRotationError("rot6d vector contains NaN or inf")
    a, b = r6[..., 0:3], r6[..., 3:6]
    zero = a.norm(dim=-1, keepdim=True) < DEGENERATE_EPS
    a = torch.where(zero, torch.tensor([1.0, 0.0, 0.0], dtype=a.dtype, device=a.device), a)
    x = a / a.norm(dim=-1, keepdim=True)
    b = b - (x * b).sum(-1, keepdim=True) * x
    par = b.norm(dim=-1, keepdim=True) < DEGENERATE_EPS
    eye = torch.eye(3, dtype=r6.dtype, device=r6.device)
    axis = eye[x.abs().argmin(dim=-1)]  # argmin returns the first minimum, as numpy's does
    alt = axis - (x * axis).sum(-1, keepdim=True) * x
    b = torch.where(par, alt, b)
    y = b / b.norm(dim=-1, keepdim=True)
    z = torch.cross(x, y, dim=-1)
    return torch.stack([x, y, z], dim=-2)


def axis_angle_to_matrix(axis: np.ndarray, angle: float) -> np.ndarray:
    """Rodrigues' formula: rotation by `angle` about unit-normalised `axis`.

    Parameters
    ----------
    axis : numpy.ndarray
        (3,) rotation axis (normalised here).
    angle : float
        rad.

    Returns
    -------
    numpy.ndarray
        (3, 3).
    """
    k = np.asarray(axis, dtype=np.float64)
    k = k / np.linalg.norm(k)
    kx = np.array([[0, -k[2], k[1]], [k[2], 0, -k[0]], [-k[1], k[0], 0]])
    return np.eye(3) + np.sin(angle) * kx + (1 - np.cos(angle)) * kx @ kx


def geodesic_angle(r1: np.ndarray, r2: np.ndarray) -> np.ndarray:
    """Angle of the relative rotation r1^T r2.

    Parameters
    ----------
    r1, r2 : numpy.ndarray
        (..., 3, 3) rotations (broadcast).

    Returns
    -------
    numpy.ndarray
        (...,) radians in [0, pi].
    """
    rel = np.swapaxes(r1, -1, -2) @ r2
    cos = (np.trace(rel, axis1=-2, axis2=-1) - 1.0) / 2.0
    return np.arccos(np.clip(cos, -1.0, 1.0))
