"""The sim <-> policy contract: action and observation vectors, and the rot6d convention.

numpy only (the core never imports torch or mujoco); `lbmstats_sim` writes these vectors and
`lbmstats_policy` reads them, and both take every index, size and rotation rule from here.

Action (20,), all poses in the station base frame:
  [0:3] left TCP xyz, [3:9] left TCP rot6d, [9:12] right TCP xyz, [12:18] right TCP rot6d,
  [18] left gripper width (m), [19] right gripper width.
Proprio (29,): left xyz+rot6d, right xyz+rot6d, right-relative-to-left xyz+rot6d, gripper widths (2).
Objects (OBJECTS_DIM,), observation layout OBS_LAYOUT_VERSION = 2: one fixed slot per name of
OBJECT_VOCABULARY (the union of every scenario's objects, in this order), each slot
[xyz(3), rot6d(6), present(1)]; an object absent from the scene has present = 0 and zeros
elsewhere in its slot, so slot i means the same object in every scene. Distractors (the
distribution-shift clutter) have no slot: they are never observed in this vector.
Layout 1 (lbmstats_sim 0.1): 8 slots of xyz+rot6d (72 floats) in each scenario's own order, so
slot 0 was the mug in breakfast and the red bin in kitchen. Files of layout 1 are refused.

rot6d: the first two ROWS of the rotation matrix R, flattened row-major (r00 r01 r02 r10 r11 r12).
Decoding is Gram-Schmidt on those rows: x = a/|a|, y = (b - (x.b) x)/|...|, z = x cross y, R = [x; y; z].
Degenerate input (the one rule, shared by the torch helper of lbmstats_policy):
  - any non-finite component: `DegenerateRotationError`, always;
  - a first row of norm < DEGENERATE_EPS, or a second row whose part orthogonal to the first has
    norm < DEGENERATE_EPS ("zero" or "parallel" rows): `DegenerateRotationError` with
    `complete=False` (the default: the sim refuses such an action), and with `complete=True`
    a deterministic proper rotation: a zero first row is replaced by (1, 0, 0); a missing second
    row by the coordinate axis least aligned with x (lowest index on ties), made orthogonal to x.
    The policy uses `complete=True` to project a network's prediction onto a valid action.
"""

from __future__ import annotations

import math
import re
from typing import Any

import numpy as np
import numpy.typing as npt

# ----------------------------------------------------------------- action / proprio
ACTION_DIM = 20
PROPRIO_DIM = 29
ROT6D_DIM = 6
LEFT_POS, LEFT_ROT = slice(0, 3), slice(3, 9)
RIGHT_POS, RIGHT_ROT = slice(9, 12), slice(12, 18)
GRIPPERS = slice(18, 20)
ACTION_ROT_SLICES: tuple[slice, ...] = (LEFT_ROT, RIGHT_ROT)
# proprio: [l_xyz l_rot6d r_xyz r_rot6d rel_xyz rel_rot6d l_grip r_grip]
PROPRIO_REL_POS, PROPRIO_REL_ROT = slice(18, 21), slice(21, 27)
PROPRIO_ROT_SLICES: tuple[slice, ...] = (LEFT_ROT, RIGHT_ROT, PROPRIO_REL_ROT)

# ----------------------------------------------------------------- objects
OBS_LAYOUT_VERSION = 2
OBJECT_VOCABULARY: tuple[str, ...] = (
    # breakfast
    "mug", "plate", "coaster", "apple",
    # kitchen (plate shared with breakfast)
    "red_bin", "blue_bin", "lemon", "carrot",
    # shelf
    "shelf", "red_block", "green_block", "blue_block",
    # bimanual scenes: handover, tray, chest
    "bar", "mat", "tray", "pad", "chest", "ball",
)
SLOT_POS = slice(0, 3)
SLOT_ROT = slice(3, 9)
SLOT_PRESENT = 9
SLOT_DIM = 10
N_SLOTS = len(OBJECT_VOCABULARY)
OBJECTS_DIM = N_SLOTS * SLOT_DIM
LAYOUT_1_OBJECTS_DIM = 72  # 8 scenario-ordered slots of xyz + rot6d


