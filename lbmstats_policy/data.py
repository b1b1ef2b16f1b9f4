"""Training samples from demonstration episodes.

A sample at step t of an episode is
  state  (n_obs, S): [proprio (+ objects)] at steps t-n_obs+1 .. t (before the start: frame 0 repeated)
  images (n_obs, n_cam, H, W, 3) uint8 at the same steps (when cameras are used)
  action (horizon, 20): a_t .. a_{t+horizon-1} (after the end: the last action repeated = hold still)
Each source (by default one per task) is normalised with its own parameters, fitted on its own
windows ("per-source"), or every source with one station-wide normaliser fitted on the pooled
windows of all sources ("station"; "workspace" also pools the object slots, see
`fit_normalizers`); a balanced sampler mixes sources by weight.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any, Mapping, Protocol, Sequence

import numpy as np

from lbmstats.action_observation import (
    ACTION_DIM,
    ACTION_ROT_SLICES,
    LEFT_POS,
    LEFT_ROT,
    PROPRIO_DIM,
    PROPRIO_ROT_SLICES,
    RIGHT_POS,
    RIGHT_ROT,
    SLOT_DIM,
    SLOT_POS,
    SLOT_PRESENT,
    objects_passthrough_mask,
    rot6d_to_matrix,
    rot_mask,
)

from .checkpoint import SourceNormalizers
from .normalizer import Normalizer
from .rotations import geodesic_angle

MOTION_POS_M = 0.05
MOTION_ROT_DEG = 15.0


class EpisodeLike(Protocol):
    """The contract's `lbmstats_sim.demos.Episode` (duck-typed so tests can build synthetic ones)."""

    task: str
    instruction: str
    seed: int
    obs: dict[str, np.ndarray]
    actions: np.ndarray
    success: bool


def first_motion_index(proprio: np.ndarray, pos_m: float = MOTION_POS_M, rot_deg: float = MOTION_ROT_DEG) -> int:
    """First step at which either gripper is >= pos_m from, or rotated >= rot_deg from, its start pose.

    Parameters
    ----------
    proprio : numpy.ndarray
        (T, 29) proprio of one episode.
    pos_m : float
        Distance threshold, m.
    rot_deg : float
        Rotation threshold (geodesic angle), degrees.

    Returns
    -------
    int
        The step index, or T if that never happens (a demonstration without motion).
    """
    moved = np.zeros(len(proprio), dtype=bool)
    for pos, rot in ((LEFT_POS, LEFT_ROT), (RIGHT_POS, RIGHT_ROT)):
        dist = np.linalg.norm(proprio[:, pos] - proprio[0, pos], axis=1)
        r = rot6d_to_matrix(proprio[:, rot], complete=True)
        ang = np.degrees(geodesic_angle(r[0], r))
        moved |= (dist >= pos_m) | (ang >= rot_deg)
    idx = np.flatnonzero(moved)
    return int(idx[0]) if idx.size else len(proprio)


def episode_state(ep: EpisodeLike, use_objects: bool) -> np.ndarray:
    """(T, S) state of an episode: proprio, plus the privileged objects vector if `use_objects`.

    Parameters
    ----------
    ep : EpisodeLike
        The episode.
    use_objects : bool
        Append obs["objects"].

    Returns
    -------
    numpy.ndarray
        float32 (T, 29) or (T, 29 + OBJECTS_DIM).

    Raises
    ------
    ValueError
        `use_objects` and the episode has no objects observation.
    """
    parts = [np.asarray(ep.obs["proprio"], dtype=np.float32)]
    if use_objects:
        if "objects" not in ep.obs:
            raise ValueError(f"episode task={ep.task} seed={ep.seed} has no 'objects' observation")
        parts.append(np.asarray(ep.obs["objects"], dtype=np.float32))
    return np.concatenate(parts, axis=1)


