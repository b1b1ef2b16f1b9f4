"""MuJoCo scenarios that produce rollout tables.

Entry points: `make_env` (Gymnasium env of one task/condition), `lbmstats_sim.campaign.run_campaign`
(paired campaigns -> rollout table, on the station or any Gymnasium env: `lbmstats_sim.backends`,
docs/backends.md), `lbmstats_sim.demos` (demonstration episodes), CLI `lbmstats-sim`.
"""
from __future__ import annotations

import os as _os
import sys as _sys

# Offscreen rendering without a display: EGL (works on CPU-only hosts with Mesa); set MUJOCO_GL=osmesa
# yourself if EGL is unavailable. Must happen before mujoco is first imported.
GL_SET_TOO_LATE = False
if "MUJOCO_GL" not in _os.environ and not _os.environ.get("DISPLAY"):
    GL_SET_TOO_LATE = "mujoco" in _sys.modules  # mujoco already chose its GL backend
    _os.environ["MUJOCO_GL"] = "egl"

__all__ = ["CAMERAS", "SCENARIOS", "TASKS", "make_env"]

from .scenarios import SCENARIOS
from .station import CAMERAS
from .tasks import TASKS


def make_env(task: str, condition: str = "nominal", *, image_size: tuple[int, int] | None = None,
             cameras: tuple[str, ...] = (), seed: int | None = None, menagerie=None):
    """Gymnasium env for `task` under `condition` (see lbmstats_sim.env for the action/observation layout).

    `reset(seed=s)` makes the initial condition and the condition's perturbation a function of s only.

    Parameters
    ----------
    task : str
        A task of lbmstats_sim.tasks.
    condition : str
        A condition of lbmstats_sim.conditions ("nominal", or perturbations joined by ``+``).
    image_size : tuple of (int, int) or None
        Rendered camera images (height, width) in pixels (the CLI writes WxH); default (128, 128) when
        `cameras` are given.
    cameras : tuple of str
        Station cameras to render.
    seed : int or None
        Used by the first reset() without an explicit seed.
    menagerie : str or os.PathLike or None
        A local mujoco_menagerie checkout whose FR3 meshes replace the arm visuals (physics
        unchanged); default $LBMSTATS_MENAGERIE.

    Returns
    -------
    LbmSimEnv
        The environment.
    """
    from .env import LbmSimEnv

    return LbmSimEnv(task, condition, image_size=image_size, cameras=tuple(cameras), seed=seed, menagerie=menagerie)