def describe_layout(objects_dim: int) -> str:
    """Human name of the observation layout an objects vector of `objects_dim` floats has.

    Parameters
    ----------
    objects_dim : int
        Width of the objects vector.

    Returns
    -------
    str
        "layout 2 (... slots, ... floats)", "layout 1 (...)" or "an unknown layout (...)".
    """
    if objects_dim == OBJECTS_DIM:
        return f"layout {OBS_LAYOUT_VERSION} ({N_SLOTS} station-wide object slots, {OBJECTS_DIM} floats)"
    if objects_dim == LAYOUT_1_OBJECTS_DIM:
        return "layout 1 (per-scenario object slots, 72 floats)"
    return f"an unknown layout ({objects_dim} object floats)"


def slot_of(name: str) -> int:
    """Index of object `name` in OBJECT_VOCABULARY (its slot in every scene).

    Parameters
    ----------
    name : str
        An object name.

    Returns
    -------
    int
        The slot index.

    Raises
    ------
    KeyError
        The name has no slot (the message names the vocabulary).
    """
    try:
        return OBJECT_VOCABULARY.index(name)
    except ValueError:
        raise KeyError(f"object {name!r} has no slot in the observation vocabulary {OBJECT_VOCABULARY}") from None


def encode_objects(poses: dict[str, tuple[npt.ArrayLike, npt.ArrayLike]]) -> npt.NDArray[np.float64]:
    """Objects vector of layout OBS_LAYOUT_VERSION from the poses of the objects present.

    Parameters
    ----------
    poses : dict of str to (array_like, array_like)
        name -> (xyz (3,) in m, rotation matrix (3, 3)), station base frame.

    Returns
    -------
    numpy.ndarray
        (OBJECTS_DIM,) float64: per slot xyz, rot6d and present = 1; absent objects' slots are zeros.

    Raises
    ------
    KeyError
        An object without a slot.
    """
    out = np.zeros(OBJECTS_DIM)
    for name, (pos, mat) in poses.items():
        o = SLOT_DIM * slot_of(name)
        out[o + SLOT_POS.start:o + SLOT_POS.stop] = pos
        out[o + SLOT_ROT.start:o + SLOT_ROT.stop] = matrix_to_rot6d(mat)
        out[o + SLOT_PRESENT] = 1.0
    return out


def object_slot(objects: npt.ArrayLike, name: str) -> tuple[npt.NDArray[np.floating[Any]], npt.NDArray[np.floating[Any]], bool]:
    """(xyz, rot6d, present) of object `name` in an objects vector.

    Parameters
    ----------
    objects : array_like
        An objects vector (OBJECTS_DIM,).
    name : str
        The object.

    Returns
    -------
    xyz : numpy.ndarray
        (3,), m (a view).
    rot6d : numpy.ndarray
        (6,) (a view).
    present : bool
        Whether the object is in the scene (presence bit > 0.5).
    """
    o = SLOT_DIM * slot_of(name)
    v = np.asarray(objects)
    return v[o:o + 3], v[o + 3:o + 9], bool(v[o + SLOT_PRESENT] > 0.5)


def rot_mask(dim: int, slices: tuple[slice, ...]) -> npt.NDArray[np.bool_]:
    """Boolean mask of length `dim` that is True on the given (rotation) slices.

    Parameters
    ----------
    dim : int
        Vector width (ACTION_DIM, PROPRIO_DIM, ...).
    slices : tuple of slice
        The slices to mark (e.g. ACTION_ROT_SLICES).

    Returns
    -------
    numpy.ndarray
        (dim,) bool.
    """
    m = np.zeros(dim, dtype=bool)
    for s in slices:
        m[s] = True
    return m


def objects_passthrough_mask(dim: int) -> npt.NDArray[np.bool_]:
    """Dims of an objects vector the normaliser leaves untouched: each slot's rot6d and presence bit.

    Parameters
    ----------
    dim : int
        Width of the objects vector, a whole number of SLOT_DIM slots.

    Returns
    -------
    numpy.ndarray
        (dim,) bool.

    Raises
    ------
    ValueError
        `dim` is not a whole number of slots (e.g. layout 1).
    """
    if dim % SLOT_DIM:
        raise ValueError(f"an objects vector of {dim} floats is not a whole number of {SLOT_DIM}-float "
                         f"slots: {describe_layout(dim)}, expected {describe_layout(OBJECTS_DIM)}")
    m = np.zeros(dim, dtype=bool)
    for o in range(0, dim, SLOT_DIM):
        m[o + SLOT_ROT.start:o + SLOT_ROT.stop] = True
        m[o + SLOT_PRESENT] = True
    return m