def window_indices(t_idx: np.ndarray, length: int, offsets: np.ndarray) -> np.ndarray:
    """Frame indices t + offsets clamped to [0, length-1] (edge padding).

    Parameters
    ----------
    t_idx : numpy.ndarray
        (N,) window anchor steps.
    length : int
        Episode length T.
    offsets : numpy.ndarray
        (K,) offsets from the anchor.

    Returns
    -------
    numpy.ndarray
        (N, K) indices.
    """
    return np.clip(t_idx[:, None] + offsets[None, :], 0, length - 1)


@dataclass
class SourceData:
    """Normalised samples of one data source, ready to be batched."""

    name: str
    state: np.ndarray  # (N, n_obs, S) normalised
    action: np.ndarray  # (N, H, 20) normalised
    lang_idx: np.ndarray  # (N,) index into the instruction table
    frame_idx: np.ndarray  # (N, n_obs) index into `frames` (images) or empty
    frames: np.ndarray | None  # (F, n_cam, H, W, 3) uint8
    normalizers: SourceNormalizers
    instructions: list[str]
    n_episodes: int

    def __len__(self) -> int:
        return len(self.action)


@dataclass
class SourceWindows:
    """Raw (un-normalised) samples of one data source: what a normaliser is fitted on."""

    name: str
    state: np.ndarray  # (N, n_obs, S) raw
    action: np.ndarray  # (N, H, 20) raw
    lang_idx: np.ndarray
    frame_idx: np.ndarray
    frames: np.ndarray | None
    instructions: list[str]
    n_episodes: int


def cut_windows(
    name: str,
    episodes: Sequence[EpisodeLike],
    *,
    horizon: int,
    n_obs_steps: int,
    use_objects: bool,
    cameras: Sequence[str] = (),
    low_motion_filter: bool = True,
    only_success: bool = True,
) -> SourceWindows:
    """Cut one source's episodes into (observation window, action chunk) samples, un-normalised.

    Parameters
    ----------
    name : str
        The source (a task, by default).
    episodes : sequence of EpisodeLike
        The source's demonstration episodes.
    horizon : int
        Actions per chunk.
    n_obs_steps : int
        Observation steps per window.
    use_objects : bool
        Append the privileged objects vector to the state.
    cameras : sequence of str
        Cameras whose images go with each window (none: state only).
    low_motion_filter : bool
        Drop each episode's steps before the first motion (`first_motion_index`).
    only_success : bool
        Train on successful episodes only.

    Returns
    -------
    SourceWindows
        state (N, n_obs, S), action (N, horizon, 20), instruction index and frames per sample.

    Raises
    ------
    ValueError
        No (successful) episodes, or actions and state of mismatched shapes.
    """
    eps = [e for e in episodes if e.success or not only_success]
    if not eps:
        raise ValueError(f"source {name!r}: no {'successful ' if only_success else ''}episodes to train on")
    instructions = sorted({e.instruction for e in eps})
    lang_of = {s: i for i, s in enumerate(instructions)}
    obs_off = np.arange(-n_obs_steps + 1, 1)
    act_off = np.arange(horizon)
    states, actions, langs, fidx, frames = [], [], [], [], []
    n_frames = 0
    for ep in eps:
        st = episode_state(ep, use_objects)
        act = np.asarray(ep.actions, dtype=np.float32)
        T = len(act)
        if act.shape != (T, ACTION_DIM) or st.shape[0] != T or st.shape[1] < PROPRIO_DIM:
            raise ValueError(
                f"source {name!r}, episode seed={ep.seed}: actions {act.shape} / state {st.shape} do not match"
            )
        start = first_motion_index(st[:, :PROPRIO_DIM]) if low_motion_filter else 0
        if start >= T:
            continue
        t = np.arange(start, T)
        ow = window_indices(t, T, obs_off)
        states.append(st[ow])
        actions.append(act[window_indices(t, T, act_off)])
        langs.append(np.full(len(t), lang_of[ep.instruction]))
        if cameras:
            try:
                imgs = np.stack([np.asarray(ep.obs[f"images/{c}"], dtype=np.uint8) for c in cameras], axis=1)
            except KeyError as exc:
                raise ValueError(f"source {name!r}, episode seed={ep.seed}: no image key {exc.args[0]!r}") from None
            frames.append(imgs)
            fidx.append(ow + n_frames)
            n_frames += T
    if not actions:
        raise ValueError(f"source {name!r}: every episode was removed by the low-motion filter")
    action = np.concatenate(actions)
    return SourceWindows(
        name=name,
        state=np.concatenate(states),
        action=action,
        lang_idx=np.concatenate(langs),
        frame_idx=np.concatenate(fidx) if fidx else np.zeros((len(action), 0), dtype=np.int64),
        frames=np.concatenate(frames) if frames else None,
        instructions=instructions,
        n_episodes=len(eps),
    )


