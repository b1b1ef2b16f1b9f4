"""Pictures of initial conditions (nominal next to a shifted condition) and a small PNG writer."""
from __future__ import annotations

import os
import struct
import zlib
from pathlib import Path

import numpy as np

from lbmstats.atomic import atomic_write_bytes

from .env import LbmSimEnv


def encode_png(rgb: np.ndarray) -> bytes:
    """PNG bytes of an RGB image (8-bit RGB, no filtering).

    Parameters
    ----------
    rgb : numpy.ndarray
        (H, W, 3) uint8.

    Returns
    -------
    bytes
        The PNG file.

    Raises
    ------
    ValueError
        Not an (H, W, 3) image.
    """
    img = np.ascontiguousarray(rgb, dtype=np.uint8)
    if img.ndim != 3 or img.shape[2] != 3:
        raise ValueError(f"expected (H, W, 3) uint8 image, got {img.shape}")
    h, w, _ = img.shape
    raw = b"".join(b"\x00" + img[y].tobytes() for y in range(h))

    def chunk(tag: bytes, data: bytes) -> bytes:
        return struct.pack(">I", len(data)) + tag + data + struct.pack(">I", zlib.crc32(tag + data) & 0xFFFFFFFF)

    return (b"\x89PNG\r\n\x1a\n" + chunk(b"IHDR", struct.pack(">IIBBBBB", w, h, 8, 2, 0, 0, 0))
            + chunk(b"IDAT", zlib.compress(raw, 6)) + chunk(b"IEND", b""))


def write_png(path: str | os.PathLike, rgb: np.ndarray) -> Path:
    """Write an RGB image as PNG atomically.

    Parameters
    ----------
    path : str or os.PathLike
        The PNG file.
    rgb : numpy.ndarray
        (H, W, 3) uint8.

    Returns
    -------
    Path
        The written file.
    """
    return atomic_write_bytes(path, encode_png(rgb))


def initial_condition_image(task: str, seed: int, condition: str = "nominal",
                            cameras: tuple[str, ...] = ("scene_left", "scene_right"),
                            size: tuple[int, int] = (240, 320)) -> np.ndarray:
    """Image grid of the initial condition of trial seed `seed`.

    One row per condition (nominal first, then `condition` if it differs), one column per camera,
    separated by 4-pixel white lines.

    Parameters
    ----------
    task : str
        The task.
    seed : int
        The trial seed.
    condition : str
        The condition shown below nominal.
    cameras : tuple of str
        Station cameras, one column each.
    size : tuple of (int, int)
        (H, W) of each camera image, pixels.

    Returns
    -------
    numpy.ndarray
        (rows, columns, 3) uint8.
    """
    rows = []
    conds = ["nominal"] if condition == "nominal" else ["nominal", condition]
    for cond in conds:
        env = LbmSimEnv(task, cond)
        env.reset(seed=seed)
        imgs = [env.render_camera(c, size) for c in cameras]
        env.close()
        sep = np.full((size[0], 4, 3), 255, np.uint8)
        row = imgs[0]
        for im in imgs[1:]:
            row = np.concatenate([row, sep, im], axis=1)
        rows.append(row)
    out = rows[0]
    for r in rows[1:]:
        out = np.concatenate([out, np.full((4, r.shape[1], 3), 255, np.uint8), r], axis=0)
    return out