# ----------------------------------------------------------------- camera images
IMAGE_SIZE_MIN, IMAGE_SIZE_MAX = 8, 2048
_IMAGE_SIZE_RE = re.compile(r"\s*([0-9]{1,6})\s*[xX]\s*([0-9]{1,6})\s*")


def parse_image_size(text: str, option: str = "--image-size") -> tuple[int, int]:
    """Read a command-line image size, written ``WxH`` (width x height in pixels), as ``(H, W)``.

    The one reading of `--image-size` (and `lbmstats-sim render --size`) in every CLI: text is
    width first, like a screen resolution ("320x240" is 320 wide, 240 high), while everything
    inside the code (`image_size` arguments, checkpoint configs, the ``images/<camera>`` arrays of
    shape (H, W, 3)) is height first. Convert here, at the command-line boundary, and nowhere else.

    Parameters
    ----------
    text : str
        ``"WxH"``, e.g. ``"128x96"`` (case-insensitive ``x``, surrounding blanks allowed).
    option : str
        The option's name, for the error message.

    Returns
    -------
    tuple[int, int]
        ``(height, width)``, each in IMAGE_SIZE_MIN..IMAGE_SIZE_MAX.

    Raises
    ------
    ValueError
        One line naming the option, the value and the expected form.
    """
    m = _IMAGE_SIZE_RE.fullmatch(str(text))
    if m is None:
        raise ValueError(f"{option} expects WxH (width x height in pixels, e.g. 128x96), got {text!r}")
    w, h = int(m.group(1)), int(m.group(2))
    if not (IMAGE_SIZE_MIN <= w <= IMAGE_SIZE_MAX and IMAGE_SIZE_MIN <= h <= IMAGE_SIZE_MAX):
        raise ValueError(f"{option} {text!r}: width and height must be in {IMAGE_SIZE_MIN}..{IMAGE_SIZE_MAX} pixels")
    return h, w


def format_image_size(size: tuple[int, int]) -> str:
    """``(H, W)`` as the command line writes it, ``"WxH"`` (the inverse of `parse_image_size`).

    Parameters
    ----------
    size : tuple of (int, int)
        (height, width) in pixels.

    Returns
    -------
    str
        ``"WxH"``.
    """
    h, w = size
    return f"{w}x{h}"


# ----------------------------------------------------------------- rot6d
DEGENERATE_EPS = 1e-6


class DegenerateRotationError(ValueError):
    """A rot6d vector that does not define a rotation (non-finite, zero or parallel rows)."""


def matrix_to_rot6d(mat: npt.ArrayLike) -> npt.NDArray[np.float64]:
    """Encode rotation matrices as rot6d: their first two rows, row-major.

    Parameters
    ----------
    mat : array_like
        (..., 3, 3) rotation matrices, or one flat 9-vector.

    Returns
    -------
    numpy.ndarray
        (..., 6) float64.

    Raises
    ------
    ValueError
        Not (..., 3, 3) or (9,).
    """
    m = np.asarray(mat, dtype=np.float64)
    if m.shape == (9,):
        m = m.reshape(3, 3)
    if m.shape[-2:] != (3, 3):
        raise ValueError(f"expected (..., 3, 3) rotation matrices, got shape {m.shape}")
    return m[..., :2, :].reshape(*m.shape[:-2], 6).copy()


def _cross(a: npt.NDArray[np.float64], b: npt.NDArray[np.float64]) -> npt.NDArray[np.float64]:
    # explicit (np.cross is slow for single 3-vectors; the sim decodes two per control step)
    return np.stack([a[..., 1] * b[..., 2] - a[..., 2] * b[..., 1],
                     a[..., 2] * b[..., 0] - a[..., 0] * b[..., 2],
                     a[..., 0] * b[..., 1] - a[..., 1] * b[..., 0]], axis=-1)