def fit_normalizers(windows: Sequence[SourceWindows], *, pooled_objects: bool = False) -> SourceNormalizers:
    """One action and one state normaliser fitted on the pooled samples of `windows`.

    Rotation dims (rot6d) and object presence bits pass through untouched (see
    `lbmstats.action_observation.objects_passthrough_mask`).

    With `pooled_objects` (the "workspace" mode) every object slot's x, y and z share one range per
    axis and observation step: the 2nd and 98th percentiles of that coordinate over every slot and
    sample in which the object is present (presence bit set). A normalised object coordinate then
    means the same place for every object, an object absent from the fit data (a held-out task's)
    included, and the zeros that pad absent slots do not widen the range of present ones (as they do
    when each slot is fitted over all samples, which compresses e.g. the mug's x about 3-fold in a
    nine-task fit). Absent slots map to a constant.

    Parameters
    ----------
    windows : sequence of SourceWindows
        One source's windows ("per-source"), or all sources' ("station", "workspace").
    pooled_objects : bool
        Fit the object positions pooled over slots, on present objects only.

    Returns
    -------
    SourceNormalizers
        The fitted action and state normalisers.
    """
    state = np.concatenate([w.state for w in windows])
    action = np.concatenate([w.action for w in windows])
    s_dim = state.shape[2]
    s_mask = rot_mask(PROPRIO_DIM, PROPRIO_ROT_SLICES)
    if s_dim > PROPRIO_DIM:
        s_mask = np.concatenate([s_mask, objects_passthrough_mask(s_dim - PROPRIO_DIM)])
    state_norm = Normalizer.fit(state, s_mask)
    if pooled_objects and s_dim > PROPRIO_DIM:
        _pool_object_positions(state_norm, state)
    return SourceNormalizers(
        action=Normalizer.fit(action, rot_mask(ACTION_DIM, ACTION_ROT_SLICES)),
        state=state_norm,
    )


def _pool_object_positions(norm: Normalizer, state: np.ndarray) -> None:
    """Set every object slot's position range in `norm` to the present objects' pooled percentiles (in place)."""
    objects = state[:, :, PROPRIO_DIM:]
    n_slots = objects.shape[2] // SLOT_DIM
    slots = objects.reshape(objects.shape[0], objects.shape[1], n_slots, SLOT_DIM)
    present = slots[..., SLOT_PRESENT] > 0.5  # (N, T, slots)
    pos_dims = np.arange(SLOT_POS.start, SLOT_POS.stop)
    for t in range(state.shape[1]):
        for axis in pos_dims:
            values = slots[:, t, :, axis][present[:, t, :]]
            if values.size == 0:  # no object present at all: leave the (flat) fit as it is
                continue
            pooled = Normalizer.fit(values.reshape(-1, 1, 1))
            cols = PROPRIO_DIM + np.arange(n_slots) * SLOT_DIM + axis
            norm.lo[t, cols] = pooled.lo[0, 0]
            norm.hi[t, cols] = pooled.hi[0, 0]