def rot6d_to_matrix(r6: npt.ArrayLike, *, complete: bool = False) -> npt.NDArray[np.float64]:
    """Decode (..., 6) rot6d vectors into proper rotation matrices (..., 3, 3) by Gram-Schmidt.

    Parameters
    ----------
    r6 : array (..., 6)
        First two rows of R, row-major; any positive scale and any non-orthogonal (noisy) second
        row decode to the same rotation as their Gram-Schmidt orthonormalisation.
    complete : bool
        What to do with zero or parallel rows (see the module docstring): False raises
        DegenerateRotationError, True completes them to a deterministic proper rotation.

    Returns
    -------
    array (..., 3, 3) float64 with R R^T = I and det R = +1; an exact encoding decodes exactly.

    Raises
    ------
    ValueError
        The last axis is not of length 6.
    DegenerateRotationError
        A vector holds NaN or inf, or (unless `complete`) a row is (near) zero or the rows are
        (near) parallel.
    """
    r = np.asarray(r6, dtype=np.float64)
    if r.shape[-1] != 6:
        raise ValueError(f"expected (..., 6) rot6d vectors, got shape {r.shape}")
    if not np.all(np.isfinite(r)):
        raise DegenerateRotationError("rot6d vector contains NaN or inf")
    if r.ndim == 1:  # the sim's path (two per control step): same arithmetic, less numpy overhead
        return _rot6d_to_matrix_one(r, complete)
    a, b = r[..., 0:3], r[..., 3:6]
    na = np.sqrt(np.sum(a * a, axis=-1, keepdims=True))
    zero = na < DEGENERATE_EPS
    if np.any(zero):
        if not complete:
            raise DegenerateRotationError("rot6d first row has (near) zero norm")
        a = np.where(zero, np.array([1.0, 0.0, 0.0]), a)
        na = np.where(zero, 1.0, na)
    x = a / na
    b = b - np.sum(x * b, axis=-1, keepdims=True) * x
    nb = np.sqrt(np.sum(b * b, axis=-1, keepdims=True))
    par = nb < DEGENERATE_EPS
    if np.any(par):
        if not complete:
            raise DegenerateRotationError("rot6d rows are (near) parallel or the second row is zero")
        axis = np.eye(3)[np.argmin(np.abs(x), axis=-1)]
        alt = axis - np.sum(x * axis, axis=-1, keepdims=True) * x
        b = np.where(par, alt, b)
        nb = np.sqrt(np.sum(b * b, axis=-1, keepdims=True))
    y = b / nb
    return np.stack([x, y, _cross(x, y)], axis=-2)


def _rot6d_to_matrix_one(r: npt.NDArray[np.float64], complete: bool) -> npt.NDArray[np.float64]:
    """rot6d_to_matrix for one finite (6,) vector."""
    a0, a1, a2, b0, b1, b2 = (float(v) for v in r)
    na = math.sqrt(a0 * a0 + a1 * a1 + a2 * a2)
    if na < DEGENERATE_EPS:
        if not complete:
            raise DegenerateRotationError("rot6d first row has (near) zero norm")
        a0, a1, a2, na = 1.0, 0.0, 0.0, 1.0
    x0, x1, x2 = a0 / na, a1 / na, a2 / na
    d = x0 * b0 + x1 * b1 + x2 * b2
    y0, y1, y2 = b0 - d * x0, b1 - d * x1, b2 - d * x2
    nb = math.sqrt(y0 * y0 + y1 * y1 + y2 * y2)
    if nb < DEGENERATE_EPS:
        if not complete:
            raise DegenerateRotationError("rot6d rows are (near) parallel or the second row is zero")
        ax = [abs(x0), abs(x1), abs(x2)]
        k = ax.index(min(ax))
        e = [0.0, 0.0, 0.0]
        e[k] = 1.0
        d = (x0, x1, x2)[k]
        y0, y1, y2 = e[0] - d * x0, e[1] - d * x1, e[2] - d * x2
        nb = math.sqrt(y0 * y0 + y1 * y1 + y2 * y2)
    y0, y1, y2 = y0 / nb, y1 / nb, y2 / nb
    return np.array([[x0, x1, x2], [y0, y1, y2],
                     [x1 * y2 - x2 * y1, x2 * y0 - x0 * y2, x0 * y1 - x1 * y0]])


def orthonormalize_rot6d(r6: npt.ArrayLike) -> npt.NDArray[np.floating[Any]]:
    """Project arbitrary rot6d vectors onto valid encodings (decode with complete=True, re-encode).

    Parameters
    ----------
    r6 : array_like
        (..., 6) vectors, e.g. a network's prediction.

    Returns
    -------
    numpy.ndarray
        (..., 6) encodings of proper rotations, in the input's floating dtype (else float64).

    Raises
    ------
    DegenerateRotationError
        Non-finite input.
    """
    arr = np.asarray(r6)
    dtype = arr.dtype if np.issubdtype(arr.dtype, np.floating) else np.float64
    return matrix_to_rot6d(rot6d_to_matrix(arr, complete=True)).astype(dtype, copy=False)