def normalized_source(w: SourceWindows, normalizers: SourceNormalizers) -> SourceData:
    """`w` normalised with `normalizers` (its own, or the station-wide ones).

    Parameters
    ----------
    w : SourceWindows
        Un-normalised windows.
    normalizers : SourceNormalizers
        The normalisers to apply (kept with the source for the checkpoint).

    Returns
    -------
    SourceData
        The normalised samples.
    """
    return SourceData(
        name=w.name,
        state=normalizers.state.normalize(w.state),
        action=normalizers.action.normalize(w.action),
        lang_idx=w.lang_idx,
        frame_idx=w.frame_idx,
        frames=w.frames,
        normalizers=normalizers,
        instructions=w.instructions,
        n_episodes=w.n_episodes,
    )


def build_source(
    name: str,
    episodes: Sequence[EpisodeLike],
    *,
    horizon: int,
    n_obs_steps: int,
    use_objects: bool,
    cameras: Sequence[str] = (),
    low_motion_filter: bool = True,
    only_success: bool = True,
    normalizers: SourceNormalizers | None = None,
) -> SourceData:
    """Cut one source's episodes into windows and normalise them with this source's own parameters.

    Parameters
    ----------
    name : str
        The source.
    episodes : sequence of EpisodeLike
        The source's demonstration episodes.
    horizon : int
        Actions per chunk.
    n_obs_steps : int
        Observation steps per window.
    use_objects : bool
        Append the privileged objects vector to the state.
    cameras : sequence of str
        Cameras whose images go with each window (none: state only).
    low_motion_filter : bool
        Drop each episode's steps before the first motion (`first_motion_index`).
    only_success : bool
        Train on successful episodes only.
    normalizers : SourceNormalizers or None
        Reused instead of fitted when given (e.g. from a checkpoint, or station-wide ones).

    Returns
    -------
    SourceData
        The normalised samples.
    """
    w = cut_windows(name, episodes, horizon=horizon, n_obs_steps=n_obs_steps, use_objects=use_objects,
                    cameras=cameras, low_motion_filter=low_motion_filter, only_success=only_success)
    return normalized_source(w, normalizers if normalizers is not None else fit_normalizers([w]))


class BalancedSampler:
    """Draws batches whose samples come from source s with probability w_s / Σw, uniform within a source."""

    def __init__(self, sources: Sequence[SourceData], weights: Mapping[str, float] | None, seed: int) -> None:
        if not sources:
            raise ValueError("no data sources to sample from")
        self.sources = list(sources)
        w = np.array([float((weights or {}).get(s.name, 1.0)) for s in self.sources])
        if np.any(w < 0) or w.sum() <= 0:
            raise ValueError(f"source weights must be >= 0 with a positive sum, got {w.tolist()}")
        self.p = w / w.sum()
        self.rng = np.random.default_rng(seed)

    def sample(self, batch_size: int) -> dict[str, Any]:
        """A batch: each sample's source drawn with the sampler's weights, then a window uniformly within it.

        Parameters
        ----------
        batch_size : int
            Samples in the batch.

        Returns
        -------
        dict
            ``state`` (B, n_obs, S) and ``action`` (B, horizon, 20), normalised; ``source`` (B,)
            indices; ``lang`` list of (source, instruction); ``images`` (B, n_obs, n_cam, H, W, 3)
            uint8 when the sources have frames.
        """
        src = self.rng.choice(len(self.sources), size=batch_size, p=self.p)
        state, action, lang, imgs = [], [], [], []
        order = []
        for k in np.unique(src):
            pos = np.flatnonzero(src == k)
            s = self.sources[k]
            i = self.rng.integers(0, len(s), size=len(pos))
            order.append(pos)
            state.append(s.state[i])
            action.append(s.action[i])
            lang.extend((s.name, s.instructions[j]) for j in s.lang_idx[i])
            if s.frames is not None:
                imgs.append(s.frames[s.frame_idx[i]])
        inv = np.argsort(np.concatenate(order), kind="stable")
        batch: dict[str, Any] = {
            "state": np.concatenate(state)[inv],
            "action": np.concatenate(action)[inv],
            "source": src,
            "lang": [lang[j] for j in inv],
        }
        if imgs:
            batch["images"] = np.concatenate(imgs)[inv]  # (B, n_obs, n_cam, H, W, 3)
        return batch
